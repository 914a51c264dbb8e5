"""Motive skeletons over NatNet: ``manicast stream --as skeleton`` read by ``NatNetHumanSource``.

The skeleton stream of a recording must give the same joints as its marker-set stream: bit for
bit in global skeleton coordinates (the mapped bones are placed at the recorded float32 joints),
to float32 rounding in local ones (the source composes each bone's pose along the hierarchy).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from manicast.cli import main
from manicast.data.comad import write_comad_episode
from manicast.data.synth.generate import generate_episode, participants
from manicast.runtime import natnet_packets as packets
from manicast.runtime import natnet_skeleton as sk
from manicast.runtime.interfaces import OBSERVATION_JOINTS
from manicast.runtime.natnet_server import NatNetServer, StreamConfig

natnet = pytest.importorskip("natnet", reason="the NatNet source needs the natnet package (extra 'live')")

from manicast.runtime.natnet_source import NatNetHumanSource, NatNetSourceConfig  # noqa: E402


@pytest.fixture(scope="module")
def recorded():
    episode = generate_episode("handover", 3, participants(0), 0, quick=True).episode
    # Some joints missing, as a real capture has them: the bones they place must go out invalid.
    track = episode.persons["Sam"]
    track.missing[40:44, list(episode.joint_names).index("LWristOut")] = True
    track.missing[50, list(episode.joint_names).index("WaistLBack")] = True
    return episode


def _joint_dicts(episode, person):
    track = episode.persons[person]
    names = list(episode.joint_names)
    return (
        {n: track.positions[:, i] for i, n in enumerate(names)},
        {n: track.missing[:, i] for i, n in enumerate(names)},
    )


def test_bone_poses_place_the_mapped_joints_and_point_bones_at_their_children(recorded):
    positions, missing = _joint_dicts(recorded, "Sam")
    pos, quat, valid = sk.bone_poses(positions, missing)
    bones = list(sk.UPPER_BODY_BONES)
    assert pos.shape == (recorded.num_frames, 13, 3) and quat.shape == (recorded.num_frames, 13, 4)
    for joint, bone in sk.MOTIVE_JOINT_BONES:
        ok = ~missing[joint]
        assert np.array_equal(pos[ok, bones.index(bone)], positions[joint][ok].astype(np.float32))
        assert np.array_equal(valid[:, bones.index(bone)], ok)
    assert not valid[40:44, bones.index("LHand")].any() and not valid[50, bones.index("Ab")]
    np.testing.assert_allclose(np.linalg.norm(quat, axis=-1), 1.0, atol=1e-6)
    # The bone's +y axis points from its position to its distal point (UArm -> FArm here).
    f = 10
    ua, fa = bones.index("LUArm"), bones.index("LFArm")
    y = sk._quat_matrix(quat[f, ua]) @ sk.BONE_AXIS
    d = pos[f, fa].astype(np.float64) - pos[f, ua]
    np.testing.assert_allclose(y, d / np.linalg.norm(d), atol=1e-6)
    assert np.array_equal(quat[f, bones.index("LHand")], quat[f, fa])  # the hand keeps the forearm's


def test_local_coordinates_round_trip():
    rng = np.random.default_rng(0)
    parents = NatNetServer._parents()
    pos = rng.normal(size=(13, 3))
    q = rng.normal(size=(13, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    local_pos, local_q = sk.global_to_local(pos, q, parents)
    assert not np.allclose(local_pos[1:], pos[1:])
    np.testing.assert_allclose(sk.local_to_global(local_pos, local_q, parents), pos, atol=1e-12)
    with pytest.raises(ValueError, match="cycle"):
        sk.local_to_global(pos[:2], q[:2], [1, 0])


def test_templates_and_bone_names():
    assert sk.template_of(sk.UPPER_BODY_BONES) == "Conventional Upper Body"
    assert sk.template_of(sk.SKELETON_TEMPLATES["Baseline"][::-1]) == "Baseline"
    assert sk.template_of(["Hip", "Spine"]) is None
    assert sk.bone_key("Skeleton_LUArm", "Skeleton") == "LUArm"
    assert sk.bone_key("LUArm", "Skeleton") == "LUArm"  # Motive 3.x: bare names
    assert sk.bone_key("Other_LUArm", "Skeleton") == "Other_LUArm"
    assert sk.missing_bones(sk.SKELETON_TEMPLATES["Conventional Lower Body"], sk.MOTIVE_JOINT_BONES) == [
        "Neck",
        "LUArm",
        "RUArm",
        "LFArm",
        "RFArm",
        "LHand",
        "RHand",
    ]


def _collect(source, count: int, timeout_s: float = 30.0) -> dict[int, object]:
    out: dict[int, object] = {}
    deadline = time.monotonic() + timeout_s
    while len(out) < count and time.monotonic() < deadline:
        out.update((o.frame, o) for o in source.poll())
        time.sleep(0.02)
    return out


def _observe(episode, person: str, count: int, **stream) -> tuple[dict, NatNetHumanSource]:
    config = StreamConfig(command_port=0, **stream)
    with NatNetServer(episode, config) as server:
        source_config = NatNetSourceConfig(
            command_port=server.port,
            marker_set=person,
            skeleton_coordinates=stream.get("skeleton_coordinates", "global"),
            max_lateness_s=None,
        )
        with NatNetHumanSource(source_config) as source:
            got = _collect(source, count)
    return got, source


@pytest.mark.parametrize(
    ("version", "coordinates"),
    [((3, 0), "global"), ((3, 1), "local"), ((4, 0), "global"), ((4, 1), "global"), ((4, 1), "local")],
)
def test_skeleton_stream_gives_the_joints_of_the_marker_set_stream(recorded, version, coordinates):
    person = "Sam"
    markers, _ = _observe(recorded, person, 70, version=version)
    bones, source = _observe(
        recorded, person, 70, version=version, content="skeleton", skeleton_coordinates=coordinates
    )
    assert source.skeletons[person] == sk.UPPER_BODY_BONES and source.marker_sets == {}
    common = sorted(set(markers) & set(bones))
    assert len(common) >= 60 and {40, 50} <= set(common)
    for k in common:
        a, b = markers[k], bones[k]
        assert a.time_s == b.time_s
        assert np.array_equal(a.missing, b.missing), k
        seen = ~a.missing
        if coordinates == "global":
            assert np.array_equal(a.joints[seen], b.joints[seen]), k  # float32, bit for bit
        else:
            np.testing.assert_allclose(b.joints[seen], a.joints[seen], rtol=0, atol=2e-6)
    assert bones[40].missing[list(OBSERVATION_JOINTS).index("LWristOut")]
    assert bones[50].missing[-1]  # the waist
    assert source.dropped_undecodable == 0 and source.dropped_unmapped == 0
    # The forecasts a live run would make from each stream (the same frames in the same order).
    forecasts = [_forecasts([stream[k] for k in common]) for stream in (markers, bones)]
    for name in forecasts[0]:
        a, b = forecasts[0][name], forecasts[1][name]
        assert a.shape == b.shape and a.shape[0] >= 10, (name, a.shape)
        if coordinates == "global":
            assert np.array_equal(a, b), name
        else:
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-5, err_msg=name)


def _forecasts(observations) -> dict[str, np.ndarray]:
    """``(N, T_fut, J, 3)`` forecasts of CVM and a seeded (untrained) STSGCN at every complete history."""
    import torch

    from manicast.forecast.inference import ModelForecaster
    from manicast.forecast.registry import make_forecaster
    from manicast.forecast.stsgcn import STSGCN
    from manicast.runtime.history import HistoryBuffer

    torch.manual_seed(0)
    models = {"cvm": make_forecaster("cvm"), "stsgcn": ModelForecaster(STSGCN())}
    buffer = HistoryBuffer()
    histories = []
    for o in observations:
        buffer.push(o)
        h = buffer.latest()
        if h is not None:
            histories.append(h.history)
    x = np.stack(histories)
    return {name: np.asarray(model.forecast(x)) for name, model in models.items()}


def test_a_user_bone_map_and_the_track_choice(recorded):
    # The waist read from the Ab bone instead of the Hip; only skeletons tracked.
    joint_bones = tuple((j, "Ab" if j == "WaistLBack" else b) for j, b in sk.MOTIVE_JOINT_BONES)
    with NatNetServer(recorded, StreamConfig(command_port=0, content="skeleton")) as server:
        config = NatNetSourceConfig(command_port=server.port, joint_bones=joint_bones, track="skeleton")
        with NatNetHumanSource(config) as source:
            got = _collect(source, 5)
    person = next(iter(recorded.persons))  # no name given: the first skeleton holding the bones
    assert source._set_name == person
    o = next(iter(got.values()))
    waist, neck = recorded.joints(person, ("WaistLBack", "BackTop"))[0][o.frame]
    np.testing.assert_allclose(o.joints[-1], waist + (neck - waist) / 3, atol=1e-6)
    # A marker-set-only source finds nothing in a skeleton stream, and says what the stream has.
    with NatNetServer(recorded, StreamConfig(command_port=0, content="skeleton")) as server:
        config = NatNetSourceConfig(command_port=server.port, track="marker_set", connect_timeout_s=5.0)
        with NatNetHumanSource(config) as source:
            time.sleep(0.5)
            assert source.poll() == [] and source.received > 0
            assert set(source.skeletons) == set(recorded.persons)


def test_motive_2_prefixed_marker_names_are_read():
    from test_runtime_natnet_layouts import VersionedServer

    names = [f"Skeleton_{j}" for j in OBSERVATION_JOINTS]  # Motive 2.x: "<asset>_<marker>"
    server = VersionedServer((3, 1), packets.model_definition([("Skeleton", names)], (3, 1)))
    source = NatNetHumanSource(NatNetSourceConfig(command_port=server.port, max_lateness_s=None)).connect()
    try:
        server.wait()
        pos = np.arange(24, dtype=np.float32).reshape(8, 3) + 1
        markers = packets.MarkerSetFrame("Skeleton", pos, np.zeros(8, bool))
        server.sock.sendto(packets.frame_of_data(3, 0.025, [markers], (3, 1)), server.client)
        got = _collect(source, 1)
    finally:
        source.close()
        server.sock.close()
    assert np.array_equal(got[3].joints, pos)


def test_skeleton_frames_carry_valid_flags_and_descriptions_decode(recorded):
    server = NatNetServer(recorded, StreamConfig(command_port=0, content="skeleton", version=(4, 1)))
    try:
        from natnet.packet_buffer import PacketBuffer

        buffer = PacketBuffer(server._modeldef)
        buffer.pointer = 4
        defs = natnet.DataDescriptions.read_from_buffer(buffer, natnet.Version(4, 1))
        (sam,) = (d for d in defs.skeletons if d.name == "Sam")
        names = [b.name for b in sam.rigid_body_descriptions]
        assert names == [f"Sam_{b}" for b in sk.UPPER_BODY_BONES]
        parents = [b.parent_id for b in sam.rigid_body_descriptions]
        assert parents[:5] == [0, 1, 2, 3, 4]  # Hip <- Ab <- Chest <- Neck <- Head
        buffer = PacketBuffer(server.frame_packet(40))
        buffer.pointer = 4
        frame = natnet.DataFrame.read_from_buffer(buffer, natnet.Version(4, 1))
        skeleton = next(s for s in frame.skeletons if s.id_num == sam.id_num)
        hand = skeleton.rigid_bodies[sk.UPPER_BODY_BONES.index("LHand")]
        assert hand.id_num == sam.id_num << 16 | 9 and hand.tracking_valid is False and hand.pos == (0, 0, 0)
        assert frame.marker_sets == ()
    finally:
        server.close()


def test_stream_command_as_skeleton(recorded, tmp_path, capsys):
    path = write_comad_episode(recorded, tmp_path / "handover_3.json")
    argv = [
        "stream",
        "--source",
        str(path),
        "--port",
        "0",
        "--duration",
        "0.3",
        "--no-wait",
        "--as",
        "skeleton",
    ]
    assert main([*argv, "--skeleton-coordinates", "local"]) == 0
    assert "2 persons as skeletons" in capsys.readouterr().out
    with pytest.raises(ValueError, match="content"):
        StreamConfig(content="bones")
    with pytest.raises(ValueError, match="skeleton_coordinates"):
        NatNetSourceConfig(skeleton_coordinates="world")
    with pytest.raises(ValueError, match="track"):
        NatNetSourceConfig(track="rigid_body")
    with pytest.raises(ValueError, match="joint_bones"):
        NatNetSourceConfig(joint_bones=(("BackTop", "Neck"),))
    assert packets.DESCRIPTION_SKELETON == 2
