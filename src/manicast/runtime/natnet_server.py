"""A NatNet server that plays a recording as a live motion-capture stream.

It stands in for OptiTrack Motive: the command socket (``host:command_port``, 1510 by default)
answers pings, model-definition and frame requests and text commands; frames of every person's
markers (one marker set per person, named after the person, markers in the episode's order) are
sent at the recording's rate (or ``rate_hz``) to every unicast client that pinged or sent a
keep-alive in the last ``client_timeout_s`` seconds (to the address it sent from, as Motive does),
and, when ``multicast_group`` is set, to ``multicast_group:data_port``. Stream time starts at 0 s
at the first frame; frame ``k`` carries timestamp ``k / rate_hz`` and the recorded frame nearest to
that time. Positions are the episode's world frame (metres, z up), float32. Packets are encoded by
:mod:`manicast.runtime.natnet_packets`.

With ``content="skeleton"`` each person is a Motive *Skeleton* asset instead of a marker set:
the 13 bones of the Conventional Upper Body template (named ``<person>_<bone>``, as Motive 2.x
names them; ids ``1..13``, skeleton ids ``1..P``), posed from the recorded joints by
:func:`manicast.runtime.natnet_skeleton.bone_poses` (positions and how orientations are
derived are stated there), in Motive's global or local skeleton coordinates
(``skeleton_coordinates``); no marker set is sent. A bone whose joints are missing goes out with
``tracking_valid`` False, position ``(0, 0, 0)`` and the identity orientation.
"""

from __future__ import annotations

import logging
import math
import socket
import threading
import time
from dataclasses import dataclass

import numpy as np

from manicast.data.episode import Episode
from manicast.runtime import natnet_packets as packets
from manicast.runtime import natnet_skeleton as skeleton

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class StreamConfig:
    """How a recording is streamed.

    Attributes:
        host: IPv4 address the command socket binds to (``127.0.0.1``: loopback only).
        command_port: the command port (Motive: 1510); 0 picks a free port (see ``NatNetServer.port``).
        data_port: the multicast data port (Motive: 1511).
        multicast_group: IPv4 multicast group for frames, or None for unicast only.
        multicast_interface: IPv4 address of the interface multicast leaves from (default: ``host``).
        unicast: also send frames to each client that pinged (False: multicast only, as Motive in
            multicast mode; needs ``multicast_group``).
        rate_hz: frames per second sent; None is the recording's rate.
        version: NatNet protocol version ``(major, minor)`` spoken.
        loop: start again from the first frame after the last (stream time keeps increasing).
        client_timeout_s: a unicast client silent for longer than this (no ping, no keep-alive)
            stops receiving frames.
        wait_for_client: hold the first frame until a client has pinged (so a client started
            second still sees the recording from its start); False streams at once.
        content: ``"markers"`` (a marker set per person) or ``"skeleton"`` (a Motive skeleton
            per person; see the module docstring).
        skeleton_coordinates: ``"global"`` or ``"local"`` bone poses (Motive's streaming setting).
    """

    host: str = "127.0.0.1"
    command_port: int = 1510
    data_port: int = 1511
    multicast_group: str | None = None
    multicast_interface: str | None = None
    unicast: bool = True
    rate_hz: float | None = None
    version: tuple[int, int] = (4, 1)
    loop: bool = False
    client_timeout_s: float = 10.0
    wait_for_client: bool = True
    content: str = "markers"
    skeleton_coordinates: str = "global"

    def __post_init__(self) -> None:
        if self.content not in ("markers", "skeleton"):
            raise ValueError(f"StreamConfig.content must be 'markers' or 'skeleton' (got {self.content!r})")
        if self.skeleton_coordinates not in ("global", "local"):
            raise ValueError(
                "StreamConfig.skeleton_coordinates must be 'global' or 'local' "
                f"(got {self.skeleton_coordinates!r})"
            )
        if self.rate_hz is not None and not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"StreamConfig.rate_hz must be > 0 Hz (got {self.rate_hz!r})")
        if tuple(self.version) not in packets.SUPPORTED_VERSIONS:
            raise ValueError(
                f"StreamConfig.version must be one of {packets.SUPPORTED_VERSIONS} (got {self.version!r})"
            )
        for name in ("command_port", "data_port"):
            port = getattr(self, name)
            if not 0 <= port < 65536:
                raise ValueError(f"StreamConfig.{name} must be a UDP port 0..65535 (got {port!r})")
        if not self.unicast and self.multicast_group is None:
            raise ValueError("StreamConfig: unicast=False needs a multicast_group, or no client gets frames")
        if not self.client_timeout_s > 0:
            raise ValueError(f"StreamConfig.client_timeout_s must be > 0 s (got {self.client_timeout_s!r})")


class NatNetServer:
    """Stream one episode over NatNet (see the module docstring); use as a context manager.

    Args:
        episode: the recording; every person becomes one marker set.
        config: sockets, rate and protocol version.

    Attributes:
        frames_sent: frames sent so far (each counted once, whatever the number of receivers).
        bad_requests: malformed packets received on the command port (ignored).
    """

    def __init__(self, episode: Episode, config: StreamConfig | None = None) -> None:
        self.episode = episode
        self.config = config or StreamConfig()
        self.rate_hz = float(self.config.rate_hz or episode.rate_hz)
        self.version = (int(self.config.version[0]), int(self.config.version[1]))
        self._names = list(episode.persons)
        self._positions = np.stack(
            [episode.persons[p].positions for p in self._names], axis=1
        )  # (F, P, M, 3)
        self._missing = np.stack([episode.persons[p].missing for p in self._names], axis=1)  # (F, P, M)
        self._skeleton = self.config.content == "skeleton"
        if self._skeleton:
            self._bones = self._pose_bones(episode)
            self._modeldef = packets.model_definition(
                [], self.version, skeletons=self._skeleton_descriptions()
            )
        else:
            self._modeldef = packets.model_definition(
                [(name, list(episode.joint_names)) for name in self._names], self.version
            )
        self._clients: dict[tuple[str, int], float] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._finished = threading.Event()
        self._client_seen = threading.Event()
        self._threads: list[threading.Thread] = []
        self._frame = 0
        self.frames_sent = 0
        self.bad_requests = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._sock.bind((self.config.host, self.config.command_port))
        self._sock.settimeout(0.05)
        self._mcast: socket.socket | None = None
        if self.config.multicast_group is not None:
            self._mcast = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
            interface = self.config.multicast_interface or self.config.host
            self._mcast.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(interface))
            self._mcast.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
            self._mcast.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        self._server_info = packets.server_info(
            "manicast stream",
            self.version,
            data_port=self.config.data_port,
            multicast=self.config.multicast_group is not None,
            multicast_group=self.config.multicast_group or "0.0.0.0",
        )

    @property
    def port(self) -> int:
        """The command port actually bound."""
        return int(self._sock.getsockname()[1])

    @property
    def num_stream_frames(self) -> int:
        """Frames of one pass through the recording at :attr:`rate_hz`."""
        return max(1, int(round(self.episode.num_frames / self.episode.rate_hz * self.rate_hz)))

    @property
    def finished(self) -> bool:
        """True once a non-looping stream has sent its last frame."""
        return self._finished.is_set()

    def clients(self) -> list[tuple[str, int]]:
        """Unicast clients currently receiving frames."""
        now = time.monotonic()
        with self._lock:
            return [a for a, seen in self._clients.items() if now - seen <= self.config.client_timeout_s]

    def _pose_bones(self, episode: Episode) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(F, P, 13, 3)`` positions, ``(F, P, 13, 4)`` orientations, ``(F, P, 13)`` valid, as streamed."""
        names = list(episode.joint_names)
        out = []
        for person in self._names:
            track = episode.persons[person]
            positions = {n: track.positions[:, i] for i, n in enumerate(names)}
            missing = {n: track.missing[:, i] for i, n in enumerate(names)}
            try:
                pos, quat, valid = skeleton.bone_poses(positions, missing)
            except KeyError as err:
                raise ValueError(
                    f"{episode.source}: person {person!r} lacks joint {err.args[0]!r} a skeleton stream needs"
                ) from None
            pos = np.where(valid[..., None], pos, np.float32(0.0))
            quat = np.where(valid[..., None], quat, np.array([0, 0, 0, 1], np.float32))
            if self.config.skeleton_coordinates == "local":
                parents = self._parents()
                for f in range(pos.shape[0]):
                    local_pos, local_q = skeleton.global_to_local(pos[f], quat[f], parents)
                    pos[f], quat[f] = local_pos.astype(np.float32), local_q.astype(np.float32)
            out.append((pos, quat, valid))
        return (
            np.stack([o[0] for o in out], axis=1),
            np.stack([o[1] for o in out], axis=1),
            np.stack([o[2] for o in out], axis=1),
        )

    @staticmethod
    def _parents() -> list[int]:
        bones = skeleton.UPPER_BODY_BONES
        return [-1 if (p := skeleton.UPPER_BODY_PARENTS[b]) is None else bones.index(p) for b in bones]

    def _skeleton_descriptions(self) -> list[packets.SkeletonDescription]:
        bones = skeleton.UPPER_BODY_BONES
        parents = self._parents()
        pos, _, valid = self._bones
        out = []
        for p, person in enumerate(self._names):
            whole = np.flatnonzero(valid[:, p].all(axis=1))
            first = pos[whole[0] if whole.size else 0, p].astype(np.float64)
            descriptions = []
            for b, bone in enumerate(bones):
                offset = first[b] - (
                    first[parents[b]]
                    if parents[b] >= 0 and self.config.skeleton_coordinates == "global"
                    else 0.0
                )
                descriptions.append(
                    packets.BoneDescription(f"{person}_{bone}", b + 1, parents[b] + 1, tuple(offset))
                )
            out.append(packets.SkeletonDescription(person, p + 1, descriptions))
        return out

    def frame_packet(self, k: int) -> bytes:
        """The ``NAT_FRAMEOFDATA`` packet of stream frame ``k`` (timestamp ``k / rate_hz`` s)."""
        n = self.num_stream_frames
        t = k / self.rate_hz
        src = int(round((k % n) / self.rate_hz * self.episode.rate_hz))
        src = min(src, self.episode.num_frames - 1)
        if self._skeleton:
            pos, quat, valid = self._bones
            skeletons = [
                packets.SkeletonFrame(
                    p + 1,
                    [
                        packets.RigidBodyFrame(
                            (p + 1) << 16 | (b + 1), pos[src, p, b], quat[src, p, b], 0.0, valid[src, p, b]
                        )
                        for b in range(pos.shape[2])
                    ],
                )
                for p in range(len(self._names))
            ]
            return packets.frame_of_data(
                k, t, [], self.version, stamp_ticks=int(round(t * 1e9)), skeletons=skeletons
            )
        sets = [
            packets.MarkerSetFrame(name, self._positions[src, p], self._missing[src, p])
            for p, name in enumerate(self._names)
        ]
        return packets.frame_of_data(k, t, sets, self.version, stamp_ticks=int(round(t * 1e9)))

    def start(self) -> NatNetServer:
        """Start the command and frame threads (returns self)."""
        self._threads = [
            threading.Thread(target=self._serve_commands, name="natnet-command", daemon=True),
            threading.Thread(target=self._serve_frames, name="natnet-frames", daemon=True),
        ]
        for thread in self._threads:
            thread.start()
        logger.info(
            "streaming %s (%d persons) on %s:%d at %.1f Hz, NatNet %d.%d%s",
            self.episode.name or self.episode.source,
            len(self._names),
            self.config.host,
            self.port,
            self.rate_hz,
            *self.version,
            f", multicast {self.config.multicast_group}:{self.config.data_port}" if self._mcast else "",
        )
        return self

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until a non-looping stream ends (True) or ``timeout_s`` passes (False)."""
        return self._finished.wait(timeout_s)

    def close(self) -> None:
        """Stop both threads and close the sockets (idempotent)."""
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2.0)
        self._threads = []
        self._sock.close()
        if self._mcast is not None:
            self._mcast.close()

    def __enter__(self) -> NatNetServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _serve_commands(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self._sock.recvfrom(65536)
            except TimeoutError:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                continue
            try:
                self._answer(data, addr)
            except packets.NatNetPacketError as err:
                self.bad_requests += 1
                logger.debug("ignored a malformed request from %s: %s", addr, err)
            except OSError as err:
                logger.debug("could not answer %s: %s", addr, err)

    def _answer(self, data: bytes, addr: tuple[str, int]) -> None:
        message_id, text = packets.parse_request(data)
        if message_id in (packets.NAT_CONNECT, packets.NAT_KEEPALIVE):
            with self._lock:
                self._clients[addr] = time.monotonic()
            if message_id == packets.NAT_CONNECT:
                self._sock.sendto(self._server_info, addr)
                self._client_seen.set()
                logger.info("client %s:%d connected", *addr)
        elif message_id == packets.NAT_REQUEST_MODELDEF:
            self._sock.sendto(self._modeldef, addr)
        elif message_id == packets.NAT_REQUEST_FRAMEOFDATA:
            self._sock.sendto(self.frame_packet(self._frame), addr)
        elif message_id == packets.NAT_REQUEST:
            self._sock.sendto(packets.response("OK" if text else ""), addr)
        elif message_id == packets.NAT_DISCONNECT:
            with self._lock:
                self._clients.pop(addr, None)
        else:
            self._sock.sendto(packets.unrecognized(), addr)

    def _serve_frames(self) -> None:
        period = 1.0 / self.rate_hz
        if self.config.wait_for_client:
            while not self._client_seen.wait(0.05):
                if self._stop.is_set():
                    return
        start = time.perf_counter()
        k = 0
        total = self.num_stream_frames
        while not self._stop.is_set():
            if not self.config.loop and k >= total:
                self._finished.set()
                return
            delay = start + k * period - time.perf_counter()
            if delay > 0:
                self._stop.wait(delay)
                if self._stop.is_set():
                    return
            self._frame = k
            packet = self.frame_packet(k)
            for addr in self.clients() if self.config.unicast else ():
                try:
                    self._sock.sendto(packet, addr)
                except OSError as err:
                    logger.debug("frame %d to %s failed: %s", k, addr, err)
            if self._mcast is not None:
                try:
                    self._mcast.sendto(packet, (self.config.multicast_group, self.config.data_port))
                except OSError as err:
                    logger.debug("multicast frame %d failed: %s", k, err)
            self.frames_sent += 1
            k += 1
