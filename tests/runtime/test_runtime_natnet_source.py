"""NatNet source robustness: late, reordered, duplicated, corrupt and flooding packets over loopback UDP."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest

from manicast.runtime import natnet_packets as packets
from manicast.runtime.interfaces import OBSERVATION_JOINTS

natnet = pytest.importorskip("natnet", reason="the NatNet source needs the natnet package (extra 'live')")

from manicast.runtime.natnet_source import LatenessFilter, NatNetHumanSource, NatNetSourceConfig  # noqa: E402

POS = np.arange(24, dtype=np.float32).reshape(8, 3) / 10.0 + 1.0


def test_lateness_filter_with_explicit_times():
    f = LatenessFilter(0.1)
    rng = np.random.default_rng(0)
    t = np.arange(600) / 120.0
    arrival = 100.0 + t + rng.uniform(0.0, 0.005, t.size)  # 5 ms of network jitter
    assert {f.classify(a, b) for a, b in zip(t, arrival, strict=True)} == {"on_time"}
    assert f.classify(5.01, 100.0 + 5.01 + 0.25) == "late"  # 250 ms late
    assert f.classify(3600.0, 100.0 + 5.015) == "early"  # a corrupt timestamp, an hour ahead
    assert f.classify(5.02, 100.0 + 5.02 + 0.002) == "on_time"  # the next one on time
    # 500 ppm of drift between the clocks over 200 s, either way: tracked, always on time.
    for rate in (1.0005, 0.9995):
        drift = LatenessFilter(0.1)
        assert {drift.classify(a, 7.0 + a * rate) for a in np.arange(0.0, 200.0, 0.5)} == {"on_time"}


def test_lateness_filter_rebases_after_a_clock_jump():
    f = LatenessFilter(0.1, rebase_after=24)
    for k in range(120):
        assert f.classify(k / 120.0, 10.0 + k / 120.0) == "on_time"
    # The replay paused for 5 s and goes on with its old stream time: every frame looks 5 s late.
    late = [f.classify((120 + k) / 120.0, 15.0 + (120 + k) / 120.0) for k in range(40)]
    assert late == ["late"] * 23 + ["on_time"] * 17 and f.rebased == 1


class HandServer:
    """A UDP socket playing a NatNet server by hand: it answers the handshake, then sends what it is told."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(10.0)
        self.port = self.sock.getsockname()[1]
        self.client: tuple | None = None
        self.t0 = time.monotonic()
        self._thread = threading.Thread(target=self._handshake, daemon=True)
        self._thread.start()

    def _handshake(self) -> None:
        while True:
            data, addr = self.sock.recvfrom(65536)
            mid, _ = packets.parse_request(data)
            if mid == packets.NAT_CONNECT:
                self.sock.sendto(packets.server_info("hand", (4, 1)), addr)
            elif mid == packets.NAT_REQUEST_MODELDEF:
                self.sock.sendto(packets.model_definition([("P", list(OBSERVATION_JOINTS))], (4, 1)), addr)
                self.client = addr
                return

    def wait(self) -> None:
        self._thread.join(10.0)
        assert self.client is not None, "the source never asked for the model definition"

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.client)

    def frame(self, k: int, pos: np.ndarray = POS, t: float | None = None) -> bytes:
        """Send frame ``k`` at stream time ``t`` (default: ``k / 120`` s); returns the packet."""
        markers = packets.MarkerSetFrame("P", pos, np.zeros(len(pos), bool))
        packet = packets.frame_of_data(k, k / 120.0 if t is None else t, [markers], (4, 1))
        self.send(packet)
        return packet

    def now(self) -> float:
        """A stream time that follows this machine's clock (as Motive's does)."""
        return time.monotonic() - self.t0


def collect(source, count: int, timeout_s: float = 10.0) -> list:
    out: list = []
    deadline = time.monotonic() + timeout_s
    while len(out) < count and time.monotonic() < deadline:
        out.extend(source.poll())
        time.sleep(0.01)
    return out


@pytest.fixture()
def served():
    server = HandServer()
    source = NatNetHumanSource(NatNetSourceConfig(command_port=server.port, max_lateness_s=0.3))
    source.connect()
    try:
        server.wait()
        yield server, source
    finally:
        source.close()
        server.sock.close()


def test_reordered_and_duplicated_frames_are_dropped_and_counted(served):
    server, source = served
    order = [*range(10, 20), 15, 12, 19, *range(20, 25)[::-1], *range(25, 30), 29, 29]
    for k in order:
        server.frame(k)
    got = collect(source, 16)
    # Delivered: 10..19, 24 (the reversed block's first), 25..29; the rest is older than the newest.
    assert [o.frame for o in got] == [*range(10, 20), 24, *range(25, 30)]
    assert source.dropped_out_of_order == len(order) - 16
    assert np.all(np.diff([o.time_s for o in got]) > 0)


def test_a_late_frame_is_dropped_and_the_stream_goes_on(served):
    server, source = served
    for k in range(10):
        server.frame(k)
    assert len(collect(source, 10)) == 10
    time.sleep(1.0)  # the network holds the next frame for 1 s
    server.frame(10)  # stream time 1/120 s after the last, arriving 1 s later: late
    server.frame(10 + 120)  # stream time 1 s later: on time
    got = collect(source, 1)
    assert [o.frame for o in got] == [130]
    assert source.dropped_late == 1


def test_corrupt_truncated_and_flooding_packets_never_stop_the_source(served):
    server, source = served
    for k in range(5):
        server.frame(k, t=server.now())
    rng = np.random.default_rng(3)
    good = server.frame(5, t=server.now())
    for i in range(400):  # a flood of broken packets of every kind
        kind = i % 4
        if kind == 0:
            server.send(rng.bytes(int(rng.integers(0, 600))))
        elif kind == 1:
            server.send(good[: int(rng.integers(1, len(good)))])  # truncated
        elif kind == 2:
            flipped = bytearray(good)
            flipped[int(rng.integers(4, len(good)))] ^= 0xFF  # one corrupt byte
            server.send(bytes(flipped))
        else:
            server.frame(0, POS[:5], t=server.now())  # a marker set with too few markers
    time.sleep(0.5)  # past any corrupt timestamp the clock check lets through (< 0.3 s ahead)
    server.frame(500, t=server.now())
    server.frame(501, POS * np.float32(1e6), t=server.now())  # absurd but decodable: handed on
    got: list = []
    deadline = time.monotonic() + 10.0
    while not any(o.frame == 501 for o in got) and time.monotonic() < deadline:
        got.extend(collect(source, 1, timeout_s=0.5))
    # A corrupt byte in a position still decodes (UDP carries no NatNet checksum): such frames come
    # through like any other and the safety watchdog judges them; a corrupt timestamp far ahead is
    # dropped as early instead of blocking every later frame as out of order.
    assert [o.frame for o in got][-2:] == [500, 501], (
        [(o.frame, o.time_s) for o in got[-6:]],
        [(o.frame, o.time_s) for o in got],
        source.dropped_out_of_order,
        source.dropped_early,
        source.dropped_late,
    )
    assert source.dropped_undecodable > 0 and source.dropped_unmapped > 0  # UDP may drop some of a flood
    assert np.isfinite(got[-1].joints).all()


def test_a_corrupt_array_count_is_refused_at_once(served):
    # A corrupt device count of a 4.1 frame (its first byte flipped: 255 devices) makes natnet
    # 0.3.0 read the suffix as devices, one with a float array of 858,993,459 values: it built a
    # struct format of that many letters first (about 30 s, then MemoryError, measured under
    # shared load; found by the flood test).
    from natnet.packet_buffer import PacketBuffer

    from manicast.runtime.natnet_source import _strict_buffer_type

    server, source = served
    good = packets.frame_of_data(24, 0.2, [packets.MarkerSetFrame("P", POS, np.zeros(8, bool))], (4, 1))
    bad = bytearray(good)
    bad[-58] ^= 0xFF  # the device count: before its size field, the 48-byte suffix and params
    bad = bytes(bad)
    buffer = _strict_buffer_type(natnet)(bad)
    buffer.pointer = 4
    assert isinstance(buffer, PacketBuffer)
    with pytest.raises(packets.NatNetPacketError, match="floats do not fit"):
        natnet.DataFrame.read_from_buffer(buffer, natnet.Version(4, 1))
    server.send(bad)
    server.frame(30)
    assert [o.frame for o in collect(source, 1)] == [30]
    assert source.dropped_undecodable == 1


@pytest.mark.parametrize("version", packets.SUPPORTED_VERSIONS)
def test_every_one_byte_corruption_decodes_or_raises_a_packet_error(version):
    from manicast.runtime.natnet_source import _strict_buffer_type

    strict = _strict_buffer_type(natnet)
    v = natnet.Version(*version)
    frame = packets.frame_of_data(5, 0.2, [packets.MarkerSetFrame("P", POS, np.zeros(8, bool))], version)
    model = packets.model_definition([("P", list(OBSERVATION_JOINTS)), ("Q", ["a"])], version)
    outcomes = set()
    for kind, packet in ((natnet.DataFrame, frame), (natnet.DataDescriptions, model)):
        for i in range(4, len(packet)):
            bad = bytearray(packet)
            bad[i] ^= 0xFF
            buffer = strict(bytes(bad))
            buffer.pointer = 4
            try:
                kind.read_from_buffer(buffer, v)
                outcomes.add("decoded")
            except MemoryError:  # what a corrupt count used to cost, after ~30 s
                pytest.fail(f"{kind.__name__} {version}: byte {i} flipped: MemoryError")
            except Exception as err:  # noqa: BLE001 - any other decoding error is a dropped packet
                outcomes.add(type(err).__name__)
    assert "decoded" in outcomes and len(outcomes) > 1


def test_max_lateness_config():
    with pytest.raises(ValueError, match="max_lateness_s"):
        NatNetSourceConfig(max_lateness_s=0.0)
    assert NatNetSourceConfig(max_lateness_s=None).max_lateness_s is None
