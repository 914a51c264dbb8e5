"""Arms and sources by name: a third arm registered in a test runs ``manicast run``; NatNet's flags.

The toy arm below is none of the runtime's classes: it is registered by name
(:func:`manicast.runtime.registry.register_arm`) and declares its capabilities, and ``manicast
run --robot toyarm:...`` drives it without an edit to ``runtime/``. The NatNet flags (``--up-axis``,
``--local``) are checked against a y-up stream on loopback: ``manicast stream``'s server sends a
recording's positions as they are, so the recording is turned to y up (as Motive streams) first.
"""

from __future__ import annotations

import threading
from dataclasses import replace

import numpy as np
import pytest

from manicast.cli import main
from manicast.data.comad import write_comad_episode
from manicast.data.rotations import up_axis_rotation
from manicast.data.synth.generate import generate_episode, participants
from manicast.robot.config import FrankaConfig
from manicast.runtime.interfaces import ArmCapabilities, ArmState
from manicast.runtime.registry import ArmContext, ArmKind, register_arm, unregister_arm
from manicast.sim.playback import Playback, PlaybackSource
from manicast.sim.recording import Recording
from manicast.skeleton import WRIST_INDICES
from manicast.tasks.registry import make_task

SMALL = [
    "--particles",
    "48",
    "--horizon",
    "10",
    "--threads",
    "1",
    "--set",
    "sizing.mode=off",
]  # not timed at start


@pytest.fixture(scope="module")
def stirring(tmp_path_factory):
    episode = generate_episode("reactive_stirring", 0, participants(0), 0, quick=True).episode
    path = write_comad_episode(episode, tmp_path_factory.mktemp("registry") / "stirring_0.json")
    return episode, path


class ToyArm:
    """A position-controlled arm that is at each target one command later (no velocity limit of its own)."""

    def __init__(self, name: str, context: ArmContext) -> None:
        self.name = name
        self.period_s = context.period_s
        self.q = np.asarray(context.start_q, dtype=np.float64).copy()
        self.qd = np.zeros(7)
        self.time_s = 0.0
        self.targets: list[np.ndarray] = []
        self.closed = False
        self.lock = threading.Lock()
        # It stops as fast as the datasheet allows, needs no settle, is planned from its command.
        limits = FrankaConfig().limits
        self.capabilities = ArmCapabilities(stop=limits, settles=False, plans_from_command=True)

    def state(self) -> ArmState:
        with self.lock:
            return ArmState(self.time_s, self.q.copy(), self.qd.copy())

    def command(self, q_target: np.ndarray, acceleration: np.ndarray | None = None) -> None:
        q = np.asarray(q_target, dtype=np.float64)
        assert q.shape == (7,) and np.isfinite(q).all()
        with self.lock:
            self.qd = (q - self.q) / self.period_s
            self.q = q.copy()
            self.time_s += self.period_s
            self.targets.append(q.copy())

    def close(self) -> None:
        self.closed = True


def test_a_third_arm_registered_by_name_runs_manicast_run(stirring, tmp_path):
    _, path = stirring
    opened: list[ToyArm] = []

    def open_toy(address: str, context: ArmContext) -> ToyArm:
        opened.append(ToyArm(address, context))
        return opened[-1]

    register_arm(ArmKind("toyarm", open_toy, "toyarm:NAME"))
    try:
        out = tmp_path / "toy"
        args = ["run", "--source", f"replay:{path}", "--robot", "toyarm:bench-1", "--task", "stirring"]
        assert main([*args, "--duration", "1.0", "--record", str(out), *SMALL]) == 0
    finally:
        unregister_arm("toyarm")
    (arm,) = opened
    assert arm.name == "bench-1" and arm.closed
    rec = Recording.load(out / "run.npz")
    assert rec.meta["robot"] == "toyarm:bench-1" and rec.num_steps > 3
    # Its capabilities took effect: no settle steps, planned from its command.
    live = rec.meta["config"]["live"]
    assert live["planner"]["settle_s"] == 0.0 and live["plan_from_command"] is True
    # A command for each recorded step (and the watchdog's own while the planner was silent).
    assert len(arm.targets) >= rec.num_steps
    assert main(["run", "--source", f"replay:{path}", "--robot", "toyarm:x", "--task", "stirring"]) == 1


def test_unknown_kinds_and_settings_are_refused_by_name(stirring, capsys):
    _, path = stirring
    assert main(["run", "--source", f"replay:{path}", "--robot", "ur5", "--task", "stirring"]) == 1
    assert "robot: expected sim or franka:HOST (got 'ur5')" in capsys.readouterr().err
    assert main(["run", "--source", f"replay:{path}", "--up-axis", "y", "--task", "stirring"]) == 1
    assert "replay takes no setting 'up_axis'" in capsys.readouterr().err


def _y_up(episode):
    """The episode as a y-up system (Motive) streams it: ``p_yup = R^T p_zup`` for each position."""
    r = up_axis_rotation("y")
    persons = {
        name: replace(track, positions=(track.positions.astype(np.float64) @ r).astype(np.float32))
        for name, track in episode.persons.items()
    }
    return replace(episode, persons=persons)


def test_natnet_run_with_up_axis_y_and_local_reads_a_y_up_stream(stirring, tmp_path, capsys):
    pytest.importorskip("natnet", reason="the NatNet source needs the natnet package (extra 'live')")
    from manicast.runtime.natnet_server import NatNetServer, StreamConfig

    episode, path = stirring
    out = tmp_path / "yup"
    with NatNetServer(_y_up(episode), StreamConfig(command_port=0)) as server:
        source = f"natnet:127.0.0.1:{server.port}"
        args = ["run", "--source", source, "--task", "stirring", "--episode", str(path), *SMALL]
        flags = ["--up-axis", "y", "--local", "127.0.0.1", "--duration", "1.5", "--record", str(out)]
        assert main([*args, *flags]) == 0
    rec = Recording.load(out / "run.npz")
    assert rec.num_steps > 5 and len(rec.frame_times) > 60
    # Every received frame's wrists are the z-up recording's at that frame (rotated back exactly).
    _, roles = make_task("stirring", episode)
    playback = PlaybackSource(Playback(episode, roles.partner))
    frames = np.rint(rec.frame_times * 120).astype(int)
    truth = np.array([playback.observation(k).joints[list(WRIST_INDICES)] for k in frames])
    np.testing.assert_allclose(rec.frame_wrists, truth, atol=1e-5)
    bad = ["run", "--source", source, "--up-axis", "q", "--task", "stirring", "--episode", str(path)]
    assert main(bad) == 1
    assert "up_axis" in capsys.readouterr().err
