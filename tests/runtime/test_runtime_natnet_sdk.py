"""``manicast stream`` served to OptiTrack's own NatNet SDK 4.0 Python sample client (vendored).

The client is ``tests/runtime/natnet_sdk/NatNetClient.py`` (Apache-2.0, origin in ``NOTICE.md``
there): its requests, sockets, keep-alives and unpacking run as published. The SDK ends every
request with a NUL byte its header's size does not count (``NAT_KEEPALIVE``,
``NAT_REQUEST_MODELDEF``, ``NAT_REQUEST_FRAMEOFDATA``: size 0, one byte); a server that dropped
those forgot the client after ``client_timeout_s`` (10 s) and never sent it a model definition.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from manicast.data.comad import write_comad_episode
from manicast.data.io import read_episodes
from manicast.data.synth.generate import generate_episode, participants
from manicast.runtime import natnet_packets as packets
from manicast.runtime.natnet_server import NatNetServer, StreamConfig

SDK_DIR = Path(__file__).resolve().parent / "natnet_sdk"
sys.path.insert(0, str(SDK_DIR))
import NatNetClient as sdk  # noqa: E402

#: Seconds of stream each SDK client must receive without a break (three client timeouts).
STREAM_S = 30.0
GROUP = "239.255.42.99"


class RecordingClient(sdk.NatNetClient):
    """The SDK sample client, keeping what it decodes (the sample only prints it).

    Only the SDK's private unpack methods are wrapped (the result is kept, then returned
    unchanged); for multicast, its data socket is the SDK's own code bound to ``('', port)``
    instead of ``(local_ip_address, port)``, which Linux never delivers a group's datagrams to.
    """

    def __init__(self, command_port: int, data_port: int, multicast: bool) -> None:
        super().__init__()
        self.set_print_level(0)
        self.server_ip_address = "127.0.0.1"
        self.local_ip_address = "127.0.0.1"
        self.multicast_address = GROUP
        self.command_port = command_port
        self.data_port = data_port
        self.use_multicast = multicast
        self.frames: list[tuple[int, float, list[tuple[str, np.ndarray]]]] = []
        self.descriptions: list = []
        self.early_frames = 0
        self.messages: list[tuple[bool, int]] = []  # (came on the command socket, message id)

    def _NatNetClient__unpack_mocap_data(self, data, packet_size, major, minor):  # noqa: N802
        offset, mocap = sdk.NatNetClient._NatNetClient__unpack_mocap_data(
            self, data, packet_size, major, minor
        )
        if (major, minor) == (0, 0):
            # A frame that came before the sample read the server info: it decodes it with the
            # layout of version 0.0 (a float32 timestamp, no skeletons...), as it would Motive's.
            self.early_frames += 1
            return offset, mocap
        sets = [
            (m.model_name.decode("utf-8"), np.asarray(m.marker_pos_list, dtype=np.float32))
            for m in mocap.marker_set_data.marker_data_list
        ]
        self.frames.append((mocap.prefix_data.frame_number, mocap.suffix_data.timestamp, sets))
        return offset, mocap

    def _NatNetClient__unpack_data_descriptions(self, data, packet_size, major, minor):  # noqa: N802
        offset, descs = sdk.NatNetClient._NatNetClient__unpack_data_descriptions(
            self, data, packet_size, major, minor
        )
        self.descriptions.append(descs)
        return offset, descs

    def _NatNetClient__process_message(self, data, print_level=0):  # noqa: N802
        message_id = sdk.NatNetClient._NatNetClient__process_message(self, data, print_level)
        self.messages.append((threading.current_thread() is self.command_thread, message_id))
        return message_id

    def _NatNetClient__create_data_socket(self, port):  # noqa: N802
        if not self.use_multicast:
            return sdk.NatNetClient._NatNetClient__create_data_socket(self, port)
        result = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, 0)
        result.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        result.setsockopt(
            socket.IPPROTO_IP,
            socket.IP_ADD_MEMBERSHIP,
            socket.inet_aton(self.multicast_address) + socket.inet_aton(self.local_ip_address),
        )
        result.bind(("", port))
        return result

    def stop(self) -> None:
        """The sample's ``shutdown()``, after waking its data thread.

        The sample's data socket has no timeout, and on Linux closing a socket does not wake a
        thread blocked reading it: ``shutdown()`` alone would wait forever. A 4-byte datagram to
        the data socket (message id 10, which the sample reads as unknown and ignores) lets the
        thread see ``stop_threads`` and end.
        """
        self.stop_threads = True
        port = self.data_socket.getsockname()[1]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as wake:
            wake.sendto(struct.pack("<HH", packets.NAT_KEEPALIVE, 0), ("127.0.0.1", port))
        self.data_thread.join(5.0)
        assert not self.data_thread.is_alive(), "the SDK client's data thread did not end"
        self.shutdown()

    def request(self, command: int, text: str = "") -> int:
        return self.send_request(
            self.command_socket, command, text, (self.server_ip_address, self.command_port)
        )


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _recv_until(sock: socket.socket, message_id: int, timeout_s: float = 5.0) -> bytes:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        sock.settimeout(max(0.01, deadline - time.monotonic()))
        try:
            data = sock.recv(65536)
        except TimeoutError:
            break
        if packets.parse_header(data)[0] == message_id:
            return data
    raise AssertionError(f"no message {message_id} from the server within {timeout_s} s")


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A CoMaD file of a synthetic handover, and the episode as manicast reads it back."""
    episode = generate_episode("handover", 3, participants(0), 0, quick=True).episode
    path = write_comad_episode(episode, tmp_path_factory.mktemp("natnet_sdk") / "handover_3.json")
    return path, read_episodes(path)[0]


@pytest.mark.parametrize("version", packets.SUPPORTED_VERSIONS)
def test_every_request_the_sdk_frames_is_answered(recording, version):
    # Multicast only: no frame reaches the test socket unless it asked for one.
    _, episode = recording
    config = StreamConfig(
        command_port=0, data_port=_free_udp_port(), multicast_group=GROUP, unicast=False, version=version
    )
    client = sdk.NatNetClient()  # only its send_request: the bytes exactly as the SDK frames them
    with (
        NatNetServer(episode, config) as server,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock,
    ):
        sock.bind(("127.0.0.1", 0))
        addr = ("127.0.0.1", server.port)
        client.send_request(sock, client.NAT_CONNECT, "", addr)
        info = _recv_until(sock, packets.NAT_SERVERINFO)
        assert info[4 + 256 + 4 : 4 + 256 + 6] == bytes(version)
        client.send_keep_alive(sock, *addr)
        client.send_request(sock, client.NAT_REQUEST_MODELDEF, "", addr)
        modeldef = _recv_until(sock, packets.NAT_MODELDEF)
        if version < (4, 1):  # the 4.0 sample cannot read 4.1's sized descriptions
            size = len(modeldef) - 4
            _, descs = client._NatNetClient__unpack_data_descriptions(modeldef[4:], size, *version)
            assert [d.marker_set_name.decode() for d in descs.marker_set_list] == list(episode.persons)
        client.send_request(sock, client.NAT_REQUEST_FRAMEOFDATA, "", addr)
        _recv_until(sock, packets.NAT_FRAMEOFDATA)
        for text in ("TimelinePlay", "SetPlaybackTakeName,Übung_1"):  # the SDK sizes text in characters
            client.send_request(sock, client.NAT_REQUEST, text, addr)
            assert packets.parse_header(_recv_until(sock, packets.NAT_RESPONSE))[1] == b"OK\0"
        assert server.bad_requests == 0
        assert sock.getsockname() in server.clients()  # the keep-alive (and ping) kept it listed

        # Truly malformed packets are still refused (and counted), and the server answers after them.
        for bad in (
            b"\x0a",  # shorter than a header
            b"\x02\x00\x10\x00abc",  # truncated: 16 bytes announced, 3 sent
            b"\x0a\x00\x00\x00X",  # a byte past the size that is not the SDK's NUL
            b"\x02\x00\x03\x00ab\0junk",  # text of the right size, then garbage
            b"\x02\x00\x03\x00\xff\xfe\0",  # text that is not UTF-8
        ):
            sock.sendto(bad, addr)
        client.send_request(sock, client.NAT_REQUEST_MODELDEF, "", addr)
        _recv_until(sock, packets.NAT_MODELDEF)
        assert server.bad_requests == 5


def test_parse_request_accepts_sdk_framing_and_refuses_garbage():
    assert packets.parse_request(b"\x0a\x00\x00\x00\0") == (packets.NAT_KEEPALIVE, "")
    assert packets.parse_request(b"\x04\x00\x00\x00") == (packets.NAT_REQUEST_MODELDEF, "")
    assert packets.parse_request(b"\x00\x00\x05\x00Ping\0") == (packets.NAT_CONNECT, "Ping")
    text = "Take,é".encode()  # 6 characters, 7 bytes: the SDK sends size 7 for 8 bytes
    assert packets.parse_request(b"\x02\x00\x07\x00" + text + b"\0") == (packets.NAT_REQUEST, "Take,é")
    # The SDK 4.1 ping: 270 bytes ("Ping", NULs, the requested version at 265..268) + a NUL, size 271.
    ping41 = bytearray(270)
    ping41[0:4] = b"Ping"
    ping41[265:269] = bytes((4, 1, 0, 0))
    assert packets.parse_request(b"\x00\x00\x0f\x01" + bytes(ping41) + b"\0") == (packets.NAT_CONNECT, "Ping")
    for bad, match in (
        (b"\x0a\x00", "shorter"),
        (b"\x02\x00\x09\x00abc\0", "truncated"),
        (b"\x0a\x00\x00\x00\0X", "not NUL padding"),
        (
            b"\x02\x00\x02\x00Take,\xc3\xa9\0",
            "not NUL padding",
        ),  # a size matching neither bytes nor characters
    ):
        with pytest.raises(packets.NatNetPacketError, match=match):
            packets.parse_request(bad)


def _default_sigint() -> None:
    # A pytest started in the background by a non-interactive shell (`nohup pytest &`) has SIGINT
    # ignored and its children inherit that: the stream then ignored the SIGINT that stops it (its
    # main thread was still waiting, found with the faulthandler below). Reset it in the child.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start_stream(path: Path, log: Path, *args: str) -> tuple[subprocess.Popen, int]:
    """``manicast -v stream`` in its own process; returns it and its command port."""
    command = [sys.executable, "-m", "manicast.cli", "-v", "stream", "--source", str(path), "--port", "0"]
    with log.open("w") as stderr:  # the child keeps its own descriptor of the log
        process = subprocess.Popen(
            [*command, "--natnet-version", "4.0", "--loop", "--duration", "600", *args],
            stdout=subprocess.PIPE,
            stderr=stderr,
            text=True,
            env={**os.environ, "PYTHONFAULTHANDLER": "1"},
            preexec_fn=_default_sigint,
        )
    assert process.stdout is not None
    line = process.stdout.readline()
    found = re.search(r"on 127\.0\.0\.1:(\d+)", line)
    if found is None:
        process.kill()
        raise AssertionError(f"manicast stream did not start: {line!r}; log: {log.read_text()}")
    return process, int(found.group(1))


def _stop_stream(process: subprocess.Popen, log: Path) -> str:
    """Ctrl-C the stream; if it has not exited 20 s later, abort it so that its faulthandler
    (``PYTHONFAULTHANDLER``) writes every thread's stack to the log, and fail with that stack."""
    process.send_signal(signal.SIGINT)
    try:
        out, _ = process.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        process.send_signal(signal.SIGABRT)
        process.communicate(timeout=10)
        raise AssertionError(
            f"manicast stream did not exit within 20 s of SIGINT; its threads:\n{log.read_text()[-6000:]}"
        ) from None
    return out


def _check_frames(client: RecordingClient, episode, label: str) -> None:
    names = list(episode.persons)
    expected = np.stack([episode.persons[p].positions for p in names], axis=1).astype(np.float32)
    missing = np.stack([episode.persons[p].missing for p in names], axis=1)
    expected[missing] = 0.0  # occluded markers go out as (0, 0, 0)
    frames = list(client.frames)
    assert frames, f"{label}: the SDK client received no frame"
    # Unique numbers: the frame the client asked for repeats one the stream sent.
    numbers = np.unique([f[0] for f in frames])
    assert len(frames) - len(numbers) <= 1, f"{label}: frames repeated"
    span_s = (numbers[-1] - numbers[0]) / episode.rate_hz
    assert span_s >= STREAM_S, f"{label}: frames cover {span_s:.1f} s of stream, not {STREAM_S} s"
    # Never forgotten: no silence anywhere near the 10 s client timeout. The sample formats every
    # frame it decodes as text; on a starved CPU it falls behind and its socket drops frames
    # (measured: 1 in 6 kept at a load of 17 on 2 cores), so only the gaps are bounded.
    gap = int(np.diff(numbers).max())
    assert gap <= 2 * episode.rate_hz, f"{label}: no frame for {gap / episode.rate_hz:.1f} s"
    for number, timestamp, sets in frames:
        assert timestamp == number / episode.rate_hz
        assert [name for name, _ in sets] == names
        k = number % episode.num_frames
        for p, (_, positions) in enumerate(sets):
            assert np.array_equal(positions, expected[k, p]), f"{label}: frame {number}, {names[p]}"
    assert client.descriptions, f"{label}: no model definition received"
    for descs in client.descriptions:
        got = [
            (d.marker_set_name.decode(), [m.decode() for m in d.marker_names_list])
            for d in descs.marker_set_list
        ]
        assert got == [(name, list(episode.joint_names)) for name in names]


@pytest.mark.slow
def test_sdk_client_receives_30_s_unicast_and_multicast(recording, tmp_path):
    path, episode = recording
    data_port = _free_udp_port()
    unicast, unicast_port = _start_stream(path, tmp_path / "unicast.log")
    multicast, multicast_port = _start_stream(
        path, tmp_path / "multicast.log", "--multicast", GROUP, "--no-unicast", "--data-port", str(data_port)
    )
    clients = {
        "unicast": RecordingClient(unicast_port, 1511, multicast=False),
        "multicast": RecordingClient(multicast_port, data_port, multicast=True),
    }
    try:
        for client in clients.values():
            assert client.run(), "the SDK client could not open its sockets"
            client.request(client.NAT_REQUEST_MODELDEF)  # what PythonSample.py does after run()
        deadline = time.monotonic() + STREAM_S + 120.0  # a loaded CI machine streams late
        while time.monotonic() < deadline:
            spans = [(c.frames[-1][0] - c.frames[0][0]) if c.frames else 0 for c in clients.values()]
            if min(spans) >= STREAM_S * episode.rate_hz + 12:
                break
            time.sleep(0.5)
        for client in clients.values():  # the other requests, once, late in the stream
            client.request(client.NAT_REQUEST_FRAMEOFDATA)
            client.send_command("TimelinePlay")
            client.request(client.NAT_REQUEST_MODELDEF)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and not all(
            len(c.descriptions) >= 2 and any(mid == packets.NAT_RESPONSE for _, mid in c.messages)
            for c in clients.values()
        ):
            time.sleep(0.1)
    finally:
        for client in clients.values():
            if client.command_socket is not None:
                client.stop()
        try:
            outputs = {
                "unicast": _stop_stream(unicast, tmp_path / "unicast.log"),
                "multicast": _stop_stream(multicast, tmp_path / "multicast.log"),
            }
        finally:
            for process in (unicast, multicast):
                if process.poll() is None:
                    process.kill()
                    process.wait()
    for label, client in clients.items():
        log = (tmp_path / f"{label}.log").read_text()
        assert "malformed" not in log, log[-2000:]
        assert "0 malformed requests ignored" in outputs[label], outputs[label]
        ids = [message_id for _, message_id in client.messages]
        assert ids.count(packets.NAT_SERVERINFO) == 1 and ids.count(packets.NAT_RESPONSE) == 1
        assert len(client.descriptions) == 2
        _check_frames(client, episode, label)
    # Unicast frames come on the command socket; the multicast client's only frame there is the
    # one it asked for (NAT_REQUEST_FRAMEOFDATA), all others come from the group.
    # Unicast frames follow the server info on the same socket and thread: none decoded as 0.0.
    assert clients["unicast"].early_frames == 0
    on_command = [mid for command, mid in clients["multicast"].messages if command]
    assert on_command.count(packets.NAT_FRAMEOFDATA) == 1
    assert [command for command, mid in clients["unicast"].messages if mid == packets.NAT_FRAMEOFDATA] == [
        True
    ] * len(clients["unicast"].frames)
