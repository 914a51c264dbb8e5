"""The issue's run-level check: ``manicast stream --as skeleton`` -> ``manicast run`` on loopback.

One recording is streamed three times by ``manicast stream``'s server on loopback (a marker set
per person; a Motive skeleton in global, then in local skeleton coordinates), and each stream is
read by a real ``manicast run --source natnet:127.0.0.1:PORT --robot sim --record DIR`` (the NatNet
source, the live loop's three threads, the watchdog, the sim arm). The runs are threaded against
the wall clock, so which frames each run receives and forecasts depends on the machine's load;
what must hold whatever the timing: every recorded step planned with the forecast the
marker-set stream of the recording gives at that step's frame (the recording's per-step
``frame``; ``forecast_final`` and ``forecast_wrists`` are that forecast), computed here frame by
frame from the recorded joints through the live pipeline's own history buffer and forecaster
step, for the frames the run received. The marker-set run and the global-skeleton run (its
mapped bones are placed at the recorded float32 joints) match it bit for bit; the local-skeleton
run (composed along the bone hierarchy by the source: float32 rounding, within 2e-6 m) to float32
precision. Forecasters: CVM (``manicast run``'s default) and a seeded, untrained STSGCN checkpoint
(a network's forecast, not a linear extrapolation), both on one torch thread as the run's.

This check found that ``manicast run`` could not read a skeleton stream at all (it waited for a
marker set in the model definition) nor a local-coordinates one (no setting reached the source).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from manicast.cli import main
from manicast.data.comad import write_comad_episode
from manicast.data.synth.generate import generate_episode, participants
from manicast.forecast.checkpoint import save_checkpoint
from manicast.forecast.stsgcn import STSGCN
from manicast.runtime.history import HistoryBuffer
from manicast.runtime.live import forecast_now
from manicast.sim.forecasts import resolve_forecaster
from manicast.sim.playback import Playback, PlaybackSource
from manicast.sim.recording import Recording
from manicast.skeleton import WRIST_INDICES
from manicast.tasks.registry import make_task

pytest.importorskip("natnet", reason="the NatNet source needs the natnet package (extra 'live')")

from manicast.runtime.natnet_server import NatNetServer, StreamConfig  # noqa: E402
from manicast.runtime.session import load_episode  # noqa: E402

SMALL = ["--particles", "48", "--horizon", "10", "--threads", "1", "--set", "settle_s=0.2"]
DURATION_S = "2.5"


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    episode = generate_episode("reactive_stirring", 0, participants(0), 0, quick=True).episode
    root = tmp_path_factory.mktemp("skeleton_run")
    path = write_comad_episode(episode, root / "stirring_0.json")
    torch.manual_seed(0)
    checkpoint = save_checkpoint(root / "stsgcn.pt", STSGCN(), {"recipe": "scratch", "heading": "canonical"})
    return path, checkpoint


def _run_argv(port: int, path: Path) -> list[str]:
    """``manicast run`` of the stirring task against the stream on ``port``, the scene of ``path``."""
    return ["run", "--source", f"natnet:127.0.0.1:{port}", "--task", "stirring", "--episode", str(path)]


def _stream_and_run(path: Path, forecaster: str, out: Path, **stream: str) -> Recording:
    """``manicast stream``'s server on ``path`` (``StreamConfig(**stream)``), ``manicast run`` against it."""
    episode = load_episode(path)
    with NatNetServer(episode, StreamConfig(command_port=0, **stream)) as server:
        argv = [*_run_argv(server.port, path), "--forecaster", forecaster, "--duration", DURATION_S]
        if "skeleton_coordinates" in stream:  # as a lab sets it to Motive's streaming setting
            argv += ["--skeleton-coordinates", stream["skeleton_coordinates"], "--track", "skeleton"]
        assert main([*argv, "--record", str(out), *SMALL]) == 0
    return Recording.load(out / "run.npz")


def _reference(path: Path, forecaster: str, rec: Recording) -> dict[int, np.ndarray]:
    """``(T_fut, J, 3)`` forecasts of the marker-set stream of ``path`` at every frame ``rec`` forecast from.

    The recording's partner as the marker-set stream sends it (the recorded float32 joints at
    each frame), fed through the live pipeline's own parts (the streaming history buffer and
    :func:`~manicast.runtime.live.forecast_now`) frame by frame, for exactly the frames the run
    received (a frame the run lost changes its histories, so the reference must lose it too).
    """
    episode = load_episode(path)
    _, roles = make_task("stirring", episode)
    playback = PlaybackSource(Playback(episode, roles.partner))
    model = resolve_forecaster(forecaster)
    wanted = {int(f) for f in rec.frame}
    buffer, out = HistoryBuffer(), {}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the run (LiveConfig's planner.threads=1): the same kernels
    try:
        for k in np.rint(rec.frame_times * 120).astype(int):
            assert buffer.push(playback.observation(int(k)))
            if int(k) in wanted:
                history = buffer.latest()
                assert history is not None and history.frame == k
                out[int(k)] = forecast_now(model, history)[1]
    finally:
        torch.set_num_threads(threads)
    return out


def _received_wrists(episode, rec: Recording) -> np.ndarray:
    """``(F, 2, 3)`` the partner's recorded wrists at every frame ``rec`` received (float64)."""
    _, roles = make_task("stirring", episode)
    playback = PlaybackSource(Playback(episode, roles.partner))
    frames = np.rint(rec.frame_times * 120).astype(int)
    return np.array(
        [playback.observation(int(k)).joints[list(WRIST_INDICES)] for k in frames], dtype=np.float64
    )


@pytest.mark.parametrize("forecaster", ["cvm", "stsgcn"])
def test_skeleton_stream_runs_reach_the_marker_set_stream_forecasts(recording, forecaster, tmp_path):
    path, checkpoint = recording
    model = "cvm" if forecaster == "cvm" else str(checkpoint)
    runs = {"markers": _stream_and_run(path, model, tmp_path / "markers")}
    for coordinates in ("global", "local"):
        runs[coordinates] = _stream_and_run(
            path, model, tmp_path / coordinates, content="skeleton", skeleton_coordinates=coordinates
        )
    episode = load_episode(path)
    wrists = list(WRIST_INDICES)
    by_frame = {}
    for name, rec in runs.items():
        assert rec.num_steps >= 1 and rec.meta["live"]["forecast_failures"] == 0, name
        # Every received frame: the partner's recorded wrists (the skeleton's Hand bones).
        truth = _received_wrists(episode, rec)
        # Every recorded step: the forecast the marker-set stream gives at that step's frame.
        reference = _reference(path, model, rec)
        final = np.array([reference[int(k)][-1] for k in rec.frame], dtype=np.float64)
        horizon = np.array([reference[int(k)][:, wrists] for k in rec.frame], dtype=np.float64)
        if name == "local":  # composed along the bone hierarchy: float32 rounding, a few ulps of ~1 m
            np.testing.assert_allclose(rec.frame_wrists, truth, rtol=0, atol=2e-6)
            np.testing.assert_allclose(rec.forecast_final, final, rtol=0, atol=1e-5)
            np.testing.assert_allclose(rec.forecast_wrists, horizon, rtol=0, atol=1e-5)
        else:  # the marker set, and the global skeleton whose mapped bones are the recorded joints
            np.testing.assert_array_equal(rec.frame_wrists, truth, err_msg=name)
            np.testing.assert_array_equal(rec.forecast_final, final, err_msg=name)
            np.testing.assert_array_equal(rec.forecast_wrists, horizon, err_msg=name)
        by_frame[name] = {int(k): rec.forecast_final[i] for i, k in enumerate(rec.frame)}
    # Where two runs planned with the forecast of the same frame, they planned with the same forecast.
    for name in ("global", "local"):
        for k in set(by_frame["markers"]) & set(by_frame[name]):
            np.testing.assert_allclose(by_frame[name][k], by_frame["markers"][k], rtol=0, atol=1e-5)


def test_run_takes_a_joint_map_for_the_stream(recording, tmp_path, capsys):
    # A lab's own marker names: a map that reads each wrist from the other side's marker. The run
    # must track the set by those names and record the wrists swapped (the map reached the source).
    import json

    from manicast.runtime.interfaces import OBSERVATION_JOINTS

    path, _ = recording
    swapped = {j: j for j in OBSERVATION_JOINTS} | {"LWristOut": "RWristOut", "RWristOut": "LWristOut"}
    (tmp_path / "map.json").write_text(json.dumps(swapped), encoding="utf-8")
    (tmp_path / "bad.json").write_text(json.dumps({"LWristOut": "X"}), encoding="utf-8")
    episode = load_episode(path)
    with NatNetServer(episode, StreamConfig(command_port=0)) as server:
        argv = _run_argv(server.port, path)
        assert main([*argv, "--joint-map", str(tmp_path / "bad.json"), *SMALL]) != 0
        assert "bad.json: joint map: lacks required joint 'BackTop'" in capsys.readouterr().err
        argv += [
            "--duration",
            "1.0",
            "--joint-map",
            str(tmp_path / "map.json"),
            "--record",
            str(tmp_path / "run"),
        ]
        assert main([*argv, *SMALL]) == 0
    rec = Recording.load(tmp_path / "run" / "run.npz")
    truth = _received_wrists(episode, rec)
    assert len(truth) > 0
    np.testing.assert_array_equal(rec.frame_wrists, truth[:, ::-1])


def test_run_receives_a_multicast_only_stream(recording, tmp_path):
    # Motive in multicast mode: frames only to the group's data port (none unicast). A real
    # `manicast run --multicast GROUP --data-port PORT` must receive them and plan.
    import socket

    path, _ = recording
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        data_port = int(probe.getsockname()[1])
    episode = load_episode(path)
    config = StreamConfig(command_port=0, data_port=data_port, multicast_group="239.255.42.99", unicast=False)
    with NatNetServer(episode, config) as server:
        argv = _run_argv(server.port, path)
        argv += ["--multicast", "239.255.42.99", "--data-port", str(data_port), "--duration", "1.0"]
        assert main([*argv, "--record", str(tmp_path / "run"), *SMALL]) == 0
    rec = Recording.load(tmp_path / "run" / "run.npz")
    assert rec.num_steps >= 1 and len(rec.frame_times) > 60  # about 1.2 s of 120 Hz frames
    np.testing.assert_array_equal(rec.frame_wrists, _received_wrists(episode, rec))
