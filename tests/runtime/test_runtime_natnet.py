"""NatNet on loopback: the packet encoder read by the natnet client, the server, the source, garbage."""

from __future__ import annotations

import socket
import struct
import time

import numpy as np
import pytest

from manicast.cli import main
from manicast.data.comad import write_comad_episode
from manicast.data.synth.generate import generate_episode, participants
from manicast.runtime import natnet_packets as packets
from manicast.runtime.interfaces import OBSERVATION_JOINTS, HumanSource
from manicast.runtime.natnet_server import NatNetServer, StreamConfig

natnet = pytest.importorskip("natnet", reason="the NatNet source needs the natnet package (extra 'live')")

from manicast.runtime.natnet_source import NatNetHumanSource, NatNetSourceConfig  # noqa: E402


@pytest.fixture(scope="module")
def recorded():
    return generate_episode("handover", 3, participants(0), 0, quick=True).episode


def _decode(data: bytes, version: tuple[int, int], kind):
    from natnet.packet_buffer import PacketBuffer

    buffer = PacketBuffer(data)
    buffer.read_uint16()
    buffer.read_uint16()
    return kind.read_from_buffer(buffer, natnet.Version(*version))


@pytest.mark.parametrize("version", packets.SUPPORTED_VERSIONS)
def test_frames_and_model_definition_decode_with_the_natnet_client(version):
    rng = np.random.default_rng(0)
    pos = rng.normal(size=(2, 25, 3)).astype(np.float32)
    occluded = np.zeros((2, 25), bool)
    occluded[1, 4] = True
    sets = [packets.MarkerSetFrame(name, pos[i], occluded[i]) for i, name in enumerate(("A", "B"))]
    frame = _decode(packets.frame_of_data(41, 12.375, sets, version), version, natnet.DataFrame)
    assert frame.prefix.frame_number == 41
    assert frame.suffix.timestamp == 12.375
    assert [m.model_name for m in frame.marker_sets] == ["A", "B"]
    expected = np.where(occluded[..., None], 0.0, pos)
    for i, m in enumerate(frame.marker_sets):
        assert np.array_equal(np.asarray(m.marker_pos_list, np.float32), expected[i])
    assert len(frame.labeled_markers) == 50
    assert frame.labeled_markers[25 + 4].occluded and not frame.labeled_markers[0].occluded
    if version >= (4, 1):
        # natnet 0.3.0 reads the 4.1 suffix one 8-byte field early: its params are the precision seconds.
        assert frame.suffix.param == 12
    else:
        assert frame.suffix.param == 0
    defs = _decode(
        packets.model_definition([("A", ["x", "y"]), ("B", ["z"])], version), version, natnet.DataDescriptions
    )
    assert [(d.name, d.marker_names) for d in defs.marker_sets] == [("A", ("x", "y")), ("B", ("z",))]


def test_packet_errors_name_the_field():
    with pytest.raises(packets.NatNetPacketError, match="timestamp_s"):
        packets.frame_of_data(0, float("nan"), [], (4, 1))
    with pytest.raises(packets.NatNetPacketError, match="version"):
        packets.frame_of_data(0, 0.0, [], (2, 9))
    with pytest.raises(packets.NatNetPacketError, match="header says"):
        packets.parse_header(b"\x07\x00\x10\x00abc")
    with pytest.raises(packets.NatNetPacketError, match="shorter"):
        packets.parse_header(b"\x07")


def _collect(source, count: int, timeout_s: float = 20.0):
    out = []
    deadline = time.monotonic() + timeout_s
    while len(out) < count and time.monotonic() < deadline:
        out.extend(source.poll())
        time.sleep(0.02)
    return out


@pytest.mark.parametrize("version", [(3, 1), (4, 1)])
def test_stream_to_source_on_loopback(recorded, version):
    person = "Sam"
    pos, miss = recorded.joints(person, OBSERVATION_JOINTS)
    config = StreamConfig(command_port=0, version=version)
    with NatNetServer(recorded, config) as server:
        source_config = NatNetSourceConfig(command_port=server.port, marker_set=person)
        with NatNetHumanSource(source_config) as source:
            assert isinstance(source, HumanSource)
            got = _collect(source, 60)
            assert source.protocol_version.startswith(f"{version[0]}.{version[1]}")
    assert len(got) >= 60
    frames = np.array([o.frame for o in got])
    # In order, from the first frame (UDP may drop a frame on a loaded machine, never reorder here).
    assert frames[0] == 0 and np.all(np.diff(frames) >= 1)
    for o in got:
        assert o.time_s == pytest.approx(o.frame / 120.0, abs=1e-12)
        observed = ~miss[o.frame]
        assert np.array_equal(o.missing, miss[o.frame])
        assert np.array_equal(o.joints[observed], pos[o.frame][observed])  # float32, bit for bit
        assert o.markers.shape == (25, 3)
    assert source.dropped_undecodable == 0 and source.dropped_out_of_order == 0


def test_multicast_only_stream(recorded):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:  # a free data port for both ends
        probe.bind(("127.0.0.1", 0))
        data_port = probe.getsockname()[1]
    config = StreamConfig(command_port=0, data_port=data_port, multicast_group="239.255.42.99", unicast=False)
    with NatNetServer(recorded, config) as server:
        source_config = NatNetSourceConfig(command_port=server.port, data_port=data_port, multicast=True)
        try:
            source = NatNetHumanSource(source_config).connect()
        except (OSError, natnet.NatNetNetworkError) as err:
            pytest.skip(f"this host cannot join a multicast group on loopback ({err})")
        try:
            got = _collect(source, 30)
        finally:
            source.close()
    assert len(got) >= 30
    frames = np.array([o.frame for o in got])
    assert frames[0] == 0 and np.all(np.diff(frames) >= 1)
    assert source.dropped_out_of_order == 0  # nothing came twice (no unicast copy)


def test_custom_marker_mapping_and_up_axis(recorded):
    # Map the waist to another marker and read the stream as if it were y-up.
    mapping = tuple((j, "WaistRBack" if j == "WaistLBack" else j) for j in OBSERVATION_JOINTS)
    with NatNetServer(recorded, StreamConfig(command_port=0)) as server:
        config = NatNetSourceConfig(command_port=server.port, joint_markers=mapping, up_axis="y")
        with NatNetHumanSource(config) as source:
            got = _collect(source, 5)
    person = next(iter(recorded.persons))  # the first set holding every mapped marker
    waist = recorded.joints(person, ("WaistRBack",))[0][got[0].frame, 0]
    np.testing.assert_allclose(got[0].joints[-1], [waist[0], -waist[2], waist[1]], atol=1e-6)


def _frame(k: int, t: float, pos: np.ndarray, version=(4, 1)) -> bytes:
    return packets.frame_of_data(k, t, [packets.MarkerSetFrame("P", pos, np.zeros(len(pos), bool))], version)


def test_garbage_truncated_and_out_of_order_packets_never_stop_the_source():
    # A hand-driven server socket: answers the handshake, then sends the source whatever it likes.
    server = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    server.bind(("127.0.0.1", 0))
    server.settimeout(5.0)
    # No lateness filter: the frames below go out at once with stream times 0.1 s apart, exactly its
    # default bound, so two read within 0.1 ms of each other count as early and one is dropped (a CI
    # run lost frame 7 so). Lateness has its own tests (test_runtime_natnet_source.py).
    port = server.getsockname()[1]
    config = NatNetSourceConfig(command_port=port, connect_timeout_s=5.0, max_lateness_s=None)
    source = NatNetHumanSource(config)
    import threading

    addr: list = []

    def handshake() -> None:
        while True:
            data, a = server.recvfrom(65536)
            mid, _ = packets.parse_request(data)
            if mid == packets.NAT_CONNECT:
                server.sendto(packets.server_info("test", (4, 1)), a)
            elif mid == packets.NAT_REQUEST_MODELDEF:
                server.sendto(packets.model_definition([("P", list(OBSERVATION_JOINTS))], (4, 1)), a)
                addr.append(a)
                return

    thread = threading.Thread(target=handshake, daemon=True)
    thread.start()
    source.connect()
    thread.join(5.0)
    assert addr, "the source never asked for the model definition"
    pos = np.arange(24, dtype=np.float32).reshape(8, 3) + 1.0
    rng = np.random.default_rng(0)
    good = _frame(5, 0.5, pos)
    try:
        bad = [
            rng.bytes(200),
            b"",
            b"\x07",
            good[: len(good) // 2],  # truncated
            struct.pack("<HH", packets.NAT_FRAMEOFDATA, len(good)) + good[4:],  # a wrong size field
            struct.pack("<HH", packets.NAT_FRAMEOFDATA, 8) + rng.bytes(8),
            struct.pack("<HH", packets.NAT_MODELDEF, 12) + struct.pack("<III", 1, 99, 0),  # unknown type
            packets.model_definition([("P", ["only", "two"])], (4, 0)),  # wrong version layout
        ]
        for packet in bad:
            server.sendto(packet, addr[0])
        server.sendto(good, addr[0])
        server.sendto(_frame(3, 0.3, pos), addr[0])  # older: out of order
        server.sendto(_frame(5, 0.5, pos), addr[0])  # repeated
        server.sendto(_frame(6, 0.6, pos + 1.0), addr[0])
        nan = pos.copy()
        nan[2] = np.nan
        server.sendto(_frame(7, 0.7, nan), addr[0])
        got = _collect(source, 3, timeout_s=10.0)
        assert [o.frame for o in got] == [5, 6, 7]
        assert np.array_equal(got[0].joints, pos) and np.array_equal(got[1].joints, pos + 1.0)
        assert got[2].missing.tolist() == [False, False, True] + [False] * 5
        assert source.dropped_out_of_order == 2
        assert source.dropped_undecodable >= 6
        server.sendto(_frame(8, 0.8, pos), addr[0])  # still alive
        assert [o.frame for o in _collect(source, 1, timeout_s=10.0)] == [8]
        assert source.latest().frame == 8
    finally:
        source.close()
        server.close()


def test_connect_without_server_names_the_address():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        with pytest.raises(ConnectionError, match=f"127.0.0.1:{port}"):
            NatNetHumanSource(NatNetSourceConfig(command_port=port, connect_timeout_s=0.3)).connect()


def test_stream_command_plays_a_recording_file(recorded, tmp_path, capsys):
    path = write_comad_episode(recorded, tmp_path / "handover_3.json")
    code = main(["stream", "--source", str(path), "--port", "0", "--duration", "0.3", "--no-wait"])
    out = capsys.readouterr().out
    assert code == 0
    assert "2 persons" in out and "NatNet 4.1" in out and "sent " in out
    assert main(["stream", "--source", str(path), "--episode", "nope", "--port", "0"]) == 1
    assert "no episode named 'nope'" in capsys.readouterr().err
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = str(taken.getsockname()[1])
        assert main(["stream", "--source", str(path), "--port", port]) == 1
    assert "cannot open the NatNet sockets" in capsys.readouterr().err


def test_stream_config_errors():
    with pytest.raises(ValueError, match="rate_hz"):
        StreamConfig(rate_hz=0.0)
    with pytest.raises(ValueError, match="version"):
        StreamConfig(version=(2, 0))
    with pytest.raises(ValueError, match="multicast_group"):
        StreamConfig(unicast=False)
    with pytest.raises(ValueError, match="joint_markers"):
        NatNetSourceConfig(joint_markers=(("BackTop", "BackTop"),))
