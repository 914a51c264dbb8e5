"""The Franka arm through pylibfranka against franka-sim (a libfranka-protocol server, MuJoCo).

franka-sim lives in its own virtual environment (it pins numpy 1.26 and mujoco < 3.3): set
``MANICAST_FRANKA_SIM_VENV`` to it, or make it at ``.venv-franka-sim`` in the repository root
(docs/live.md). Without it, or without pylibfranka, these tests skip.
"""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest

from manicast.runtime.interfaces import Arm

REPO = Path(__file__).resolve().parents[2]
SIM_VENV = Path(os.environ.get("MANICAST_FRANKA_SIM_VENV", REPO / ".venv-franka-sim"))

pytest.importorskip("pylibfranka", reason="the Franka arm needs pylibfranka (extra 'live')")
if not (SIM_VENV / "bin" / "run-franka-sim-server").exists():
    pytest.skip(
        f"franka-sim is not installed at {SIM_VENV} (set MANICAST_FRANKA_SIM_VENV; docs/live.md)",
        allow_module_level=True,
    )

from manicast.runtime.franka_arm import FrankaArm, FrankaArmConfig  # noqa: E402


def test_unreachable_robot_is_a_connection_error():
    # Runs before the module's franka-sim starts: nothing listens on port 1337 yet.
    with pytest.raises(ConnectionError, match="127.0.0.2"):
        FrankaArm(FrankaArmConfig(host="127.0.0.2")).connect()


@pytest.fixture(scope="module")
def franka_sim(tmp_path_factory):
    out = tmp_path_factory.mktemp("franka") / "fr3_mesh_free.xml"
    python = SIM_VENV / "bin" / "python"
    script = REPO / "src" / "manicast" / "runtime" / "franka_sim_model.py"
    subprocess.run([str(python), str(script), str(out)], check=True, timeout=120)
    env = dict(os.environ, FR3_MJCF=str(out))
    server = subprocess.Popen(
        [str(SIM_VENV / "bin" / "run-franka-sim-server"), "--no-gripper"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        check = subprocess.run(
            [str(SIM_VENV / "bin" / "franka-sim-check"), "--timeout", "60"], capture_output=True, text=True
        )
        assert check.returncode == 0, check.stderr
        yield "127.0.0.1"
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()


def test_arm_reads_state_and_reaches_a_target(franka_sim):
    with FrankaArm(FrankaArmConfig(host=franka_sim)) as arm:
        assert isinstance(arm, Arm)
        s0 = arm.state()
        assert s0.q.shape == (7,) and s0.qd.shape == (7,) and np.isfinite(s0.q).all()
        target = s0.q.copy()
        target[0] += 0.2
        target[3] -= 0.1
        arm.command(target)
        assert arm.wait_until(target, 0.03, timeout_s=30.0), (arm.state().q - target).round(3)
        s1 = arm.state()
        assert s1.time_s > s0.time_s and arm.states_read > 10
        with pytest.raises(ValueError, match=r"q_target\[3\].*outside the limits"):
            arm.command(np.where(np.arange(7) == 3, 0.5, target))  # joint 4 must stay below -0.1518
        with pytest.raises(ValueError, match="finite"):
            arm.command(np.full(7, np.nan))
        with pytest.raises(ValueError, match="shape"):
            arm.command(np.zeros(6))
    arm.close()  # idempotent
    with pytest.raises(RuntimeError, match="not connected"):
        arm.state()
