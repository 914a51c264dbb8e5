"""A :class:`~manicast.runtime.interfaces.HumanSource` reading an OptiTrack NatNet stream.

The client is the ``natnet`` package from PyPI (``pip install natnet``; the ``live`` extra of this
project). It pings the server's command port, asks for the model definition and receives frames
(unicast: on its command socket; multicast: on the group's data port). The tracked person is one
asset of the model definition, found in this order (``NatNetSourceConfig.track`` narrows it):

* a **marker set** (named ``marker_set``; by default the first set that holds every mapped
  marker) whose markers map to the 7 forecast joints + the waist: by default CoMaD's 25-marker
  Motive skeleton, whose marker names are the joint names
  (:data:`~manicast.skeleton.REQUIRED_JOINTS`), bare or with Motive 2.x's ``<set>_`` prefix;
  another marker set names its own markers in :attr:`NatNetSourceConfig.joint_markers`;
* a Motive **skeleton** (named ``marker_set``; by default the first that holds every mapped
  bone) whose bones map to the joints: by default
  :data:`~manicast.runtime.natnet_skeleton.MOTIVE_JOINT_BONES` (shoulders = ``UArm``, elbows =
  ``FArm``, wrists = ``Hand``, ``BackTop`` = ``Neck``, waist = ``Hip``: a bone's position is its
  proximal joint), bone names bare or ``<skeleton>_`` prefixed; another map is
  :attr:`NatNetSourceConfig.joint_bones`. Bone poses are Motive's global skeleton coordinates,
  or, with ``skeleton_coordinates="local"``, composed along the bone hierarchy of the
  description (:func:`~manicast.runtime.natnet_skeleton.local_to_global`).

A marker streamed as ``(0, 0, 0)`` or non-finite is missing (Motive's and CoMaD's convention); a
bone is missing when its ``tracking_valid`` flag is off or its position is ``(0, 0, 0)`` or
non-finite. An observation's ``markers`` are the tracked marker set's markers, or the
tracked skeleton's bone positions (global, in the description's bone order). Timestamps are the
stream's (the frame suffix's timestamp, seconds); natnet 0.3.0 reads the 4.1 suffix one 8-byte
field early, which shifts only the suffix ``params`` it reports, not the timestamp used here.

Robustness: after the client's handshake (ping, server info), packets are read on the source's own
thread. Frames of protocol 3.0 and later are decoded by :func:`~manicast.runtime.natnet_frames.
decode_frame` (struct and numpy views of the parts a run reads: a tenth of natnet's time, which
held Python's GIL for 0.5-1 ms a frame beside the planner; natnet stays its reference in the
tests); older frames and model definitions by natnet's decoders on a strict buffer (a read past
the end raises; natnet's
own buffer would return empty strings forever on a count larger than the packet, and a corrupt
float-array count of ~2^32 would take it about 30 s to end in a MemoryError); any packet whose
header size disagrees with its length, or that cannot be decoded (corrupt, truncated, unknown), is
dropped and counted, never raised; unicast keep-alives go out every second; frames whose stream time is not
later than the newest delivered one are dropped and counted (out of order, repeated); frames that
arrive more than :attr:`NatNetSourceConfig.max_lateness_s` behind the stream's clock, or claim a
stream time that far ahead of it (a corrupt timestamp), are dropped and counted (late, early: see
:class:`LatenessFilter`).
"""

from __future__ import annotations

import logging
import math
import select
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from manicast.data.rotations import up_axis_rotation
from manicast.runtime.interfaces import OBSERVATION_JOINTS, HumanObservation
from manicast.runtime.natnet_frames import FrameData, decodable, decode_frame, from_natnet
from manicast.runtime.natnet_packets import NAT_FRAMEOFDATA, NAT_MODELDEF, NatNetPacketError, parse_header
from manicast.runtime.natnet_skeleton import (
    MOTIVE_JOINT_BONES,
    bone_key,
    local_to_global,
    missing_bones,
    template_of,
)

logger = logging.getLogger(__name__)

#: Default mapping observation joint -> marker name: CoMaD's Motive skeleton names its markers so.
COMAD_JOINT_MARKERS: tuple[tuple[str, str], ...] = tuple((name, name) for name in OBSERVATION_JOINTS)


@dataclass(frozen=True)
class NatNetSourceConfig:
    """Where the stream comes from and how its markers become joints.

    Attributes:
        server: IPv4 address of the NatNet server (Motive, or ``manicast stream``).
        local: IPv4 address of this machine's interface towards the server.
        command_port: the server's command port (1510).
        data_port: the multicast data port (1511).
        multicast: receive frames from ``multicast_group`` instead of unicast.
        multicast_group: the multicast group's IPv4 address.
        marker_set: name of the tracked person's marker set or skeleton; None takes the first
            marker set holding every marker of ``joint_markers``, else the first skeleton
            holding every bone of ``joint_bones``.
        joint_markers: ``(joint, marker)`` pairs, one for each of
            :data:`~manicast.runtime.interfaces.OBSERVATION_JOINTS`.
        joint_bones: ``(joint, bone)`` pairs, one for each observation joint (bone names without
            the ``<skeleton>_`` prefix).
        track: ``"auto"`` (a marker set, else a skeleton), ``"marker_set"`` or ``"skeleton"``.
        skeleton_coordinates: ``"global"`` or ``"local"``: Motive's *Skeleton Coordinates*
            streaming setting.
        up_axis: the stream's up axis (Motive's default is ``"y"``; ``manicast stream`` sends ``"z"``);
            positions are rotated to z up.
        connect_timeout_s: how long :meth:`NatNetHumanSource.connect` waits for the server.
        queue_size: observations kept for :meth:`NatNetHumanSource.poll` (oldest dropped first).
        max_lateness_s: a frame arriving more than this behind the stream's clock is dropped as
            late, seconds (0.1: twelve 120 Hz frames, twice the safety watchdog's staleness limit);
            None keeps late frames.
    """

    server: str = "127.0.0.1"
    local: str = "127.0.0.1"
    command_port: int = 1510
    data_port: int = 1511
    multicast: bool = False
    multicast_group: str = "239.255.42.99"
    marker_set: str | None = None
    joint_markers: tuple[tuple[str, str], ...] = COMAD_JOINT_MARKERS
    joint_bones: tuple[tuple[str, str], ...] = MOTIVE_JOINT_BONES
    track: str = "auto"
    skeleton_coordinates: str = "global"
    up_axis: str = "z"
    connect_timeout_s: float = 5.0
    queue_size: int = 1024
    max_lateness_s: float | None = 0.1

    def __post_init__(self) -> None:
        for field in ("joint_markers", "joint_bones"):
            joints = [j for j, _ in getattr(self, field)]
            if sorted(joints) != sorted(OBSERVATION_JOINTS):
                raise ValueError(
                    f"NatNetSourceConfig.{field} must map each of {OBSERVATION_JOINTS} once (got {joints})"
                )
        if self.track not in ("auto", "marker_set", "skeleton"):
            raise ValueError(
                f"NatNetSourceConfig.track must be 'auto', 'marker_set' or 'skeleton' (got {self.track!r})"
            )
        if self.skeleton_coordinates not in ("global", "local"):
            raise ValueError(
                "NatNetSourceConfig.skeleton_coordinates must be 'global' or 'local' "
                f"(got {self.skeleton_coordinates!r})"
            )
        up_axis_rotation(self.up_axis)  # raises for an unknown axis
        if not (math.isfinite(self.connect_timeout_s) and self.connect_timeout_s > 0):
            raise ValueError(
                f"NatNetSourceConfig.connect_timeout_s must be > 0 s (got {self.connect_timeout_s!r})"
            )
        if self.queue_size < 1:
            raise ValueError(f"NatNetSourceConfig.queue_size must be >= 1 (got {self.queue_size!r})")
        if self.max_lateness_s is not None and not (
            math.isfinite(self.max_lateness_s) and self.max_lateness_s > 0
        ):
            raise ValueError(
                f"NatNetSourceConfig.max_lateness_s must be > 0 s or None (got {self.max_lateness_s!r})"
            )

    @property
    def markers(self) -> tuple[str, ...]:
        """Marker names in :data:`OBSERVATION_JOINTS` order."""
        by_joint = dict(self.joint_markers)
        return tuple(by_joint[j] for j in OBSERVATION_JOINTS)

    @property
    def bones(self) -> tuple[str, ...]:
        """Bone names in :data:`OBSERVATION_JOINTS` order."""
        by_joint = dict(self.joint_bones)
        return tuple(by_joint[j] for j in OBSERVATION_JOINTS)


#: Seconds between the unicast keep-alives sent to the server.
KEEPALIVE_PERIOD_S: float = 1.0


class LatenessFilter:
    """Tells frames on time from frames that arrive late, or whose stream time is ahead of the stream.

    The stream's clock is estimated from the least delayed frames: ``offset = arrival - stream
    time`` (seconds), and the baseline is the smallest offset seen, which may creep up by
    ``drift`` seconds per second of stream (clock drift between the mocap PC and this one; 1e-3:
    1000 ppm). A frame whose offset exceeds the baseline by more than ``max_lateness_s`` is
    **late**; one whose offset is more than ``max_lateness_s`` below it claims a stream time ahead
    of the stream's clock (**early**: a corrupt timestamp, which would otherwise make every later
    frame look out of order). When ``rebase_after`` frames in a row are late or early, the stream's
    clock itself has moved (a paused, restarted or skipping replay): the baseline is set to the
    current offset and frames count again.

    Args:
        max_lateness_s: how far off the stream's clock a frame may be, seconds.
        drift: the largest clock drift tracked, seconds per second.
        rebase_after: consecutive off-clock frames after which the baseline is set anew.
    """

    def __init__(self, max_lateness_s: float, drift: float = 1e-3, rebase_after: int = 24) -> None:
        self.max_lateness_s = float(max_lateness_s)
        self.drift = float(drift)
        self.rebase_after = int(rebase_after)
        self.rebased = 0
        self._baseline = math.inf
        self._baseline_time = -math.inf
        self._off_run = 0

    def classify(self, stream_time_s: float, arrival_s: float) -> str:
        """``"on_time"``, ``"late"`` or ``"early"``: a frame of stream time ``stream_time_s`` (finite, s).

        Args:
            stream_time_s: the frame's stream time, seconds.
            arrival_s: when it arrived, seconds of this machine's monotonic clock.
        """
        offset = arrival_s - stream_time_s
        if not math.isfinite(self._baseline):
            self._baseline, self._baseline_time = offset, stream_time_s
            return "on_time"
        baseline = self._baseline + self.drift * max(0.0, stream_time_s - self._baseline_time)
        off = offset - baseline
        if abs(off) <= self.max_lateness_s:
            if offset < baseline:
                self._baseline, self._baseline_time = offset, stream_time_s
            self._off_run = 0
            return "on_time"
        self._off_run += 1
        if self._off_run < self.rebase_after:
            return "late" if off > 0 else "early"
        logger.info("NatNet stream clock moved by %.3f s: re-based", off)
        self._baseline, self._baseline_time, self._off_run = offset, stream_time_s, 0
        self.rebased += 1
        return "on_time"


def _import_natnet() -> Any:
    try:
        import natnet
        import natnet.packet_buffer
    except ImportError as err:  # pragma: no cover - depends on the environment
        raise ImportError("the NatNet source needs the natnet package: pip install 'manicast[live]'") from err
    return natnet


def _strict_buffer_type(natnet: Any) -> Any:
    class StrictBuffer(natnet.packet_buffer.PacketBuffer):
        """natnet's buffer, raising on a string past the end or an array larger than the packet."""

        def read_string(self, max_length: int | None = None, static_length: bool = False) -> str:
            if self.pointer >= len(self.data):
                raise NatNetPacketError(f"string read past the end of a {len(self.data)}-byte packet")
            return super().read_string(max_length, static_length)

        def read_float32_array(self, count: int) -> tuple[float, ...]:
            # natnet builds a struct format of `count` letters first: a corrupt count of 2^32 takes
            # ~30 s and ends in MemoryError. Refuse any count the packet cannot hold.
            if not 0 <= count <= (len(self.data) - self.pointer) // 4:
                raise NatNetPacketError(
                    f"{count} floats do not fit the {len(self.data) - self.pointer} bytes left of the packet"
                )
            return super().read_float32_array(count)

    return StrictBuffer


class NatNetHumanSource:
    """The tracked person from a NatNet stream (see the module docstring); a context manager.

    Args:
        config: server, ports, marker mapping.

    Attributes:
        received: frames the client decoded.
        dropped_undecodable: packets the client could not decode.
        dropped_out_of_order: frames not later than the newest delivered one.
        dropped_unmapped: frames without the tracked marker set (or with a wrong marker count).
        dropped_late: frames that arrived later than ``max_lateness_s`` behind the stream's clock.
        dropped_early: frames whose stream time is more than ``max_lateness_s`` ahead of it.
        marker_sets: the newest model definition's marker sets, name -> marker names.
        skeletons: its skeletons, name -> bone names (prefix stripped).
        described: set once a model definition has been read.
        tracking: ``("marker set" | "skeleton", name)`` of the asset the newest model definition
            gave the source to track, or None (nothing in it fits the map).
    """

    def __init__(self, config: NatNetSourceConfig | None = None) -> None:
        self.config = config or NatNetSourceConfig()
        self._natnet = _import_natnet()
        self._buffer_type = _strict_buffer_type(self._natnet)
        self._rotation = up_axis_rotation(self.config.up_axis).astype(np.float32)
        self._client: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._arrived = threading.Condition(self._lock)
        self._queue: deque[HumanObservation] = deque(maxlen=self.config.queue_size)
        self._latest: HumanObservation | None = None
        self._pending: deque[Any] = deque(maxlen=256)
        self._set_name: str | None = None
        self._set_index: np.ndarray | None = None
        self._set_size = 0
        self._skeleton_id: int | None = None
        self._bone_ids: dict[int, int] = {}
        self._bone_parents: list[int] = []
        self._last_time = -math.inf
        self.received = 0
        self.dropped_undecodable = 0
        self.dropped_out_of_order = 0
        self.dropped_unmapped = 0
        self.dropped_late = 0
        self.dropped_early = 0
        c = self.config
        self._lateness = None if c.max_lateness_s is None else LatenessFilter(c.max_lateness_s)
        self.marker_sets: dict[str, tuple[str, ...]] = {}
        self.skeletons: dict[str, tuple[str, ...]] = {}
        self.described = threading.Event()  # set when a model definition has been read
        self.tracking: tuple[str, str] | None = None  # ("marker set" | "skeleton", name) tracked

    # -- life cycle -------------------------------------------------------------------------
    def connect(self) -> NatNetHumanSource:
        """Ping the server, ask for its model definition and start receiving (returns self).

        Raises:
            ConnectionError: when the server does not answer within ``connect_timeout_s``.
        """
        c = self.config
        client = self._natnet.NatNetClient(
            server_ip_address=c.server,
            local_ip_address=c.local,
            multicast_address=c.multicast_group,
            command_port=c.command_port,
            data_port=c.data_port,
            use_multicast=c.multicast,
        )
        client.on_data_description_received_event.handlers.append(self._on_description)
        client.on_data_frame_received_event.handlers.append(self._on_frame)
        try:
            client.connect(timeout=c.connect_timeout_s)
        except TimeoutError as err:
            raise ConnectionError(
                f"no NatNet server answered at {c.server}:{c.command_port} within {c.connect_timeout_s} s"
            ) from err
        self._client = client
        client.request_modeldef()
        self._stop.clear()
        self._thread = threading.Thread(target=self._receive, name="natnet-source", daemon=True)
        self._thread.start()
        logger.info("connected to NatNet server %s (%s)", c.server, client.server_info)
        return self

    def close(self) -> None:
        """Stop receiving and close the client's sockets (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._client is not None:
            self._client.shutdown()
            self._client = None

    def __enter__(self) -> NatNetHumanSource:
        return self.connect()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- HumanSource ------------------------------------------------------------------------
    def poll(self) -> list[HumanObservation]:
        """Observations received since the last call, oldest first."""
        with self._lock:
            out = list(self._queue)
            self._queue.clear()
        return out

    @property
    def finished(self) -> bool:
        """Always False: a live stream has no end (the live loop's idle timeout ends a silent one)."""
        return False

    def wait_for_frames(self, timeout_s: float) -> bool:
        """Block until an observation waits for :meth:`poll` or ``timeout_s`` seconds passed; True if one.

        Lets a consumer thread sleep until a frame is decoded instead of polling (the live loop's
        stream thread).
        """
        with self._arrived:
            return self._arrived.wait_for(lambda: bool(self._queue), timeout_s)

    def latest(self) -> HumanObservation | None:
        """The newest observation, or None before the first."""
        with self._lock:
            return self._latest

    @property
    def protocol_version(self) -> str | None:
        """The server's NatNet version as ``"major.minor..."``, or None before connecting."""
        return None if self._client is None else str(self._client.protocol_version)

    # -- receiving --------------------------------------------------------------------------
    def _sockets(self) -> list[Any]:
        # natnet 0.3.0 keeps its sockets private; reading them lets this thread wait in select().
        names = ("_NatNetClient__data_socket", "_NatNetClient__command_socket")
        return [s for s in (getattr(self._client, n, None) for n in names) if s is not None]

    def _receive(self) -> None:
        sockets = self._sockets()
        keepalive_at = 0.0
        while not self._stop.is_set():
            if not self.config.multicast and time.monotonic() >= keepalive_at:
                keepalive_at = time.monotonic() + KEEPALIVE_PERIOD_S
                try:
                    self._client.send_request(self._client.NAT_KEEPALIVE)
                except OSError as err:
                    logger.debug("keep-alive failed: %s", err)
            try:
                readable = select.select(sockets, [], [], 0.05)[0]
            except (OSError, ValueError):
                return  # sockets closed
            for sock in readable:
                try:
                    data = sock.recv(65536)
                except (BlockingIOError, TimeoutError):
                    continue
                except OSError:
                    if self._stop.is_set():
                        return
                    continue
                try:
                    self._handle(data, time.monotonic())
                except Exception as err:  # noqa: BLE001 - a packet that cannot be decoded must not stop the stream
                    self.dropped_undecodable += 1
                    logger.debug("dropped an undecodable NatNet packet (%d bytes): %r", len(data), err)

    def _handle(self, data: bytes, arrival_s: float) -> None:
        """Decode a packet (arrived at ``arrival_s``, monotonic s) on a strict buffer (raises at its end)."""
        message_id, payload = parse_header(data)
        if message_id not in (NAT_FRAMEOFDATA, NAT_MODELDEF):
            return
        version = self._client.protocol_version
        if message_id == NAT_FRAMEOFDATA and decodable((version.major, version.minor)):
            self._on_frame(decode_frame(data, (version.major, version.minor)), arrival_s)
            return
        buffer = self._buffer_type(data)
        buffer.pointer = 4
        if message_id == NAT_FRAMEOFDATA:
            self._on_frame(self._natnet.DataFrame.read_from_buffer(buffer, version), arrival_s)
        else:
            self._on_description(self._natnet.DataDescriptions.read_from_buffer(buffer, version))

    def _on_description(self, descriptions: Any) -> None:
        sets = {d.name: tuple(d.marker_names) for d in descriptions.marker_sets}
        skeletons = {
            d.name: (
                int(d.id_num),
                [
                    (bone_key(b.name or "", d.name), int(b.id_num), int(b.parent_id))
                    for b in d.rigid_body_descriptions
                ],
            )
            for d in descriptions.skeletons or ()
        }
        self.marker_sets = sets
        self.skeletons = {name: tuple(b for b, _, _ in bones) for name, (_, bones) in skeletons.items()}
        c = self.config
        self.tracking = None
        if c.track != "skeleton" and self._track_marker_set(sets):
            self.tracking = ("marker set", str(self._set_name))
        elif c.track != "marker_set" and self._track_skeleton(skeletons):
            self.tracking = ("skeleton", str(self._set_name))
        else:
            logger.warning(
                "NatNet model has no %s%s holding %s (marker sets: %s; skeletons: %s)",
                {"auto": "marker set or skeleton", "marker_set": "marker set", "skeleton": "skeleton"}[
                    c.track
                ],
                f" {c.marker_set!r}" if c.marker_set else "",
                f"markers {c.markers} or bones {c.bones}"
                if c.track == "auto"
                else (c.bones if c.track == "skeleton" else c.markers),
                sorted(sets),
                {n: list(b) for n, b in self.skeletons.items()},
            )
            self.described.set()
            return
        self.described.set()
        while self._pending:
            self._on_frame(*self._pending.popleft())

    def _track_marker_set(self, sets: dict[str, tuple[str, ...]]) -> bool:
        """Track the configured marker set (or the first holding every marker); False if none."""
        wanted = self.config.markers
        keyed = {n: tuple(bone_key(m, n) for m in markers) for n, markers in sets.items()}
        name = self.config.marker_set
        if name is None:
            name = next((n for n, m in keyed.items() if set(wanted) <= set(m)), None)
        if name is None or name not in keyed or not set(wanted) <= set(keyed[name]):
            return False
        self._set_name, self._skeleton_id = name, None
        self._set_index = np.array([keyed[name].index(m) for m in wanted], dtype=np.int64)
        self._set_size = len(keyed[name])
        logger.info("tracking marker set %r (%d markers)", name, self._set_size)
        return True

    def _track_skeleton(self, skeletons: dict[str, tuple[int, list[tuple[str, int, int]]]]) -> bool:
        """Track the configured skeleton (or the first holding every bone); False if none."""
        wanted = self.config.bones
        name = self.config.marker_set
        if name is None:
            name = next(
                (
                    n
                    for n, (_, b) in skeletons.items()
                    if not missing_bones([k for k, _, _ in b], self.config.joint_bones)
                ),
                None,
            )
        if name is None or name not in skeletons:
            return False
        skeleton_id, bones = skeletons[name]
        keys = [k for k, _, _ in bones]
        if missing_bones(keys, self.config.joint_bones):
            return False
        ids = [i for _, i, _ in bones]
        self._set_name, self._skeleton_id = name, skeleton_id
        self._bone_ids = {bone_id: b for b, bone_id in enumerate(ids)}
        self._bone_parents = [ids.index(p) if p in ids and p != i else -1 for _, i, p in bones]
        self._set_index = np.array([keys.index(w) for w in wanted], dtype=np.int64)
        self._set_size = len(bones)
        logger.info(
            "tracking skeleton %r (%d bones, template %s, %s coordinates)",
            name,
            len(bones),
            template_of(keys) or "custom",
            self.config.skeleton_coordinates,
        )
        return True

    def _skeleton_points(self, frame: FrameData) -> tuple[np.ndarray, np.ndarray] | None:
        """``(B, 3)`` bone positions in the stream's frame and ``(B,)`` missing of the tracked skeleton."""
        assert self._skeleton_id is not None
        skeleton = frame.skeleton(self._skeleton_id)
        if skeleton is None:
            return None
        pos = np.zeros((self._set_size, 3), np.float64)
        rot = np.zeros((self._set_size, 4), np.float64)
        rot[:, 3] = 1.0
        missing = np.ones(self._set_size, bool)
        for k, bone_id in enumerate(skeleton.bone_ids.tolist()):
            b = self._bone_ids.get(bone_id & 0xFFFF)
            if b is None:
                continue
            pos[b], rot[b] = skeleton.positions[k], skeleton.orientations[k]
            missing[b] = not skeleton.valid[k]
        if self.config.skeleton_coordinates == "local":
            pos = local_to_global(pos, rot, self._bone_parents)
        points = pos.astype(np.float32)
        missing |= ~np.isfinite(points).all(axis=1) | (points == 0.0).all(axis=1)
        return points, missing

    def _on_frame(self, frame: FrameData | Any, arrival_s: float | None = None) -> None:
        """Take one decoded frame (ours, or the ``natnet`` package's: its client's callback)."""
        self.received += 1
        arrival_s = time.monotonic() if arrival_s is None else arrival_s
        if not isinstance(frame, FrameData):
            frame = from_natnet(frame)
        if self._set_index is None:
            self._pending.append((frame, arrival_s))
            return
        if self._skeleton_id is None:
            assert self._set_name is not None
            positions = frame.marker_set(self._set_name)
            if positions is None or positions.shape[0] != self._set_size:
                self.dropped_unmapped += 1
                return
            markers = np.asarray(positions, dtype=np.float32)
            missing_markers = ~np.isfinite(markers).all(axis=1) | (markers == 0.0).all(axis=1)
        else:
            points = self._skeleton_points(frame)
            if points is None:
                self.dropped_unmapped += 1
                return
            markers, missing_markers = points
        t = frame.timestamp_s
        if not math.isfinite(t) or t <= self._last_time:
            self.dropped_out_of_order += 1
            return
        timing = "on_time" if self._lateness is None else self._lateness.classify(t, arrival_s)
        if timing != "on_time":
            self.dropped_late += int(timing == "late")
            self.dropped_early += int(timing == "early")
            return
        markers = np.where(missing_markers[:, None], np.float32(0.0), markers) @ self._rotation.T
        joints = markers[self._set_index]
        observation = HumanObservation(
            time_s=t,
            frame=frame.frame_number,
            joints=joints.astype(np.float32),
            missing=missing_markers[self._set_index],
            markers=markers.astype(np.float32),
        )
        self._last_time = t
        with self._lock:
            self._queue.append(observation)
            self._latest = observation
            self._arrived.notify_all()
