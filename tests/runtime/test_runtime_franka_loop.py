"""The closed loop against franka-sim: ``manicast stream`` -> ``manicast run --robot franka:127.0.0.1``.

Each test streams a generated episode with the NatNet server on loopback, runs ``manicast run``
(the CLI's session path: task, forecaster, MPC, safety watchdog, the :class:`FrankaArm` and its
1 kHz motion generator) against franka-sim, which enforces the FR3 motion limits, and compares the
recording with the offline evaluation of the same episode (``run_episode``, same planner). Small
planner (32 particles, horizon 10) so the MPC mostly keeps its 20 ms on the shared 2-core machine.

Tolerances, from measured spread (docs/live.md): franka-sim ran at 0.5-0.8x real time, the run's
MPC steps missed their 20 ms deadline 4-57 % of the time, and the default watchdog brakes the arm
after three late steps in a row (``--mpc-late-allowed 1000`` here, so the arm moves at all; a
stalled planner is still stopped after the 100 ms planner timeout, and the stale-stream limit
stays at its 50 ms default, which the stream-death check relies on).
"""

from __future__ import annotations

import contextlib
import io
import logging
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from test_runtime_franka import (
    REALTIME,
    franka_sim_server,
    limit_violations,
    log_size,
    skip_if_sim_stalled,
)  # skips without franka-sim

from manicast.cli import main
from manicast.config_overrides import apply_values
from manicast.data.comad import write_comad_directory
from manicast.data.synth.generate import generate_episode, participants
from manicast.forecast.baselines import ConstantVelocity
from manicast.robot.config import JointLimits
from manicast.runtime.franka_motion import MotionProfileConfig
from manicast.sim.recording import Recording
from manicast.sim.rollout import ClosedLoopConfig, run_episode
from manicast.tasks.registry import make_task
from manicast.tasks.stirring.metrics import reference_events, stirring_metrics

pytest.importorskip("natnet", reason="the NatNet source needs the natnet package (extra 'live')")
from manicast.runtime.natnet_server import NatNetServer, StreamConfig  # noqa: E402

logger = logging.getLogger(__name__)

PLANNER = {"mpc.mppi.num_particles": 32, "mpc.mppi.horizon": 10}
#: Not timed at start (the stream is killed a fixed number of frames after it starts).
CLI_PLANNER = ["--particles", "32", "--horizon", "10", "--threads", "1", "--set", "sizing.mode=off"]
STALE_AFTER_S = 0.05  # the watchdog's default
MPC_PERIOD_S = 0.02


@pytest.fixture(scope="module")
def franka_sim(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("franka_loop")
    with franka_sim_server(workdir) as host:
        yield host, workdir


def _episode(kind: str, index: int, root: Path):
    """A generated episode written in the release layout (its annotations say the handover events)."""
    episode = generate_episode(kind, index, participants(0), 0, quick=True).episode
    episode.metadata["split"] = "test"
    paths = write_comad_directory([episode], root)
    return episode, next(p for p in paths if p.name == f"{episode.name}.json")


def _offline(episode, task_name: str, duration_s: float) -> Recording:
    task, roles = make_task(task_name, episode)
    config = apply_values(ClosedLoopConfig(threads=1, end_s=duration_s), PLANNER)
    return run_episode(episode, roles.partner, task, ConstantVelocity(), config)


def _kill_at(server: NatNetServer, frames: int, done: threading.Event) -> threading.Thread:
    """Close the stream (the mocap system dies) once it has sent ``frames`` frames."""

    def watch() -> None:
        while not done.is_set():
            if server.frames_sent >= frames:
                server.close()
                return
            time.sleep(0.001)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread


def _run(host: str, episode, path: Path, task: str, duration_s: float, out: Path, kill_frames: int | None):
    done = threading.Event()
    errors = io.StringIO()
    with NatNetServer(episode, StreamConfig(command_port=0)) as server:
        watcher = None if kill_frames is None else _kill_at(server, kill_frames, done)
        args = ["run", "--source", f"natnet:127.0.0.1:{server.port}", "--robot", f"franka:{host}"]
        args += ["--task", task, "--episode", str(path), "--duration", str(duration_s), "--record", str(out)]
        with contextlib.redirect_stderr(errors):
            code = main([*args, "--mpc-late-allowed", "1000", *CLI_PLANNER])
        done.set()
        if watcher is not None:
            watcher.join()
    sys.stderr.write(errors.getvalue())
    if code:
        skip_if_sim_stalled(errors.getvalue(), f"the {task} closed loop")
    assert code == 0, errors.getvalue()
    return Recording.load(out / "run.npz")


def _path_m(ee: np.ndarray, mask: np.ndarray) -> float:
    """End-effector path length in metres over the steps in ``mask`` (and the step before each)."""
    step = np.linalg.norm(np.diff(ee, axis=0), axis=1)
    return float(step[mask[1:]].sum())


@REALTIME
def test_stirring_stops_for_the_partner_resumes_and_brakes_when_the_stream_dies(franka_sim, tmp_path):
    host, workdir = franka_sim
    start_log = log_size(workdir)
    episode, path = _episode("reactive_stirring", 0, tmp_path / "data")
    kill_s = 8.0  # the partner reaches into the pot at ~5.1 s and is out at ~6.1 s
    offline = _offline(episode, "stirring", kill_s)
    rec = _run(host, episode, path, "stirring", 10.0, tmp_path / "run", kill_frames=int(kill_s * 120))
    assert rec.meta["robot"] == f"franka:{host}" and np.isfinite(rec.q).all()
    # Steps whose stream time is not later than an earlier step's are left out: LiveRun's stream
    # clock (newest frame + wall time since) can step back when a frame arrives early (measured
    # 2.5697 s then 2.5344 s), and the metrics need increasing times.
    increasing = np.r_[True, rec.times[1:] > np.maximum.accumulate(rec.times)[:-1]]
    live = (rec.times <= kill_s) & increasing
    rest_off, rest_live = offline.mode_mask("rest"), rec.mode_mask("rest") & live
    # The planning metrics of the live run against the offline run's rest events: it stops and
    # restarts within 0.5 s of it (measured -46 / -30 ms at load 11; the sim arm's test allows the
    # same 0.5 s for the MPC stalls of the shared machine).
    events = reference_events(offline.times, rest_off)
    assert len(events) == 1 and events[0].restart_s is not None
    timing = stirring_metrics([(rec.times[live], rest_live[live], events)]).events[0]
    assert timing.stop_gain_ms is not None and abs(timing.stop_gain_ms) <= 500
    assert timing.restart_gain_ms is not None and abs(timing.restart_gain_ms) <= 500
    aligned = np.searchsorted(offline.times, rec.times[live]).clip(0, offline.num_steps - 1)
    assert np.mean(rest_off[aligned] == rest_live[live]) >= 0.85
    # The arm stirs before and after the reach: measured 0.12-0.20 m of end-effector path before
    # (offline 0.22 m) and 0.02-0.03 m in the 1.7 s after (offline 0.11 m); the watchdog holds
    # the arm after every MPC overrun and stale gap of the loaded machine.
    before = live & (rec.times < events[0].stop_s)
    after = live & (rec.times > events[0].restart_s + 0.2)
    agree = float(np.mean(rest_off[aligned] == rest_live[live]))
    paths = (_path_m(rec.ee, before), _path_m(rec.ee, after))
    logger.info(
        "stirring: gains stop %s restart %s ms, modes agree %.3f, path %s m",
        timing.stop_gain_ms,
        timing.restart_gain_ms,
        agree,
        paths,
    )
    assert _path_m(rec.ee, before) > 0.08 and _path_m(rec.ee, after) > 0.02
    # The stream dies at kill_s: the watchdog sees it stale after 50 ms and brakes; the arm's
    # measured joint velocities (franka-sim's) are zero within one control period plus the
    # braking time (the motion generator decelerates at 5 rad/s^2: |qd| / 5 plus 0.1 s of jerk
    # ramps and settling), |qd| the fastest from the step before the kill to the brake (the
    # stirring's velocity swings: one run had 0.046 rad/s at the kill, 0.108 rad/s 41 ms later,
    # and a bound from the former failed by 3 ms).
    assert any(e["kind"] == "stale" for e in rec.meta["safety_events"])
    qd = np.abs(rec.qd)
    first = np.searchsorted(rec.times, kill_s) - 1
    last = np.searchsorted(rec.times, kill_s + STALE_AFTER_S + MPC_PERIOD_S, side="right")
    at_kill = qd[first:last].max()
    braking_s = at_kill / MotionProfileConfig().a_max.min() + 0.1
    settled = rec.times > kill_s + STALE_AFTER_S + MPC_PERIOD_S + braking_s
    moving = rec.times[(rec.times > kill_s) & (qd.max(axis=1) >= 0.01)]
    logger.info(
        "stream death: |qd| %.3f rad/s to the brake, bound %.3f s, last step >= 0.01 rad/s %.3f s after",
        at_kill,
        STALE_AFTER_S + MPC_PERIOD_S + braking_s,
        (moving.max() - kill_s) if moving.size else 0.0,
    )
    assert settled.sum() >= 10  # the run went on (idle timeout 1 s after the last frame)
    assert qd[settled].max() < 0.01, (at_kill, qd[settled].max(axis=1).round(4))
    assert (qd <= np.asarray(JointLimits().v_max)).all()
    assert limit_violations(workdir, start_log) == []


@REALTIME
def test_handover_reaches_for_the_forecast_location(franka_sim, tmp_path):
    host, workdir = franka_sim
    start_log = log_size(workdir)
    episode, path = _episode("handover", 2, tmp_path / "data")  # object in hand 2.1-4.0 s
    duration = 6.0
    offline = _offline(episode, "handover", duration)
    rec = _run(host, episode, path, "handover", duration, tmp_path / "run", kill_frames=None)
    # Modes agree on most aligned steps. The live mode switches move by a few tenths of a second
    # against the offline run (the detection sees forecasts of frames that arrive when they do):
    # agreement on the `wait` mode was 0.81 and 0.84 in two of about 30 runs, once with the live
    # `finish` starting 0.75 s earlier; 0.75 keeps those (the reach itself is checked below).
    for mode in ("wait", "reach", "finish"):
        aligned = np.searchsorted(offline.times, rec.times).clip(0, offline.num_steps - 1)
        assert np.mean(offline.mode_mask(mode)[aligned] == rec.mode_mask(mode)) >= 0.75, mode
    # While reaching, the target is the grasp pose of the forecast wrist: the arm closes on it
    # (measured live 0.80 -> 0.04 m at the closest, offline 0.81 -> 0.045 m).
    distances = []
    for r in (rec, offline):
        reaching = np.flatnonzero(r.mode_mask("reach") | r.mode_mask("finish"))
        d = np.linalg.norm(r.ee - r.target, axis=1)[reaching]
        assert d[0] > 0.5
        distances.append(d.min())
    logger.info("handover: closest end effector to the grasp target live %.3f m, offline %.3f m", *distances)
    assert distances[0] < 0.15 and abs(distances[0] - distances[1]) < 0.05, distances
    assert limit_violations(workdir, start_log) == []
