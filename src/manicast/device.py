"""The compute device: one spelling, one parser, one resolver for training, the planner and the CLI.

A device is named ``"auto"`` (the first CUDA device when this machine has one, else the CPU),
``"cpu"``, ``"cuda"`` (the current CUDA device) or ``"cuda:N"``. :class:`DeviceSpec` is that name
parsed and checked; :meth:`DeviceSpec.resolve` turns it into a :class:`torch.device` on this machine.
Parsing needs no torch (configs check their device when they are built); resolving imports it.
:func:`upload` and :func:`download` move several arrays between host and device in one transfer
each (the MPC step on a GPU: one upload of the state and scene, one download of the command).

Example::

    spec = DeviceSpec.parse("cuda:1")      # DeviceSpec(kind='cuda', index=1)
    device = resolve_device("auto")        # torch.device('cpu') on a machine without CUDA
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

import numpy as np

if TYPE_CHECKING:
    import torch

#: The device kinds a name may start with.
DEVICE_KINDS: Final[tuple[str, ...]] = ("auto", "cpu", "cuda")
#: What a device name may look like, for messages.
DEVICE_HELP: Final[str] = "auto, cpu, cuda or cuda:N"


def _prefix(field: str | None) -> str:
    return f"{field}: " if field else ""


class DeviceError(ValueError):
    """A device name that cannot be parsed, or a device this machine does not have."""


@dataclass(frozen=True)
class DeviceSpec:
    """A parsed device name.

    Attributes:
        kind: ``"auto"``, ``"cpu"`` or ``"cuda"``.
        index: the CUDA device's index for ``"cuda:N"``; None otherwise.
    """

    kind: str = "auto"
    index: int | None = None

    def __post_init__(self) -> None:
        if self.kind not in DEVICE_KINDS:
            raise DeviceError(f"device kind must be one of {DEVICE_KINDS} (got {self.kind!r})")
        if self.index is not None and (self.kind != "cuda" or self.index < 0):
            raise DeviceError(f"device index {self.index!r} needs kind 'cuda' and index >= 0 (got {self})")

    @classmethod
    def parse(cls, value: str | DeviceSpec | torch.device | None, field: str | None = "device") -> DeviceSpec:
        """Parse a device name; None means ``"auto"``.

        Args:
            value: ``"auto"``, ``"cpu"``, ``"cuda"``, ``"cuda:N"`` (case and surrounding spaces
                ignored), a :class:`DeviceSpec`, a :class:`torch.device` or None.
            field: the option or config field the value came from, for the message (None: none).

        Raises:
            DeviceError: any other value, named with ``field``.
        """
        if value is None:
            return cls()
        if isinstance(value, DeviceSpec):
            return value
        text = str(value).strip().lower()
        kind, sep, index = text.partition(":")
        if kind in ("auto", "cpu") and not sep:
            return cls(kind)
        if kind == "cuda" and not sep:
            return cls("cuda")
        if kind == "cuda" and index.isdigit():
            return cls("cuda", int(index))
        raise DeviceError(f"{_prefix(field)}expected {DEVICE_HELP} (got {value!r})")

    def __str__(self) -> str:
        return self.kind if self.index is None else f"{self.kind}:{self.index}"

    def check_available(self, field: str | None = "device") -> DeviceSpec:
        """Check that this machine has the device (``auto`` and ``cpu`` always exist); returns self.

        Raises:
            DeviceError: a CUDA device was named and torch sees none, or fewer than ``index + 1``.
        """
        if self.kind != "cuda":
            return self
        import torch

        if not torch.cuda.is_available():
            raise DeviceError(
                f"{_prefix(field)}{str(self)!r}: no CUDA device is available here "
                f"(torch {torch.__version__}); use cpu or auto"
            )
        count = torch.cuda.device_count()
        if self.index is not None and self.index >= count:
            raise DeviceError(
                f"{_prefix(field)}{str(self)!r}: this machine has {count} CUDA device(s) (cuda:0..)"
            )
        return self

    def resolve(self) -> torch.device:
        """The :class:`torch.device` on this machine: ``auto`` is CUDA when torch sees a GPU, else CPU."""
        import torch

        if self.kind == "auto":
            return torch.device("cuda" if torch.cuda.is_available() else "cpu")
        return torch.device(str(self))

    @property
    def uses_cuda(self) -> bool:
        """True when :meth:`resolve` gives a CUDA device on this machine."""
        return self.resolve().type == "cuda"


def parse_device(value: str | DeviceSpec | torch.device | None, field: str | None = "device") -> DeviceSpec:
    """:meth:`DeviceSpec.parse` (a function, for ``type=`` and config checks)."""
    return DeviceSpec.parse(value, field)


def resolve_device(
    value: str | DeviceSpec | torch.device | None, field: str | None = "device"
) -> torch.device:
    """The :class:`torch.device` of a device name (None and ``"auto"``: the GPU when there is one).

    A :class:`torch.device` is returned as it is.

    Raises:
        DeviceError: a name :meth:`DeviceSpec.parse` refuses.
    """
    import torch

    if isinstance(value, torch.device):
        return value
    return DeviceSpec.parse(value, field).resolve()


def upload(
    parts: Sequence[np.ndarray | Sequence[float]], device: torch.device, dtype: torch.dtype
) -> list[torch.Tensor]:
    """Move several host arrays to ``device`` in one copy; returns one tensor per part.

    The parts are packed into one (pinned, when ``device`` is CUDA) host buffer, copied with a
    single host-to-device transfer, and returned as views of the device buffer with the parts'
    shapes. On the CPU the views share the packed buffer (no transfer at all).

    Args:
        parts: arrays (any shape, converted to ``dtype``).
        device: the target device.
        dtype: float dtype of every part.
    """
    import torch

    arrays = [np.asarray(p) for p in parts]
    sizes = [a.size for a in arrays]
    host = torch.empty(sum(sizes), dtype=dtype, pin_memory=device.type == "cuda")
    view = host.numpy()
    offset = 0
    for a, n in zip(arrays, sizes, strict=True):
        view[offset : offset + n] = a.reshape(-1)
        offset += n
    flat = host.to(device, non_blocking=True)
    out, offset = [], 0
    for a, n in zip(arrays, sizes, strict=True):
        out.append(flat[offset : offset + n].view(a.shape))
        offset += n
    return out


def download(parts: Sequence[torch.Tensor]) -> list[np.ndarray]:
    """Move several tensors (one device) to host NumPy arrays in one copy, float64, shapes kept.

    The tensors are concatenated on their device (flattened, in the dtype of the first) and copied
    with a single device-to-host transfer; nothing else synchronises.
    """
    import torch

    flat = torch.cat([p.reshape(-1).to(parts[0].dtype) for p in parts]).cpu().numpy().astype(np.float64)
    out, offset = [], 0
    for p in parts:
        n = p.numel()
        out.append(flat[offset : offset + n].reshape(tuple(p.shape)))
        offset += n
    return out
