"""A fast decoder of NatNet ``NAT_FRAMEOFDATA`` packets (protocol 3.0-4.x): the parts a live run reads.

The ``natnet`` package decodes a frame in pure Python, one value at a time: measured on the
2-core AMD EPYC here, about 0.5-1 ms for a CoMaD stream frame (two 25-marker sets and their 50
labeled markers), all of it holding Python's GIL, 120 times a second. Beside the planner's thread
that is what made the live MPC step slower than the same step alone (the sizing probe at 500 x
30: p50 8.5 -> 10.3 ms, p99 11-12 -> 19.5-20.9 ms with a thread decoding the stream's packets at
120 Hz; docs/live.md). This decoder reads the same packet with :mod:`struct` and
:func:`numpy.frombuffer` views: the frame number, every marker set (name, ``(M, 3)``
positions), every skeleton's bones (ids, positions, orientations, tracking-valid flags) and
the suffix's timestamp; the lists in between (unlabeled markers, rigid bodies, assets, labeled
markers, force plates, devices) are skipped: by their fixed element sizes, or walked where
elements vary (assets, force plates, devices; usually empty), and from 4.1 on each list's size
field must be exactly what its elements take (a corrupt count is an undecodable packet, as it is
for natnet).

Layout: :mod:`manicast.runtime.natnet_packets` (the encoder, after the NatNet SDK's sample
client). The ``natnet`` package stays the reference: the tests decode the same packets with both
and compare every field; servers older than 3.0 (rigid bodies with inline markers) are left to
it (:func:`decodable`).

Strict like the source's buffer: a count or size that does not fit the packet, a string without
its terminator or a packet that ends early raises :class:`~manicast.runtime.natnet_packets.
NatNetPacketError`; nothing is read past the end.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from manicast.runtime.natnet_packets import NAT_FRAMEOFDATA, NatNetPacketError

#: One rigid body (or skeleton bone) of a 3.0+ frame: id, position, orientation, mean error, params.
BODY_DTYPE = np.dtype(
    [("id", "<u4"), ("pos", "<f4", (3,)), ("rot", "<f4", (4,)), ("error", "<f4"), ("params", "<u2")]
)
#: Bytes of one labeled marker of a 3.0+ frame: id, position, size, params, residual.
LABELED_MARKER_BYTES = 4 + 12 + 4 + 2 + 4
#: The oldest protocol version this decoder reads (older rigid bodies carry their markers inline).
MIN_VERSION = (3, 0)

_U32 = struct.Struct("<I")
_U32X2 = struct.Struct("<II")
_SUFFIX_TIME = struct.Struct("<IId")


@dataclass(frozen=True)
class SkeletonData:
    """One skeleton of a frame.

    Attributes:
        id: the skeleton's id.
        bone_ids: ``(B,)`` int64 bone ids as sent (``skeleton id << 16 | bone id``).
        positions: ``(B, 3)`` float32 bone positions, metres (the stream's coordinates).
        orientations: ``(B, 4)`` float32 quaternions ``(qx, qy, qz, qw)``.
        valid: ``(B,)`` bool, the ``params`` tracking-valid bit.
    """

    id: int
    bone_ids: np.ndarray
    positions: np.ndarray
    orientations: np.ndarray
    valid: np.ndarray


@dataclass(frozen=True)
class FrameData:
    """What a live run reads of one frame.

    Attributes:
        frame_number: the prefix's frame number.
        timestamp_s: the suffix's timestamp, seconds.
        marker_sets: ``(name, (M, 3) float32 positions in metres)`` per marker set, in packet order.
        skeletons: the skeletons, in packet order.
    """

    frame_number: int
    timestamp_s: float
    marker_sets: tuple[tuple[str, np.ndarray], ...]
    skeletons: tuple[SkeletonData, ...]

    def marker_set(self, name: str) -> np.ndarray | None:
        """``(M, 3)`` positions of the marker set ``name``, or None when the frame has none."""
        return next((pos for n, pos in self.marker_sets if n == name), None)

    def skeleton(self, skeleton_id: int) -> SkeletonData | None:
        """The skeleton ``skeleton_id``, or None when the frame has none."""
        return next((s for s in self.skeletons if s.id == skeleton_id), None)


def decodable(version: tuple[int, int]) -> bool:
    """Whether :func:`decode_frame` reads this protocol version (3.0 and later)."""
    return tuple(version[:2]) >= MIN_VERSION


class _Reader:
    """A cursor over a packet that never reads past its end."""

    __slots__ = ("data", "pos")

    def __init__(self, data: bytes, pos: int) -> None:
        self.data, self.pos = data, pos

    def need(self, size: int, what: str) -> int:
        start = self.pos
        if size < 0 or start + size > len(self.data):
            raise NatNetPacketError(
                f"{what}: {size} bytes at offset {start} do not fit the {len(self.data)}-byte packet"
            )
        self.pos = start + size
        return start

    def u32(self, what: str) -> int:
        return int(_U32.unpack_from(self.data, self.need(4, what))[0])

    def count(self, what: str, sized: bool) -> tuple[int, int]:
        """A list's count and (4.1+) its size in bytes (-1 before 4.1)."""
        if not sized:
            return self.u32(what), -1
        count, size = _U32X2.unpack_from(self.data, self.need(8, what))
        if size > len(self.data) - self.pos:
            raise NatNetPacketError(
                f"{what}: size {size} bytes exceeds the {len(self.data) - self.pos} bytes left of the packet"
            )
        return int(count), int(size)

    def cstring(self, what: str) -> str:
        end = self.data.find(b"\0", self.pos)
        if end < 0:
            raise NatNetPacketError(f"{what}: string at offset {self.pos} has no terminator")
        text = self.data[self.pos : end].decode("utf-8", errors="replace")
        self.pos = end + 1
        return text

    def array(self, dtype: np.dtype, count: int, what: str) -> np.ndarray:
        if count < 0 or count > (len(self.data) - self.pos) // max(dtype.itemsize, 1):
            raise NatNetPacketError(
                f"{what}: {count} items of {dtype.itemsize} bytes do not fit the "
                f"{len(self.data) - self.pos} bytes left of the packet"
            )
        start = self.need(count * dtype.itemsize, what)
        return np.frombuffer(self.data, dtype=dtype, count=count, offset=start)

    def skip_block(self, count: int, size: int, item_bytes: int, what: str) -> None:
        """Skip ``count`` items of ``item_bytes`` each; a 4.1+ ``size`` must be exactly theirs."""
        if count > (len(self.data) - self.pos) // item_bytes:
            raise NatNetPacketError(f"{what}: {count} items of {item_bytes} bytes do not fit the packet")
        if size >= 0 and size != count * item_bytes:
            raise NatNetPacketError(f"{what}: size {size} bytes is not {count} items of {item_bytes} bytes")
        self.need(count * item_bytes, what)

    def skip_walked(self, count: int, size: int, walk: Callable[[_Reader, str], None], what: str) -> None:
        """Skip ``count`` variable-size items, each read by ``walk``; a 4.1+ ``size`` must be theirs."""
        start = self.pos
        for _ in range(count):
            walk(self, what)
        if size >= 0 and self.pos - start != size:
            raise NatNetPacketError(
                f"{what}: size {size} bytes, but its {count} items take {self.pos - start}"
            )


def _walk_analog(r: _Reader, what: str) -> None:
    """One force plate or device: id, channel count, per channel a counted float32 array."""
    r.need(4, what)
    for _ in range(r.u32(what)):
        r.array(np.dtype("<f4"), r.u32(what), what)


def _walk_asset(r: _Reader, what: str) -> None:
    """One 4.1+ asset: id, rigid bodies, markers."""
    r.need(4, what)
    r.array(BODY_DTYPE, r.u32(what), what)
    count = r.u32(what)
    r.skip_block(count, -1, LABELED_MARKER_BYTES, what)


def decode_frame(data: bytes, version: tuple[int, int]) -> FrameData:
    """Decode one whole ``NAT_FRAMEOFDATA`` message (header included) of protocol ``version``.

    Args:
        data: the UDP datagram: ``uint16 id, uint16 size, payload``.
        version: the server's NatNet protocol version ``(major, minor)``, at least 3.0.

    Returns:
        The frame's number, timestamp, marker sets and skeletons (arrays are read-only views of
        ``data``).

    Raises:
        NatNetPacketError: for another message, a size disagreeing with the header, a version
            before 3.0, or a packet that ends early or holds a count or size that cannot fit.
    """
    if not decodable(version):
        raise NatNetPacketError(f"decode_frame reads NatNet 3.0 and later (got {version[0]}.{version[1]})")
    if len(data) < 4:
        raise NatNetPacketError(f"packet of {len(data)} bytes is shorter than the 4-byte header")
    message_id, size = struct.unpack_from("<HH", data)
    if message_id != NAT_FRAMEOFDATA:
        raise NatNetPacketError(f"message id {message_id} is not a frame of data ({NAT_FRAMEOFDATA})")
    if size != len(data) - 4:
        raise NatNetPacketError(f"header says {size} payload bytes, packet has {len(data) - 4}")
    sized = tuple(version[:2]) >= (4, 1)
    r = _Reader(bytes(data), 4)
    frame_number = r.u32("frame number")
    count, _ = r.count("marker sets", sized)
    marker_sets = []
    for _ in range(count):
        name = r.cstring("marker set name")
        markers = r.u32(f"marker set {name!r} count")
        positions = r.array(np.dtype("<f4"), 3 * markers, f"marker set {name!r}").reshape(markers, 3)
        marker_sets.append((name, positions))
    count, size = r.count("unlabeled markers", sized)
    r.skip_block(count, size, 12, "unlabeled markers")
    count, size = r.count("rigid bodies", sized)
    r.skip_block(count, size, BODY_DTYPE.itemsize, "rigid bodies")
    count, _ = r.count("skeletons", sized)
    skeletons = []
    for _ in range(count):
        skeleton_id = r.u32("skeleton id")
        bones = r.array(BODY_DTYPE, r.u32(f"skeleton {skeleton_id} bone count"), f"skeleton {skeleton_id}")
        skeletons.append(
            SkeletonData(
                skeleton_id,
                bones["id"].astype(np.int64),
                bones["pos"],
                bones["rot"],
                (bones["params"] & 0x01) != 0,
            )
        )
    if sized:
        count, size = r.count("assets", sized)
        r.skip_walked(count, size, _walk_asset, "assets")
    count, size = r.count("labeled markers", sized)
    r.skip_block(count, size, LABELED_MARKER_BYTES, "labeled markers")
    count, size = r.count("force plates", sized)
    r.skip_walked(count, size, _walk_analog, "force plates")
    count, size = r.count("devices", sized)
    r.skip_walked(count, size, _walk_analog, "devices")
    _, _, timestamp = _SUFFIX_TIME.unpack_from(r.data, r.need(_SUFFIX_TIME.size, "frame suffix"))
    # The rest of the suffix: three high-resolution stamps, (4.1+) the precision timestamp, params.
    r.need(24 + (8 if sized else 0) + 2, "frame suffix")
    return FrameData(frame_number, float(timestamp), tuple(marker_sets), tuple(skeletons))


def from_natnet(frame: Any) -> FrameData:
    """The same :class:`FrameData` from a frame decoded by the ``natnet`` package (any version)."""
    marker_sets = tuple(
        (str(m.model_name), np.asarray(m.marker_pos_list, dtype=np.float32).reshape(-1, 3))
        for m in frame.marker_sets or ()
    )
    skeletons = []
    for s in frame.skeletons or ():
        bodies = s.rigid_bodies
        skeletons.append(
            SkeletonData(
                int(s.id_num),
                np.array([b.id_num for b in bodies], dtype=np.int64),
                np.asarray([b.pos for b in bodies], dtype=np.float32).reshape(-1, 3),
                np.asarray([b.rot for b in bodies], dtype=np.float32).reshape(-1, 4),
                np.array([b.tracking_valid is not False for b in bodies], dtype=bool),
            )
        )
    return FrameData(
        int(frame.prefix.frame_number), float(frame.suffix.timestamp), marker_sets, tuple(skeletons)
    )
