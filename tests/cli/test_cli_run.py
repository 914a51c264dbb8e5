"""``manicast run`` and ``manicast bench runtime`` on loopback (replay, NatNet stream, sim robot)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from manicast.cli import main
from manicast.config_overrides import apply_values
from manicast.data.comad import write_comad_episode
from manicast.data.synth.generate import generate_episode, participants
from manicast.forecast.baselines import ConstantVelocity
from manicast.runtime.sizing import DEFAULT_LADDER
from manicast.sim.recording import Recording
from manicast.sim.rollout import ClosedLoopConfig, run_episode
from manicast.tasks.registry import make_task
from manicast.tasks.stirring.metrics import reference_events

pytest.importorskip("natnet", reason="the NatNet source needs the natnet package (extra 'live')")
from manicast.runtime.natnet_server import NatNetServer, StreamConfig  # noqa: E402

#: A small planner, not timed at start (checking a given size measures it for about 110 steps
#: first, seconds under load, while a test's stream already plays; see test_runtime_sizing.py).
SMALL = ["--particles", "48", "--horizon", "10", "--threads", "1", "--set", "sizing.mode=off"]


@pytest.fixture(scope="module")
def stirring(tmp_path_factory):
    episode = generate_episode("reactive_stirring", 0, participants(0), 0, quick=True).episode
    path = write_comad_episode(episode, tmp_path_factory.mktemp("run") / "stirring_0.json")
    return episode, path


def test_replay_run_records_in_the_offline_format_and_never_overwrites(stirring, tmp_path, capsys):
    _, path = stirring
    out = tmp_path / "rec"
    args = ["run", "--source", f"replay:{path}", "--task", "stirring", "--duration", "1.5", *SMALL]
    assert main([*args, "--record", str(out)]) == 0
    rec = Recording.load(out / "run.npz")
    assert rec.meta["task"] == "stirring" and rec.meta["robot"] == "sim"
    assert rec.num_steps > 20 and np.isfinite(rec.q).all() and np.isfinite(rec.distance).all()
    assert len(rec.frame_times) > 100
    live = json.loads((out / "live.json").read_text())
    assert set(live) >= {"mpc_deadline_miss_percent", "forecast_deadline_miss_percent", "frame_to_command_ms"}
    assert "MPC steps" in capsys.readouterr().out
    events = rec.meta["safety_events"]  # the watchdog sat between the loop and the arm
    assert events and events[0]["kind"] == "holding"  # it starts holding, resumes on clean data
    kinds = {"stale", "implausible", "forecast_failure", "mpc_overrun", "planner_silent"}
    kinds |= {"command_rejected", "command_clipped", "mpc_late", "braking", "holding", "resumed"}
    assert {e["kind"] for e in events} <= kinds
    assert main([*args, "--record", str(out)]) == 1
    assert "never overwrites another" in capsys.readouterr().err


def rest_onsets(times: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """Times of the steps where stirring turns to rest (not a recording that starts at rest)."""
    return times[1:][rest[1:] & ~rest[:-1]]


#: The live recording may start this late into the stream (its 1 s settle takes wall time while
#: the stream plays on: 0.7-3.1 s measured at load 9-12, nice 19); the offline run covers it.
LATE_START_S = 6.0


def test_natnet_stream_to_run_stops_stirring_like_the_offline_run(stirring, tmp_path):
    # manicast stream (in process) -> manicast run --source natnet: --robot sim, against the offline
    # run of the same stream times. Wall clock, shared 2-core machine. Measured (21 runs, nice 19,
    # load 9-12, 22-87 % of the MPC steps late): the first live rest step within 0.02 s of the
    # offline one, the modes agreeing on 89-100 % of the time-aligned steps (comparing past the
    # offline run's end, as this test did then). Tolerances: onsets within 0.5 s (an MPC thread
    # stall; one of 0.3 s was seen), >= 85 % agreement. The comparison is per
    # onset inside the live recording, as its start depends on the load (a run whose first rest
    # step came at 5.64 s, likely a start past the first onset at 5.08 s, failed the older check).
    episode, path = stirring
    duration = 8.0
    out = tmp_path / "natnet"
    task, roles = make_task("stirring", episode)
    config = apply_values(
        ClosedLoopConfig(threads=1, end_s=duration + LATE_START_S),
        {"mpc.mppi.num_particles": 48, "mpc.mppi.horizon": 10},
    )
    offline = run_episode(episode, roles.partner, task, ConstantVelocity(), config)
    with NatNetServer(episode, StreamConfig(command_port=0)) as server:
        source = f"natnet:127.0.0.1:{server.port}"
        args = ["run", "--source", source, "--task", "stirring", "--episode", str(path)]
        assert main([*args, "--duration", str(duration), "--record", str(out), *SMALL]) == 0
    rec = Recording.load(out / "run.npz")
    assert rec.meta["partner"] == roles.partner
    assert rec.times[0] < LATE_START_S, f"the live recording started {rec.times[0]:.2f} s into the stream"
    assert np.all(np.diff(rec.times) > 0)
    rest_off, rest_live = offline.mode_mask("rest"), rec.mode_mask("rest")
    onsets_off, onsets_live = rest_onsets(offline.times, rest_off), rest_onsets(rec.times, rest_live)
    assert len(onsets_live) >= 1, (rec.times[0], rec.times[-1], onsets_off)
    for t in onsets_live:  # every live onset is an offline one
        assert np.abs(onsets_off - t).min() <= 0.5, (t, onsets_off)
    for t in onsets_off[(onsets_off > rec.times[0] + 0.5) & (onsets_off < rec.times[-1] - 0.5)]:
        assert np.abs(onsets_live - t).min() <= 0.5, (t, onsets_live)  # and every offline one inside
    inside = rec.times <= offline.times[-1]
    aligned = np.searchsorted(offline.times, rec.times[inside]).clip(0, offline.num_steps - 1)
    assert np.mean(rest_off[aligned] == rest_live[inside]) >= 0.85
    # The planning metrics read the live recording as they read an offline one.
    assert len(reference_events(rec.times, rest_live)) >= 1


def test_run_with_the_live_view(stirring, capsys):
    pytest.importorskip("viser")
    _, path = stirring
    args = ["run", "--source", f"replay:{path}", "--task", "stirring", "--duration", "1", "--view", "0"]
    assert main([*args, *SMALL]) == 0
    out = capsys.readouterr().out
    assert "live view at http://127.0.0.1:" in out and "MPC steps" in out


def test_bench_runtime_json(stirring, capsys):
    _, path = stirring
    short_sizing = ["--set", "sizing.steps=20", "--set", "sizing.warmup_steps=3"]
    assert (
        main(["bench", "runtime", "--source", str(path), "--duration", "1.5", "--json", *short_sizing]) == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert 0.0 <= out["mpc_deadline_miss_percent"] <= 100.0
    assert 0.0 <= out["forecast_deadline_miss_percent"] <= 100.0
    assert out["frame_to_command_ms"]["p50"] <= out["frame_to_command_ms"]["p99"]
    assert out["mpc_ticks"] > 0 and out["cpu_share"] > 0
    assert out["mpc_step_ms"]["p50"] <= out["mpc_step_ms"]["p99"]
    # no size given: sized at start, from the ladder (which size depends on the machine's load)
    sizing = out["planner_sizing"]
    final = (
        sizing["steps_down"][-1]["to"]
        if sizing["steps_down"]
        else f"{sizing['particles']}x{sizing['horizon']}"
    )
    assert sizing["mode"] == "ladder" and f"{out['particles']}x{out['horizon']}" == final
    assert f"{out['particles']}x{out['horizon']}" in DEFAULT_LADDER
    assert out["safety_stopped_percent"] is None or 0.0 <= out["safety_stopped_percent"] <= 100.0
    parts = out["latency_parts_ms"]
    assert set(parts) == {"frame_to_ready", "ready_to_tick", "tick_to_command", "tick_late"}
    assert all(v["p50"] <= v["p99"] for v in parts.values())


def test_run_errors(stirring, capsys):
    _, path = stirring
    assert main(["run", "--source", "file:x", "--task", "stirring"]) == 1
    assert "replay:FILE or natnet" in capsys.readouterr().err
    assert main(["run", "--source", "natnet:127.0.0.1", "--task", "handover"]) == 1  # needs its events
    assert "--episode FILE" in capsys.readouterr().err
    assert main(["run", "--source", f"replay:{path}", "--robot", "ur5", "--task", "stirring"]) == 1
    assert "sim or franka" in capsys.readouterr().err
    assert main(["bench", "runtime", "--source", str(path), "--duration", "60"]) == 1
    assert "--duration 60 s" in capsys.readouterr().err


def test_run_refuses_a_record_directory_that_holds_files(stirring, tmp_path, capsys):
    # The one policy of run directories (manicast.rundirs): a new or empty directory, refused
    # before the run starts; a user's file in it is never touched.
    _, path = stirring
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("a user's file\n")
    args = ["run", "--source", f"replay:{path}", "--task", "stirring", "--duration", "0.5", *SMALL]
    assert main([*args, "--record", str(out)]) == 1
    err = capsys.readouterr().err
    assert "--record" in err and "already holds files" in err and "notes.txt" in err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main([*args, "--record", str(empty)]) == 0
    assert sorted(p.name for p in empty.iterdir()) == ["config.json", "live.json", "run.npz"]
    saved = json.loads((empty / "config.json").read_text())
    assert saved["live"]["planner"]["mpc"]["mppi"]["num_particles"] == 48


@pytest.mark.parametrize("content", ["markers", "skeleton"])
def test_run_names_a_missing_marker_set_and_lists_the_streams(stirring, capsys, content):
    episode, path = stirring
    with NatNetServer(episode, StreamConfig(command_port=0, content=content)) as server:
        source = f"natnet:127.0.0.1:{server.port}"
        args = ["run", "--source", source, "--task", "stirring", "--episode", str(path), *SMALL]
        assert main([*args, "--person", "Nobody", "--duration", "1"]) == 1
    err = capsys.readouterr().err
    assert "no marker set or skeleton 'Nobody'" in err and "no frame from the source" not in err
    assert "no model definition" not in err  # a skeleton-only stream has one too
    size = f"({len(episode.joint_names)} markers)" if content == "markers" else "(13 bones)"
    for name in episode.persons:  # every asset the stream has, by name and size
        assert f"{name!r} {size}" in err, (name, err)
