"""Full Motive frames (marker sets plus every other data type) of NatNet 3.0, 3.1, 4.0 and 4.1.

Motive sends rigid bodies, skeletons, (4.1+) assets, labeled and unlabeled markers, force plates
and devices in the same frame as the marker sets; a reader must skip them correctly. The packets
come from :func:`manicast.runtime.natnet_packets.frame_of_data`, whose layout is checked here
against the NatNet SDK's own decoder: the vendored SDK 4.0 Python sample (``natnet_sdk/``) must
decode every field of a 3.0, 3.1 and 4.0 frame and end exactly at the packet's end; a 4.1 frame
(which the 4.0 sample cannot read) is checked against the SDK 4.1 sample's layout (every list
followed by its size in bytes, assets after skeletons, the precision timestamp in the suffix) by
walking its sizes, and decoded by the ``natnet`` package.
"""

from __future__ import annotations

import socket
import struct
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from manicast.runtime import natnet_packets as packets
from manicast.runtime.interfaces import OBSERVATION_JOINTS

sys.path.insert(0, str(Path(__file__).resolve().parent / "natnet_sdk"))
import NatNetClient as sdk  # noqa: E402

RNG = np.random.default_rng(7)
POS = RNG.normal(size=(8, 3)).astype(np.float32)
OTHER = RNG.normal(size=(3, 3)).astype(np.float32)


def seeded_body(body_id: int, seed: int, valid: bool = True) -> packets.RigidBodyFrame:
    """A rigid body with a random position and unit quaternion drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    q = rng.normal(size=4)
    return packets.RigidBodyFrame(
        body_id,
        rng.normal(size=3).astype(np.float32),
        (q / np.linalg.norm(q)).astype(np.float32),
        0.0005,
        tracking_valid=valid,
    )


def trailing_data(version: tuple[int, int]) -> dict:
    """The frame's data after its skeletons: assets (4.1 on), labeled markers, force plates, devices."""
    return {
        "assets": [
            packets.AssetFrame(9, [seeded_body(9 << 16 | 1, 30)], [packets.LabeledMarkerFrame(5, (1, 2, 3))])
        ]
        if version >= (4, 1)
        else (),
        "labeled_markers": [packets.LabeledMarkerFrame(0x7F << 16 | 2, (0.5, 0.25, 0.125), params=0x10)],
        "force_plates": [packets.AnalogFrame(1, [[float(c), c + 0.5, c + 0.25] for c in range(9)])],
        "devices": [packets.AnalogFrame(2, [[0.5] * 10, [0.25] * 10])],
    }


def full_frame(k: int, t: float, version: tuple[int, int], pos: np.ndarray = POS) -> bytes:
    """A frame holding every NatNet data type, the tracked person's marker set ``P`` second."""
    sets = [
        packets.MarkerSetFrame("Prop", OTHER, np.zeros(3, bool)),
        packets.MarkerSetFrame("P", pos, np.zeros(len(pos), bool)),
    ]
    return packets.frame_of_data(
        k,
        t,
        sets,
        version,
        stamp_ticks=123456789,
        unlabeled=RNG.normal(size=(4, 3)),
        rigid_bodies=[seeded_body(7, 1), seeded_body(8, 2)],
        skeletons=[packets.SkeletonFrame(3, [seeded_body(3 << 16 | b, 10 + b) for b in range(1, 6)])],
        **trailing_data(version),
    )


@pytest.mark.parametrize("version", [(3, 0), (3, 1), (4, 0)])
def test_the_sdk_decodes_every_field_of_a_full_frame(version):
    packet = full_frame(41, 12.375, version)
    client = sdk.NatNetClient()
    size = len(packet) - 4
    offset, mocap = client._NatNetClient__unpack_mocap_data(packet[4:], size, *version)
    assert offset == size  # the SDK consumed exactly the packet
    assert mocap.prefix_data.frame_number == 41
    assert mocap.suffix_data.timestamp == 12.375
    assert mocap.suffix_data.stamp_transmit == 123456789
    sets = mocap.marker_set_data.marker_data_list
    assert [m.model_name for m in sets] == [b"Prop", b"P"]
    assert np.array_equal(np.asarray(sets[1].marker_pos_list, np.float32), POS)
    assert len(mocap.marker_set_data.unlabeled_markers.marker_pos_list) == 4
    bodies = mocap.rigid_body_data.rigid_body_list
    assert [b.id_num for b in bodies] == [7, 8] and all(b.tracking_valid for b in bodies)
    expected = seeded_body(7, 1)
    assert np.array_equal(np.float32(bodies[0].pos), expected.position)
    assert np.array_equal(np.float32(bodies[0].rot), expected.orientation)
    (skeleton,) = mocap.skeleton_data.skeleton_list
    assert skeleton.id_num == 3 and [b.id_num & 0xFFFF for b in skeleton.rigid_body_list] == [1, 2, 3, 4, 5]
    labeled = mocap.labeled_marker_data.labeled_marker_list
    assert len(labeled) == 3 + 8 + 1 and labeled[-1].pos == (0.5, 0.25, 0.125) and labeled[-1].param == 0x10
    (plate,) = mocap.force_plate_data.force_plate_list
    assert plate.id_num == 1 and len(plate.channel_data_list) == 9
    assert plate.channel_data_list[2].frame_list == [(2.0,), (2.5,), (2.25,)]
    (device,) = mocap.device_data.device_list
    assert device.id_num == 2 and [len(c.frame_list) for c in device.channel_data_list] == [10, 10]


def test_a_41_frame_follows_the_sdk_41_layout():
    packet = full_frame(41, 12.375, (4, 1))
    payload = packet[4:]
    offset = 4  # frame number
    counts = []
    for _ in range(8):  # marker sets, unlabeled, rigid bodies, skeletons, assets, labeled, plates, devices
        count, size = struct.unpack_from("<II", payload, offset)
        counts.append(count)
        offset += 8 + size
    assert counts == [2, 4, 2, 1, 1, 3 + 8 + 1, 1, 1]
    # Suffix: timecode, subframe, timestamp, three stamps, precision seconds and fraction, params.
    timecode, sub, timestamp, *stamps, seconds, fraction, params = struct.unpack_from(
        "<IIdQQQIIh", payload, offset
    )
    assert offset + 50 == len(payload)
    assert timestamp == 12.375 and stamps == [123456789] * 3
    assert seconds == 12 and fraction == 0.375 * 2**32 and params == 0


@pytest.mark.parametrize("version", packets.SUPPORTED_VERSIONS)
def test_the_natnet_package_decodes_a_full_frame(version):
    natnet = pytest.importorskip("natnet")
    from natnet.packet_buffer import PacketBuffer

    buffer = PacketBuffer(full_frame(41, 12.375, version))
    buffer.pointer = 4
    frame = natnet.DataFrame.read_from_buffer(buffer, natnet.Version(*version))
    assert [m.model_name for m in frame.marker_sets] == ["Prop", "P"]
    assert np.array_equal(np.asarray(frame.marker_sets[1].marker_pos_list, np.float32), POS)
    assert [b.id_num for b in frame.rigid_bodies] == [7, 8]
    assert len(frame.skeletons[0].rigid_bodies) == 5
    assert (frame.assets is not None) == (version >= (4, 1))
    assert len(frame.labeled_markers) == 12 and len(frame.force_plates[0].channel_arrays) == 9
    assert frame.suffix.timestamp == 12.375


class VersionedServer:
    """A hand-driven NatNet server of one protocol version: handshake, then frames on demand."""

    def __init__(self, version: tuple[int, int], modeldef: bytes | None = None) -> None:
        self.version = version
        self.modeldef = modeldef
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(10.0)
        self.port = self.sock.getsockname()[1]
        self.client: tuple | None = None
        self._thread = threading.Thread(target=self._handshake, daemon=True)
        self._thread.start()

    def _handshake(self) -> None:
        bones = [packets.BoneDescription(f"S_{b}", b, b - 1) for b in range(1, 6)]
        modeldef = self.modeldef or packets.model_definition(
            [("Prop", ["a", "b", "c"]), ("P", list(OBSERVATION_JOINTS))],
            self.version,
            skeletons=[packets.SkeletonDescription("S", 3, bones)],
        )
        while True:
            data, addr = self.sock.recvfrom(65536)
            mid, _ = packets.parse_request(data)
            if mid == packets.NAT_CONNECT:
                self.sock.sendto(packets.server_info("versioned", self.version), addr)
            elif mid == packets.NAT_REQUEST_MODELDEF:
                self.sock.sendto(modeldef, addr)
                self.client = addr
                return

    def wait(self) -> None:
        self._thread.join(10.0)
        assert self.client is not None, "the source never asked for the model definition"


@pytest.mark.parametrize("version", packets.SUPPORTED_VERSIONS)
def test_the_source_reads_exactly_the_marker_set_of_full_frames(version):
    pytest.importorskip("natnet")
    from manicast.runtime.natnet_source import NatNetHumanSource, NatNetSourceConfig

    server = VersionedServer(version)
    source = NatNetHumanSource(NatNetSourceConfig(command_port=server.port, max_lateness_s=None))
    source.connect()
    try:
        server.wait()
        positions = [POS + np.float32(k) for k in range(5)]
        for k, pos in enumerate(positions):
            server.sock.sendto(full_frame(k, k / 120.0, version, pos), server.client)
        got: list = []
        deadline = time.monotonic() + 10.0
        while len(got) < 5 and time.monotonic() < deadline:
            got.extend(source.poll())
            time.sleep(0.01)
        assert source.marker_sets == {"Prop": ("a", "b", "c"), "P": tuple(OBSERVATION_JOINTS)}
    finally:
        source.close()
        server.sock.close()
    assert [o.frame for o in got] == [0, 1, 2, 3, 4]
    for o, pos in zip(got, positions, strict=True):
        assert np.array_equal(o.joints, pos) and not o.missing.any()
    assert source.dropped_undecodable == 0 and source.dropped_unmapped == 0
