"""``manicast stream --joint-map``: a lab's recording with its own labels, streamed as the readers read it.

The real Vicon C3D sample (``tests/data/samples``) is streamed by ``manicast stream`` with a user
map file that differs from the Plug-in Gait preset (the wrists on the ``WRA`` markers instead of
``WRB``), read by a NatNet client on loopback: every received frame is the user map's reading of
the file (``read_episodes(..., joint_map=FILE)``), bit for bit, gaps included, not the preset's.
"""

from __future__ import annotations

import json
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from manicast.cli import main
from manicast.data.io import read_episodes
from manicast.data.joint_maps import PLUG_IN_GAIT_JOINT_MAP
from manicast.runtime.interfaces import OBSERVATION_JOINTS, HumanObservation

pytest.importorskip("ezc3d")
pytest.importorskip("natnet", reason="the NatNet source needs the natnet package (extra 'live')")

from manicast.runtime.natnet_source import NatNetHumanSource, NatNetSourceConfig  # noqa: E402

VICON = Path(__file__).parents[1] / "data" / "samples" / "Movement_trial.c3d"


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def test_stream_reads_the_recording_with_the_joint_map(tmp_path, capsys):
    user = {**PLUG_IN_GAIT_JOINT_MAP, "LWristOut": "LWRA", "RWristOut": "RWRA"}
    map_file = tmp_path / "lab_map.json"
    map_file.write_text(json.dumps(user))
    (episode,) = read_episodes(VICON, joint_map=map_file)
    (preset,) = read_episodes(VICON, joint_map="plug-in-gait")
    (person,) = episode.persons
    names = list(episode.joint_names)
    columns = [names.index(j) for j in OBSERVATION_JOINTS]
    track = episode.persons[person]
    wrist = names.index("LWristOut")
    seen = ~track.missing[:, wrist] & ~preset.persons[person].missing[:, wrist]
    assert np.abs(track.positions[seen, wrist] - preset.persons[person].positions[seen, wrist]).max() > 0.01

    port = _free_port()
    argv = ["stream", "--source", str(VICON), "--joint-map", str(map_file), "--port", str(port)]
    result: list[int] = []
    stream = threading.Thread(target=lambda: result.append(main(argv)), daemon=True)
    stream.start()
    printed, deadline = "", time.monotonic() + 120.0
    while "waiting for a client" not in printed:  # its sockets are bound: a ping now reaches it
        assert stream.is_alive() and time.monotonic() < deadline, printed
        printed += capsys.readouterr().out
        time.sleep(0.05)
    got: dict[int, HumanObservation] = {}
    config = NatNetSourceConfig(
        command_port=port, marker_set=person, max_lateness_s=None, connect_timeout_s=60.0
    )
    with NatNetHumanSource(config) as source:
        deadline = time.monotonic() + 60.0
        while stream.is_alive() and time.monotonic() < deadline:
            got.update((round(o.time_s * episode.rate_hz), o) for o in source.poll())
            time.sleep(0.02)
        got.update((round(o.time_s * episode.rate_hz), o) for o in source.poll())
    stream.join(10.0)
    assert result == [0]
    assert f"streaming {episode.name}: 1 persons ({person})" in printed
    assert len(got) > 30  # of 323 frames at 120 Hz (a loaded machine may drop some on loopback)
    for k, obs in got.items():
        want = track.positions[k][columns]
        gaps = track.missing[k][columns]
        assert np.array_equal(obs.missing, gaps), k
        assert np.array_equal(obs.joints[~gaps], want[~gaps]), k  # float32, bit for bit
    # A map that names no preset and no file is refused by name before anything is served.
    assert main(["stream", "--source", str(VICON), "--joint-map", "no-such-preset", "--port", "0"]) == 1
    assert "joint map: neither a preset" in capsys.readouterr().err
