"""The compute device: one spelling, one parser, one resolver for training, the planner and the CLI.

A device is named ``"auto"`` (the first CUDA device when this machine has one, else the CPU),
``"cpu"``, ``"cuda"`` (the current CUDA device) or ``"cuda:N"``. :class:`DeviceSpec` is that name
parsed and checked; :meth:`DeviceSpec.resolve` turns it into a :class:`torch.device` on this machine.
Parsing needs no torch (configs check their device when they are built); resolving imports it.

Example::

    spec = DeviceSpec.parse("cuda:1")      # DeviceSpec(kind='cuda', index=1)
    device = resolve_device("auto")        # torch.device('cpu') on a machine without CUDA
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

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
