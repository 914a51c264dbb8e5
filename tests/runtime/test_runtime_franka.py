"""The Franka arm through pylibfranka against franka-sim (a libfranka-protocol server, MuJoCo).

franka-sim lives in its own virtual environment (it pins numpy 1.26 and mujoco < 3.3): set
``MANICAST_FRANKA_SIM_VENV`` to it, or make it at ``.venv-franka-sim`` in the repository root
(docs/live.md). Without it, or without pylibfranka, these tests skip.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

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

from manicast.robot.config import FrankaConfig  # noqa: E402
from manicast.runtime.franka_arm import FrankaArm, FrankaArmConfig  # noqa: E402
from manicast.runtime.safety import Fault, SafetyConfig, SafetyState, SafetyWatchdog  # noqa: E402


def test_unreachable_robot_is_a_connection_error():
    # Runs before the module's franka-sim starts: nothing listens on port 1337 yet.
    with pytest.raises(ConnectionError, match="127.0.0.2"):
        FrankaArm(FrankaArmConfig(host="127.0.0.2")).connect()


def _default_sigint() -> None:
    # A process started in the background by a non-interactive shell inherits SIGINT ignored, and
    # franka-sim (Python) then ignores the SIGINT that stops it: the fixture waited its 20 s and
    # killed it in every such run (measured). Reset it in the server's process.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@contextlib.contextmanager
def franka_sim_server(workdir: Path):
    """franka-sim on 127.0.0.1:1337 with the mesh-free model, enforcing the FR3 motion limits.

    ``--enforce-motion-limits`` makes it abort a motion whose commands break a limit (velocity,
    acceleration, jerk, position of the commanded signal) as the robot does; the arm then raises.
    """
    out = workdir / "fr3_mesh_free.xml"
    python = SIM_VENV / "bin" / "python"
    script = REPO / "src" / "manicast" / "runtime" / "franka_sim_model.py"
    subprocess.run([str(python), str(script), str(out)], check=True, timeout=120)
    env = dict(os.environ, FR3_MJCF=str(out))
    log = (workdir / "franka_sim.log").open("wb")
    server = subprocess.Popen(
        [str(SIM_VENV / "bin" / "run-franka-sim-server"), "--no-gripper", "--enforce-motion-limits"],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        preexec_fn=_default_sigint,
    )
    try:
        check = subprocess.run(
            [str(SIM_VENV / "bin" / "franka-sim-check"), "--timeout", "60"], capture_output=True, text=True
        )
        assert check.returncode == 0, check.stderr
        # libfranka's port is fixed: another franka-sim (another checkout's tests) makes this one
        # exit, and the check above would have been answered by that one.
        assert server.poll() is None, (
            f"franka-sim exited: is port 1337 in use? ({workdir / 'franka_sim.log'})"
        )
        yield "127.0.0.1"
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
        log.close()


def limit_violations(workdir: Path, since: int = 0) -> list[str]:
    """The motion-limit violations franka-sim logged (its log in ``workdir``) after byte ``since``."""
    text = (workdir / "franka_sim.log").read_bytes()[since:].decode("utf-8", errors="replace")
    return [line for line in text.splitlines() if "motion limit violated" in line]


def log_size(workdir: Path) -> int:
    """Bytes franka-sim has logged so far (for :func:`limit_violations`)."""
    return (workdir / "franka_sim.log").stat().st_size


#: The real-time tests (a 1 kHz loop in Python, a target every 20 ms, the whole closed loop) run
#: by default (CI too); ``MANICAST_FRANKA_SKIP_REALTIME=1`` skips them (e.g. on a machine too loaded
#: for a 1 kHz loop). Pass rate measured in docs/live.md ("The arm").
REALTIME = pytest.mark.skipif(
    os.environ.get("MANICAST_FRANKA_SKIP_REALTIME") == "1",
    reason="real-time franka-sim tests skipped (MANICAST_FRANKA_SKIP_REALTIME=1)",
)


@pytest.fixture(scope="module")
def franka_sim(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("franka")
    with franka_sim_server(workdir) as host:
        yield host, workdir


def test_arm_reads_state_and_reaches_a_target(franka_sim):
    host, workdir = franka_sim
    start_log = log_size(workdir)
    with FrankaArm(FrankaArmConfig(host=host)) as arm:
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
    assert limit_violations(workdir, start_log) == []


@REALTIME
def test_a_target_every_20_ms_is_followed_within_the_limits(franka_sim):
    # The 50 Hz MPC's pattern: a new target every 20 ms (a 0.2 rad, 0.5 Hz sine on joints 1 and
    # 4) for 3 s. Before the arm's own motion generator this blew franka-sim's state up within
    # 0.9 s. franka-sim enforces the motion limits (it would abort the motion and the arm raise).
    host, workdir = franka_sim
    start_log = log_size(workdir)
    limits = FrankaArmConfig().motion.limits
    with FrankaArm(FrankaArmConfig(host=host)) as arm:
        q0 = arm.state().q.copy()
        start = time.monotonic()
        measured, commanded = [], []
        while (t := time.monotonic() - start) < 3.0:
            target = q0 + np.sin(np.pi * t) * np.array([0.2, 0, 0, 0.1, 0, 0, 0])
            arm.command(target)
            time.sleep(0.02)
            measured.append(arm.state())
            commanded.append(arm.commanded())
        arm.command(q0)
        assert arm.wait_until(q0, 0.01, timeout_s=20.0), (arm.state().q - q0).round(3)
        reads, late, resynced = arm.states_read, arm.late_cycles, arm.resynced_values
    q = np.array([s.q for s in measured])
    qd = np.array([s.qd for s in measured])
    assert np.isfinite(q).all() and np.isfinite(qd).all()
    assert (np.abs(qd) <= np.asarray(limits.v_max)).all()
    # The servo follows the command: measured 2 mrad under the shared load (the MPC plans from
    # its command while within 0.05 rad of it, LiveConfig.tracking_tolerance_rad).
    logging.getLogger(__name__).info(
        "20 ms targets: |q - q_c| max %.4f rad, |qd| max %.3f rad/s, %d states, %d late, %d values resynced",
        np.abs(q - np.array(commanded)).max(),
        np.abs(qd).max(),
        reads,
        late,
        resynced,
    )
    assert np.abs(q - np.array(commanded)).max() < 0.02
    assert np.ptp(q[:, 0]) > 0.2  # it moved (0.4 rad peak to peak asked)
    assert reads > 1000 and limit_violations(workdir, start_log) == []


def _logged_stop(detail: str) -> tuple[float, float, np.ndarray]:
    """``(duration s, start s, rest (7,) rad)`` of a watchdog's ``braking`` event detail."""
    match = re.search(r"stopping in ([\d.]+) s from ([\d.]+) s, .* rest at \[([^\]]+)\] rad", detail)
    assert match is not None, detail
    return float(match[1]), float(match[2]), np.array([float(x) for x in match[3].split(",")])


def _stop_on_franka_sim(host: str, stop) -> tuple[Any, str, np.ndarray, np.ndarray, np.ndarray]:
    """Move joints 1 and 4 at 1 rad/s through a watchdog, fault, go on as the loop does.

    Everything runs on the robot's clock (its state's time, seconds): franka-sim on a loaded
    machine runs slower than the wall clock, and the stop is a motion in the robot's time.
    Returns the watchdog's stop (:class:`~manicast.runtime.safety.BrakeProfile`), its braking
    event's detail, and from the fault on the measured ``(N, 7)`` positions, ``(N, 7)``
    velocities and their ``(N,)`` robot times. ``stop``: the limits the watchdog plans
    the stop with (None: the arm's own, ``arm.capabilities.stop``).
    """
    direction = np.array([1.0, 0, 0, -0.5, 0, 0, 0])
    with FrankaArm(FrankaArmConfig(host=host)) as arm:

        def clock() -> float:
            return arm.state().time_s

        dog = SafetyWatchdog(arm, SafetyConfig(), FrankaConfig(), clock=clock, period_s=0.02, stop=stop)
        q0 = arm.state().q.copy()
        dog.guard.reset(q0)
        dog.mode = SafetyState.RUNNING  # driven by hand: no stream here, and no thread ticking
        start = next_command = clock()
        times, q, qd = [], [], []
        fault_s = None
        while (now := clock()) - start < 2.3:
            t = now - start
            if fault_s is None and t >= 0.8:  # 0.4 s ramp to 1 rad/s, 0.4 s at it, then the fault
                fault_s = now
                dog.fault(Fault.STALE, "test: the stream stopped", fault_s)
            if now >= next_command:  # a 50 Hz loop sending what the watchdog answers
                travelled = 1.25 * t * t if t < 0.4 else 0.2 + (t - 0.4)
                target, _ = dog.guard_command(q0 + travelled * direction, None, now)
                if target is not None:  # None: the arm brakes itself (capabilities.brakes_itself)
                    arm.command(target)
                next_command += 0.02
            if fault_s is not None:
                state = arm.state()
                times.append(state.time_s)
                q.append(state.q.copy())
                qd.append(state.qd.copy())
            time.sleep(0.001)
        detail = next(e.detail for e in reversed(dog.events) if e.kind == "braking")
    assert fault_s is not None and dog.brake_profile is not None
    return dog.brake_profile, detail, np.array(q), np.array(qd), np.array(times)


def _settled(q: np.ndarray, times: np.ndarray, rest: np.ndarray, within_rad: float = 1e-3) -> float:
    """When every joint is within ``within_rad`` of ``rest`` from then on (the time of the first sample)."""
    away = np.flatnonzero(np.abs(q - rest).max(axis=1) > within_rad)
    return float(times[min(away[-1] + 1, len(times) - 1)]) if away.size else float(times[0])


#: Tolerances of the logged stop against franka-sim's (measured at load 16-19 on 2 cores, robot
#: time, 1 rad/s: rest 0.3-0.4 mrad off the logged rest; settled within 1 mrad of it 0.085-0.115 s
#: after the logged stop does, the generator's linear tail near rest, about 6 / bandwidth = 60 ms,
#: plus its lag; planned with the datasheet's limits the log's rest is 5 cm off;
#: docs/live.md "The stop"): the arm rests within REST_TOL_RAD of the logged rest on every
#: joint and settles there (every joint within 1 mrad from then on) no earlier than 20 ms before
#: and no later than SETTLE_LATE_S after the logged stop. The Franka brakes itself
#: (FrankaArm.brake: its 1 kHz generator stops from its
#: own state within its motion limits, which the watchdog plans the logged stop with).
REST_TOL_RAD = 0.005
SETTLE_LATE_S = 0.15


def _compare(profile: Any, q: np.ndarray, times: np.ndarray) -> tuple[float, float, float]:
    """``(logged s, measured s, |rest - logged rest| max rad)``: each stop's settling time from its start."""
    logged_t = profile.t0 + np.linspace(0.0, profile.duration_s + 0.1, 2001)
    logged_q = np.array([profile.sample(t)[0] for t in logged_t])
    return (
        _settled(logged_q, logged_t, profile.q_end) - profile.t0,
        _settled(q, times, profile.q_end) - profile.t0,
        float(np.abs(q[-1] - profile.q_end).max()),
    )


@REALTIME
def test_the_stop_the_watchdog_logs_is_the_stop_the_arm_makes(franka_sim):
    host, workdir = franka_sim
    start_log = log_size(workdir)
    profile, detail, q, _, times = _stop_on_franka_sim(host, None)
    duration, _, rest = _logged_stop(detail)
    assert duration == pytest.approx(profile.duration_s, abs=1e-3)  # the log says what it planned
    np.testing.assert_allclose(rest, profile.q_end, atol=1e-4)
    logged_s, measured_s, off = _compare(profile, q, times)
    logging.getLogger(__name__).info(
        "stop: logged %.3f s (settled %.3f s); measured settled %.3f s, rest %.4f rad off",
        duration,
        logged_s,
        measured_s,
        off,
    )
    assert off <= REST_TOL_RAD
    assert -0.02 <= measured_s - logged_s <= SETTLE_LATE_S
    assert limit_violations(workdir, start_log) == []


@REALTIME
def test_a_stop_planned_with_the_datasheet_limits_is_not_the_arms(franka_sim):
    # The check above can fail: logged with the FR3 datasheet's acceleration and jerk (what the
    # watchdog planned with before), the stop the log describes is far shorter than the arm's.
    host, _ = franka_sim
    profile, _, q, _, times = _stop_on_franka_sim(host, FrankaConfig().limits)
    logged_s, measured_s, off = _compare(profile, q, times)
    logging.getLogger(__name__).info(
        "datasheet stop: logged settled %.3f s, measured %.3f s, rest %.4f rad off", logged_s, measured_s, off
    )
    assert off > 5 * REST_TOL_RAD  # the arm does not rest where this log says
