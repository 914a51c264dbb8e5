"""The fast frame decoder against the ``natnet`` package, field by field, on full Motive frames.

Every packet comes from :func:`manicast.runtime.natnet_packets.frame_of_data` (whose layout
``test_runtime_natnet_layouts.py`` checks against the NatNet SDK's own decoders) with every data
type in it, so the decoder must skip unlabeled markers, rigid bodies, assets, labeled markers,
force plates and devices correctly in each protocol version.
"""

from __future__ import annotations

import struct
import time

import numpy as np
import pytest
from test_runtime_natnet_layouts import seeded_body, trailing_data

from manicast.runtime import natnet_packets as packets
from manicast.runtime.natnet_frames import FrameData, decodable, decode_frame, from_natnet

natnet = pytest.importorskip("natnet")
from natnet.packet_buffer import PacketBuffer  # noqa: E402


def frame(version: tuple[int, int], k: int = 41, t: float = 12.375, seed: int = 0) -> bytes:
    """A frame with every data type: two marker sets (one occluded marker), two skeletons."""
    rng = np.random.default_rng(seed)
    occluded = np.zeros(25, bool)
    occluded[4] = True
    sets = [
        packets.MarkerSetFrame("Prop", rng.normal(size=(3, 3)).astype(np.float32), np.zeros(3, bool)),
        packets.MarkerSetFrame("Alex", rng.normal(size=(25, 3)).astype(np.float32), occluded),
    ]
    skeletons = [
        packets.SkeletonFrame(3, [seeded_body(3 << 16 | b, 10 + b, valid=b != 4) for b in range(1, 22)]),
        packets.SkeletonFrame(5, [seeded_body(5 << 16 | b, 40 + b) for b in range(1, 4)]),
    ]
    return packets.frame_of_data(
        k,
        t,
        sets,
        version,
        stamp_ticks=123456789,
        unlabeled=rng.normal(size=(4, 3)),
        rigid_bodies=[seeded_body(7, 1), seeded_body(8, 2, valid=False)],
        skeletons=skeletons,
        **trailing_data(version),
    )


def reference(packet: bytes, version: tuple[int, int]) -> FrameData:
    buffer = PacketBuffer(packet)
    buffer.pointer = 4
    return from_natnet(natnet.DataFrame.read_from_buffer(buffer, natnet.Version(*version)))


def assert_same(got: FrameData, want: FrameData) -> None:
    assert got.frame_number == want.frame_number
    assert got.timestamp_s == want.timestamp_s
    assert [n for n, _ in got.marker_sets] == [n for n, _ in want.marker_sets]
    for (_, a), (_, b) in zip(got.marker_sets, want.marker_sets, strict=True):
        assert a.dtype == b.dtype == np.float32 and np.array_equal(a, b)
    assert [s.id for s in got.skeletons] == [s.id for s in want.skeletons]
    for a, b in zip(got.skeletons, want.skeletons, strict=True):
        assert np.array_equal(a.bone_ids, b.bone_ids)
        assert np.array_equal(a.positions, b.positions) and np.array_equal(a.orientations, b.orientations)
        assert np.array_equal(a.valid, b.valid)


@pytest.mark.parametrize("version", packets.SUPPORTED_VERSIONS)
def test_decode_frame_reads_what_natnet_reads(version):
    packet = frame(version)
    got = decode_frame(packet, version)
    assert_same(got, reference(packet, version))
    assert got.frame_number == 41 and got.timestamp_s == 12.375
    alex = got.marker_set("Alex")
    assert alex is not None and alex.shape == (25, 3) and (alex[4] == 0).all()
    skeleton = got.skeleton(3)
    assert skeleton is not None and skeleton.positions.shape == (21, 3)
    assert skeleton.valid.tolist() == [b != 4 for b in range(1, 22)]
    assert got.marker_set("Nobody") is None and got.skeleton(99) is None


@pytest.mark.parametrize("version", [(3, 0), (4, 1)])
def test_empty_lists_and_many_frames_decode_alike(version):
    empty = packets.frame_of_data(0, 0.0, [], version)
    assert_same(decode_frame(empty, version), reference(empty, version))
    for k in range(20):
        packet = frame(version, k=k, t=k / 120.0, seed=k)
        assert_same(decode_frame(packet, version), reference(packet, version))


def _with_payload(packet: bytes, payload: bytes) -> bytes:
    """``packet``'s message id with another payload (and its size in the header)."""
    return struct.pack("<HH", struct.unpack_from("<H", packet)[0], len(payload)) + payload


@pytest.mark.parametrize("version", [(3, 1), (4, 1)])
def test_every_truncation_raises(version):
    packet = frame(version)
    payload = packet[4:]
    for n in range(len(payload)):
        with pytest.raises(packets.NatNetPacketError):
            decode_frame(_with_payload(packet, payload[:n]), version)


@pytest.mark.parametrize("version", [(3, 0), (4, 1)])
def test_a_corrupt_count_raises_at_once(version):
    packet = bytearray(frame(version))
    # The first marker set's marker count follows the frame number, the set count (and its size
    # from 4.1) and the name "Prop\0".
    at = 4 + 4 + (8 if version >= (4, 1) else 4) + 5
    assert struct.unpack_from("<I", packet, at)[0] == 3
    struct.pack_into("<I", packet, at, 0xFFFFFFFF)
    start = time.perf_counter()
    with pytest.raises(packets.NatNetPacketError, match="marker set 'Prop'"):
        decode_frame(bytes(packet), version)
    assert time.perf_counter() - start < 1.0  # refused from the count, never allocated


def test_bad_messages_and_versions_are_refused():
    packet = frame((4, 0))
    with pytest.raises(packets.NatNetPacketError, match="shorter than the 4-byte header"):
        decode_frame(packet[:3], (4, 0))
    with pytest.raises(packets.NatNetPacketError, match="header says"):
        decode_frame(packet + b"\0", (4, 0))
    with pytest.raises(packets.NatNetPacketError, match="not a frame of data"):
        decode_frame(packets.response("ok"), (4, 0))
    with pytest.raises(packets.NatNetPacketError, match="3.0 and later"):
        decode_frame(packet, (2, 9))
    assert decodable((3, 0)) and decodable((4, 1)) and not decodable((2, 11))


def test_the_source_takes_either_decoder_alike(monkeypatch):
    """The source's observations of the same packets: fast decoder and natnet fallback identical."""
    from manicast.runtime import natnet_source
    from manicast.runtime.interfaces import OBSERVATION_JOINTS

    version = (4, 1)
    names = ["Prop", "Alex"]
    alex = list(OBSERVATION_JOINTS) + [f"extra{i}" for i in range(25 - len(OBSERVATION_JOINTS))]
    modeldef = packets.model_definition([(names[0], ["a", "b", "c"]), (names[1], alex)], version)
    frames = [frame(version, k=k, t=1.0 + k / 120.0, seed=k) for k in range(6)]

    def observations(fast: bool) -> list:
        monkeypatch.setattr(natnet_source, "decodable", lambda v: fast)
        source = natnet_source.NatNetHumanSource(natnet_source.NatNetSourceConfig(max_lateness_s=None))

        class Client:
            protocol_version = natnet.Version(*version)

        source._client = Client()
        source._handle(modeldef, 0.0)
        for k, packet in enumerate(frames):
            source._handle(packet, 1.0 + k / 120.0)
        return source.poll()

    fast, slow = observations(True), observations(False)
    assert len(fast) == len(slow) == 6
    for a, b in zip(fast, slow, strict=True):
        assert a.frame == b.frame and a.time_s == b.time_s
        assert np.array_equal(a.joints, b.joints) and np.array_equal(a.missing, b.missing)
        assert np.array_equal(a.markers, b.markers)


def test_a_41_count_that_disagrees_with_its_size_raises():
    # The device count of a 4.1 frame (before its size field, the 48-byte suffix and params)
    # flipped to 255: the size field still says 0 bytes, so skipping by size alone would pass it.
    good = packets.frame_of_data(
        24, 0.2, [packets.MarkerSetFrame("P", np.ones((8, 3)), np.zeros(8, bool))], (4, 1)
    )
    bad = bytearray(good)
    bad[-58] ^= 0xFF
    assert decode_frame(good, (4, 1)).frame_number == 24
    with pytest.raises(packets.NatNetPacketError, match="devices"):
        decode_frame(bytes(bad), (4, 1))
