"""NatNet packet encoding (OptiTrack Motive's streaming protocol, versions 3.x and 4.x).

Every NatNet message is ``uint16 message id, uint16 payload bytes, payload``, little-endian, over
UDP. The server answers on its command port (1510 by default): a client's ``NAT_CONNECT`` ("Ping")
with ``NAT_SERVERINFO``, ``NAT_REQUEST_MODELDEF`` with ``NAT_MODELDEF``, a text ``NAT_REQUEST``
with ``NAT_RESPONSE``, and sends ``NAT_FRAMEOFDATA`` packets at the capture rate (to the unicast
client's command socket, or to the multicast group on the data port, 1511).

What is encoded here, in the order and layout of the NatNet SDK's own Python sample client
(``NatNetClient.py``: ``__unpack_mocap_data`` and the functions it calls, SDK 4.0 for 3.x/4.0 and
SDK 4.1 for 4.1; the tests decode these packets with the vendored SDK 4.0 sample):

* a frame: prefix (frame number), one **marker set** per tracked person (its name, then its
  markers in the order of the model description; an occluded marker is ``(0, 0, 0)``, as Motive
  streams it and as CoMaD recorded it), **unlabeled markers** (positions), **rigid bodies** (id,
  position, orientation quaternion ``(qx, qy, qz, qw)``, mean marker error, ``params`` bit 0 =
  tracking valid), **skeletons** (id, then its bones as rigid bodies, bone ids ``skeleton << 16 |
  bone`` as Motive sends them), from 4.1 on **assets** (id, rigid bodies, markers), the **labeled
  markers** of every set (id ``model << 16 | marker``, size, the occluded flag in ``params`` bit 0,
  residual) and any extra ones, **force plates** and **devices** (id, then per channel a float32
  array), and the suffix (timecode, the timestamp in seconds as float64, the three
  high-resolution stamps, from 4.1 on the precision timestamp, then ``params``). From 4.1 on,
  every list count is followed by its size in bytes. Lists not given are sent empty (count 0).
* a model definition: one marker-set description per person (its name and marker names), then
  any skeleton descriptions (name, id, bones as rigid-body descriptions: name, id, parent id,
  offset from the parent, no markers).

Positions are float32 metres. :func:`parse_header` and :func:`parse_request` read what a client
sends; malformed input raises :class:`NatNetPacketError`.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_REQUEST = 2
NAT_RESPONSE = 3
NAT_REQUEST_MODELDEF = 4
NAT_MODELDEF = 5
NAT_REQUEST_FRAMEOFDATA = 6
NAT_FRAMEOFDATA = 7
NAT_MESSAGESTRING = 8
NAT_DISCONNECT = 9
NAT_KEEPALIVE = 10
NAT_UNRECOGNIZED_REQUEST = 100

#: Data-description type of a marker set in a model definition.
DESCRIPTION_MARKER_SET = 0
#: Data-description type of a rigid body.
DESCRIPTION_RIGID_BODY = 1
#: Data-description type of a skeleton.
DESCRIPTION_SKELETON = 2
#: Protocol versions this encoder writes.
SUPPORTED_VERSIONS: tuple[tuple[int, int], ...] = ((3, 0), (3, 1), (4, 0), (4, 1))
#: Largest UDP payload a NatNet packet may use here (the header's size field is 16 bits).
MAX_PAYLOAD = 0xFFFF

_HEADER = struct.Struct("<HH")


class NatNetPacketError(ValueError):
    """A packet that cannot be encoded or parsed (names the field and value)."""


@dataclass(frozen=True)
class MarkerSetFrame:
    """One marker set of a frame.

    Attributes:
        name: the marker set's name (a person's name here).
        positions: ``(M, 3)`` float32 positions in metres, in the description's marker order.
        occluded: ``(M,)`` bool, True where the marker was not seen (sent as ``(0, 0, 0)``).
    """

    name: str
    positions: np.ndarray
    occluded: np.ndarray


@dataclass(frozen=True)
class RigidBodyFrame:
    """One rigid body (or skeleton bone) of a frame.

    Attributes:
        id: the body's id (a bone's: ``skeleton id << 16 | bone id``).
        position: ``(3,)`` metres.
        orientation: ``(4,)`` unit quaternion ``(qx, qy, qz, qw)``, scalar last.
        error: mean marker error, metres.
        tracking_valid: ``params`` bit 0.
    """

    id: int
    position: Sequence[float]
    orientation: Sequence[float]
    error: float = 0.0
    tracking_valid: bool = True


@dataclass(frozen=True)
class SkeletonFrame:
    """One skeleton of a frame: its id and bones (rigid bodies, in the description's order)."""

    id: int
    bones: Sequence[RigidBodyFrame]


@dataclass(frozen=True)
class LabeledMarkerFrame:
    """One labeled (or asset) marker: id, ``(3,)`` position in metres, size (m), params, residual (m)."""

    id: int
    position: Sequence[float]
    size: float = 0.014
    params: int = 0
    residual: float = 0.0


@dataclass(frozen=True)
class AssetFrame:
    """One asset of a 4.1+ frame: its id, rigid bodies and markers."""

    id: int
    rigid_bodies: Sequence[RigidBodyFrame] = ()
    markers: Sequence[LabeledMarkerFrame] = ()


@dataclass(frozen=True)
class AnalogFrame:
    """One force plate or device of a frame: its id and, per channel, the float32 samples of this frame."""

    id: int
    channels: Sequence[Sequence[float]]


@dataclass(frozen=True)
class BoneDescription:
    """A skeleton bone in a model definition: name, id, parent bone id (0: none), ``(3,)`` offset (m)."""

    name: str
    id: int
    parent_id: int
    offset: Sequence[float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class SkeletonDescription:
    """A skeleton in a model definition: its name, id and bones."""

    name: str
    id: int
    bones: Sequence[BoneDescription]


def _check_version(version: tuple[int, int]) -> tuple[int, int]:
    version = (int(version[0]), int(version[1]))
    if version not in SUPPORTED_VERSIONS:
        raise NatNetPacketError(f"NatNet version {version} is not supported (one of {SUPPORTED_VERSIONS})")
    return version


def _cstring(text: str) -> bytes:
    data = text.encode("utf-8")
    if b"\0" in data:
        raise NatNetPacketError(f"a NatNet name cannot hold a NUL byte (got {text!r})")
    return data + b"\0"


def message(message_id: int, payload: bytes) -> bytes:
    """A whole NatNet message: the 4-byte header then ``payload``."""
    if len(payload) > MAX_PAYLOAD:
        raise NatNetPacketError(f"payload of {len(payload)} bytes exceeds the NatNet limit of {MAX_PAYLOAD}")
    return _HEADER.pack(message_id, len(payload)) + payload


def parse_header(data: bytes) -> tuple[int, bytes]:
    """``(message id, payload)`` of a received message.

    Raises:
        NatNetPacketError: when it is shorter than its header or its size field disagrees.
    """
    if len(data) < _HEADER.size:
        raise NatNetPacketError(f"packet of {len(data)} bytes is shorter than the 4-byte header")
    message_id, size = _HEADER.unpack_from(data)
    payload = bytes(data[_HEADER.size :])
    if size != len(payload):
        raise NatNetPacketError(f"header says {size} payload bytes, packet has {len(payload)}")
    return message_id, payload


def parse_request(data: bytes) -> tuple[int, str]:
    """``(message id, text)`` of a client request (the text is ``""`` when there is none).

    Requests are read as Motive reads them, which accepts two framings besides the exact one:

    * the NatNet SDK samples (the Python ``NatNetClient.py`` of SDK 4.0 and 4.1, like the C++
      ones) end *every* request with a NUL byte: ``NAT_KEEPALIVE``, ``NAT_REQUEST_MODELDEF`` and
      ``NAT_REQUEST_FRAMEOFDATA`` go out as a header saying 0 payload bytes followed by one
      NUL byte; so NUL bytes past the header's size are accepted as padding;
    * the Python sample sizes a text ``NAT_REQUEST`` as ``len(text) + 1`` *characters*: for a
      non-ASCII text the size is shorter than its UTF-8 bytes. A request whose payload is one
      NUL-terminated UTF-8 text of that many characters (+1) is accepted too.

    Raises:
        NatNetPacketError: for a packet shorter than its header, a payload shorter than the
            header's size (truncated), bytes past the size that are neither NUL padding nor the
            rest of the request's text, or a text that is not UTF-8.
    """
    if len(data) < _HEADER.size:
        raise NatNetPacketError(f"packet of {len(data)} bytes is shorter than the 4-byte header")
    message_id, size = _HEADER.unpack_from(data)
    payload = bytes(data[_HEADER.size :])
    if size > len(payload):
        raise NatNetPacketError(f"header says {size} payload bytes, packet has {len(payload)} (truncated)")
    extra = payload[size:]
    if extra.strip(b"\0"):
        head, nul, _ = payload.partition(b"\0")
        try:
            chars = len(head.decode("utf-8"))
        except UnicodeDecodeError:
            chars = -1
        if not (nul and chars + 1 == size and not payload[len(head) + 1 :].strip(b"\0")):
            raise NatNetPacketError(
                f"header says {size} payload bytes, packet has {len(payload)} "
                f"(and the {len(extra)} bytes past the size are not NUL padding)"
            )
    try:
        text = payload.split(b"\0", 1)[0].decode("utf-8")
    except UnicodeDecodeError as err:
        raise NatNetPacketError(f"request text is not UTF-8 ({err})") from err
    return message_id, text


def server_info(
    application: str,
    version: tuple[int, int],
    server_version: tuple[int, int, int, int] = (3, 1, 0, 0),
    *,
    clock_hz: int = 1_000_000_000,
    data_port: int = 1511,
    multicast: bool = False,
    multicast_group: str = "239.255.42.99",
) -> bytes:
    """The ``NAT_SERVERINFO`` answer to a ping.

    Args:
        application: server name (at most 255 bytes of UTF-8).
        version: NatNet protocol version ``(major, minor)``.
        server_version: the application's own version.
        clock_hz: frequency in Hz of the high-resolution stamps of the frame suffix.
        data_port: the data (multicast) port.
        multicast: whether frames go to ``multicast_group``.
        multicast_group: the multicast group's IPv4 address.
    """
    major, minor = _check_version(version)
    name = application.encode("utf-8")[:255]
    payload = name + b"\0" * (256 - len(name))
    payload += bytes(server_version) + bytes((major, minor, 0, 0))
    payload += struct.pack("<QH?", clock_hz, data_port, multicast)
    payload += bytes(int(part) for part in multicast_group.split("."))
    return message(NAT_SERVERINFO, payload)


def response(text: str) -> bytes:
    """A ``NAT_RESPONSE`` carrying ``text``."""
    return message(NAT_RESPONSE, _cstring(text))


def unrecognized() -> bytes:
    """The ``NAT_UNRECOGNIZED_REQUEST`` answer."""
    return message(NAT_UNRECOGNIZED_REQUEST, b"")


def _rigid_body_description(bone: BoneDescription, version: tuple[int, int]) -> bytes:
    body = _cstring(bone.name) + struct.pack("<Ii3f", bone.id, bone.parent_id, *bone.offset)
    return body + struct.pack("<I", 0)  # no markers (3.0+: their offsets, labels and, 4.0+, names)


def model_definition(
    marker_sets: Sequence[tuple[str, Sequence[str]]],
    version: tuple[int, int],
    skeletons: Sequence[SkeletonDescription] = (),
) -> bytes:
    """The ``NAT_MODELDEF`` message: a marker-set description per ``(name, marker names)``, then skeletons."""
    major, minor = _check_version(version)
    descriptions: list[tuple[int, bytes]] = []
    for name, markers in marker_sets:
        body = _cstring(name) + struct.pack("<I", len(markers)) + b"".join(_cstring(m) for m in markers)
        descriptions.append((DESCRIPTION_MARKER_SET, body))
    for skeleton in skeletons:
        body = _cstring(skeleton.name) + struct.pack("<II", skeleton.id, len(skeleton.bones))
        body += b"".join(_rigid_body_description(b, version) for b in skeleton.bones)
        descriptions.append((DESCRIPTION_SKELETON, body))
    payload = struct.pack("<I", len(descriptions))
    for kind, body in descriptions:
        payload += struct.pack("<I", kind)
        if (major, minor) >= (4, 1):
            payload += struct.pack("<I", len(body))
        payload += body
    return message(NAT_MODELDEF, payload)


def _rigid_body(body: RigidBodyFrame) -> bytes:
    return struct.pack(
        "<I3f4ffh", body.id, *body.position, *body.orientation, body.error, 0x01 if body.tracking_valid else 0
    )


def _labeled_marker(marker: LabeledMarkerFrame) -> bytes:
    return struct.pack("<I3ffhf", marker.id, *marker.position, marker.size, marker.params, marker.residual)


def _analog(item: AnalogFrame) -> bytes:
    out = struct.pack("<II", item.id, len(item.channels))
    for channel in item.channels:
        out += struct.pack("<I", len(channel)) + np.asarray(channel, dtype="<f4").tobytes()
    return out


def _asset(asset: AssetFrame) -> bytes:
    out = struct.pack("<II", asset.id, len(asset.rigid_bodies))
    out += b"".join(map(_rigid_body, asset.rigid_bodies))
    return out + struct.pack("<I", len(asset.markers)) + b"".join(map(_labeled_marker, asset.markers))


def _block(count: int, body: bytes, sized: bool) -> bytes:
    return struct.pack("<II", count, len(body)) + body if sized else struct.pack("<I", count) + body


def frame_of_data(
    frame_number: int,
    timestamp_s: float,
    marker_sets: Sequence[MarkerSetFrame],
    version: tuple[int, int],
    *,
    stamp_ticks: int = 0,
    unlabeled: np.ndarray | None = None,
    rigid_bodies: Sequence[RigidBodyFrame] = (),
    skeletons: Sequence[SkeletonFrame] = (),
    assets: Sequence[AssetFrame] = (),
    labeled_markers: Sequence[LabeledMarkerFrame] = (),
    force_plates: Sequence[AnalogFrame] = (),
    devices: Sequence[AnalogFrame] = (),
) -> bytes:
    """The ``NAT_FRAMEOFDATA`` message of one frame (layout in the module docstring).

    Args:
        frame_number: the frame's number (uint32).
        timestamp_s: the frame's stream time in seconds (finite, >= 0).
        marker_sets: the marker sets, in the order of the model definition.
        version: NatNet protocol version ``(major, minor)``.
        stamp_ticks: the high-resolution camera stamp (ticks of the server info's clock).
        unlabeled: ``(U, 3)`` unlabeled marker positions (metres), or None for none.
        rigid_bodies: the frame's rigid bodies.
        skeletons: the frame's skeletons.
        assets: the frame's assets (4.1+ only; an error before).
        labeled_markers: labeled markers sent after those of the marker sets.
        force_plates: the frame's force plates.
        devices: the frame's devices.

    Raises:
        NatNetPacketError: for a bad frame number, timestamp or marker array, or a packet too big.
    """
    major, minor = _check_version(version)
    sized = (major, minor) >= (4, 1)
    if not 0 <= frame_number < 2**32:
        raise NatNetPacketError(f"frame_number must fit a uint32 (got {frame_number})")
    if not (np.isfinite(timestamp_s) and timestamp_s >= 0):
        raise NatNetPacketError(f"timestamp_s must be finite and >= 0 (got {timestamp_s!r})")
    if assets and not sized:
        raise NatNetPacketError(f"assets are sent from NatNet 4.1 on (version {major}.{minor})")
    sets = b""
    labeled = b""
    n_labeled = 0
    for model, ms in enumerate(marker_sets, start=1):
        pos = np.asarray(ms.positions, dtype="<f4")
        occluded = np.asarray(ms.occluded, dtype=bool)
        if pos.ndim != 2 or pos.shape[1] != 3 or occluded.shape != pos.shape[:1]:
            raise NatNetPacketError(
                f"marker set {ms.name!r}: positions must be (M, 3) and occluded (M,) "
                f"(got {pos.shape}, {occluded.shape})"
            )
        pos = np.where(occluded[:, None], np.float32(0.0), pos).astype("<f4")
        sets += _cstring(ms.name) + struct.pack("<I", pos.shape[0]) + pos.tobytes()
        for m in range(pos.shape[0]):
            params = 0x01 if occluded[m] else 0x04  # occluded, or solved by the model
            labeled += struct.pack("<I3ffH", (model << 16) | (m + 1), *pos[m], 0.014, params)
            if major >= 3:
                labeled += struct.pack("<f", 0.0)
            n_labeled += 1
    labeled += b"".join(map(_labeled_marker, labeled_markers))
    loose = np.asarray(np.zeros((0, 3)) if unlabeled is None else unlabeled, dtype="<f4").reshape(-1, 3)
    bones = b"".join(
        struct.pack("<II", sk.id, len(sk.bones)) + b"".join(map(_rigid_body, sk.bones)) for sk in skeletons
    )
    payload = struct.pack("<I", frame_number)
    payload += _block(len(marker_sets), sets, sized)
    payload += _block(loose.shape[0], loose.tobytes(), sized)  # unlabeled markers
    payload += _block(len(rigid_bodies), b"".join(map(_rigid_body, rigid_bodies)), sized)
    payload += _block(len(skeletons), bones, sized)
    if sized:
        payload += _block(len(assets), b"".join(map(_asset, assets)), sized)
    payload += _block(n_labeled + len(labeled_markers), labeled, sized)
    payload += _block(len(force_plates), b"".join(map(_analog, force_plates)), sized)
    payload += _block(len(devices), b"".join(map(_analog, devices)), sized)
    payload += struct.pack("<IId", 0, 0, float(timestamp_s))
    if major >= 3:
        payload += struct.pack("<QQQ", stamp_ticks, stamp_ticks, stamp_ticks)
    if sized:
        seconds = int(timestamp_s)
        payload += struct.pack("<II", seconds, int((timestamp_s - seconds) * 2**32) & 0xFFFFFFFF)
    payload += struct.pack("<H", 0)
    return message(NAT_FRAMEOFDATA, payload)
