"""Training-time augmentation: mirroring, body-size scaling, rotation, playback speed.

Left-right mirroring, body-size scaling and rotation about the vertical are applied per batch, on
the fly; playback speed per episode, when the windows are cut.

All are off by default (the paper trains on the windows as they are). Each keeps a window a plausible
human motion in the local frame of :func:`manicast.data.windows.to_local` (metres, z up, waist at the
origin at the last observed frame):

* **mirror** (:attr:`AugmentConfig.mirror`): with probability 1/2 a window is reflected through the
  vertical x-z plane (``y -> -y``) and its left and right joints are swapped, so a left-hand wave
  becomes a right-hand wave. Under ``heading="canonical"`` the person faces +x with the left shoulder
  towards +y, so the mirrored window is canonical again.
* **scale** (:attr:`AugmentConfig.scale`): every position of a window is multiplied by one factor drawn
  uniformly from ``[1 - scale, 1 + scale]``: a smaller or taller person making the same motion in the
  same time (bone lengths and speeds scale together).
* **rotate** (:attr:`AugmentConfig.rotate_deg`): the window is rotated about the vertical through the
  waist by an angle drawn uniformly from ``[-rotate_deg, rotate_deg]`` degrees.
* **speeds** (:attr:`AugmentConfig.speeds`): each training episode is windowed once more at every
  listed playback speed (a speed of 1.25 plays the recording 1.25 times as fast: its frames are
  resampled as if it had been recorded at ``1.25 x`` its rate). Validation windows are never
  augmented.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import torch

from manicast.conventions import MODEL_RATE_HZ
from manicast.skeleton import FORECAST_JOINTS


@dataclass(frozen=True)
class AugmentConfig:
    """Which augmentations a run applies (defaults: none, the paper's training).

    Attributes:
        mirror: reflect half of each batch left-right (joints swapped).
        scale: half-width of the uniform body-size factor around 1 (0: off); in ``[0, 0.5]``.
        rotate_deg: half-width in degrees of the uniform rotation about the vertical (0: off); in
            ``[0, 180]``.
        speeds: extra playback speeds at which training episodes are also windowed (each in
            ``[0.5, 2]``, not 1; empty: off).
        sway_m: largest amplitude in metres of the whole-body sway added to each window (0: off); in
            ``[0, 0.5]``.
        lean_deg: largest amplitude in degrees of a rocking lean of the whole body about a horizontal
            axis through the waist (0: off); in ``[0, 45]``.
    """

    mirror: bool = False
    scale: float = 0.0
    rotate_deg: float = 0.0
    speeds: tuple[float, ...] = ()
    sway_m: float = 0.0
    lean_deg: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.mirror, bool):
            raise ValueError(f"AugmentConfig.mirror must be a bool (got {self.mirror!r})")
        if not (isinstance(self.scale, int | float) and 0.0 <= self.scale <= 0.5):
            raise ValueError(f"AugmentConfig.scale must be in [0, 0.5] (got {self.scale!r})")
        if not (isinstance(self.rotate_deg, int | float) and 0.0 <= self.rotate_deg <= 180.0):
            raise ValueError(f"AugmentConfig.rotate_deg must be in [0, 180] (got {self.rotate_deg!r})")
        if not (isinstance(self.sway_m, int | float) and 0.0 <= self.sway_m <= 0.5):
            raise ValueError(f"AugmentConfig.sway_m must be in [0, 0.5] (got {self.sway_m!r})")
        if not (isinstance(self.lean_deg, int | float) and 0.0 <= self.lean_deg <= 45.0):
            raise ValueError(f"AugmentConfig.lean_deg must be in [0, 45] (got {self.lean_deg!r})")
        speeds = tuple(float(s) for s in self.speeds)
        if any(not (math.isfinite(s) and 0.5 <= s <= 2.0) or s == 1.0 for s in speeds) or len(
            set(speeds)
        ) != len(speeds):
            raise ValueError(
                f"AugmentConfig.speeds must be distinct speeds in [0.5, 2] other than 1 (got {self.speeds!r})"
            )
        object.__setattr__(self, "speeds", speeds)

    @property
    def per_batch(self) -> bool:
        """Whether any augmentation is applied to batches (mirror, scale or rotate)."""
        return self.mirror or self.scale > 0 or self.rotate_deg > 0 or self.sway_m > 0 or self.lean_deg > 0

    @classmethod
    def from_any(cls, value: Any) -> AugmentConfig:
        """An :class:`AugmentConfig` from itself, a mapping of its fields, or None (off)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, dict):
            unknown = sorted(set(value) - set(cls.__dataclass_fields__))
            if unknown:
                raise ValueError(f"AugmentConfig: unknown field {unknown[0]!r} in {value!r}")
            fields: dict[str, Any] = {k: tuple(v) if k == "speeds" else v for k, v in value.items()}
            return cls(**fields)
        raise ValueError(f"augment: expected an AugmentConfig or a mapping of its fields (got {value!r})")


#: Frequencies of the whole-body sway and lean, Hz (a body rocking or shifting its weight).
SWAY_HZ: tuple[float, float] = (0.5, 2.0)
#: Rate of the windows the augmentation is applied to (the model's), Hz.
_RATE_HZ = MODEL_RATE_HZ


def _sway(
    b: int, frames: int, t_hist: int, amplitude_m: float, generator: torch.Generator, device: Any, dtype: Any
) -> torch.Tensor:
    """``(B, T, 1, 3)`` whole-body sway: a sinusoid of random amplitude, frequency, phase and direction.

    Zero at the last observed frame (the waist stays the origin there).
    """

    def uniform(lo: float, hi: float, *shape: int) -> torch.Tensor:
        return lo + (hi - lo) * torch.rand(*shape, generator=generator, device=device, dtype=dtype)

    amp = uniform(0.0, amplitude_m, b, 1)
    freq = uniform(*SWAY_HZ, b, 1)
    phase = uniform(0.0, 2 * math.pi, b, 1)
    direction = torch.nn.functional.normalize(
        torch.randn(b, 3, generator=generator, device=device, dtype=dtype)
        * torch.tensor([1.0, 1.0, 0.5], device=device, dtype=dtype),
        dim=-1,
    )
    t = (
        torch.arange(frames, device=device, dtype=dtype) - (t_hist - 1)
    ) / _RATE_HZ  # (T,) s, 0 at last observed
    wave = amp * (torch.sin(2 * math.pi * freq * t + phase) - torch.sin(phase))  # (B, T)
    return (wave[:, :, None] * direction[:, None, :])[:, :, None, :]


def _lean(both: torch.Tensor, t_hist: int, amplitude_rad: float, generator: torch.Generator) -> torch.Tensor:
    """Rock every window about a random horizontal axis through the origin (the waist).

    The angle is a sinusoid of random amplitude (up to ``amplitude_rad``), frequency (:data:`SWAY_HZ`)
    and phase, zero at the last observed frame: a bow, a lean back or a weight shift that reverses,
    without the body travelling.
    """
    b, frames = both.shape[:2]
    device, dtype = both.device, both.dtype

    def uniform(lo: float, hi: float) -> torch.Tensor:
        return lo + (hi - lo) * torch.rand(b, 1, generator=generator, device=device, dtype=dtype)

    amp, freq, phase, heading = (
        uniform(0.0, amplitude_rad),
        uniform(*SWAY_HZ),
        uniform(0.0, 2 * math.pi),
        uniform(0.0, 2 * math.pi),
    )
    t = (torch.arange(frames, device=device, dtype=dtype) - (t_hist - 1)) / _RATE_HZ
    angle = amp * (torch.sin(2 * math.pi * freq * t + phase) - torch.sin(phase))  # (B, T)
    axis = torch.cat([torch.cos(heading), torch.sin(heading), torch.zeros_like(heading)], dim=1)  # (B, 3)
    k = axis[:, None, None, :].expand_as(both)
    cos, sin = torch.cos(angle)[:, :, None, None], torch.sin(angle)[:, :, None, None]
    # Rodrigues: p cos + (k x p) sin + k (k . p)(1 - cos)
    return both * cos + torch.cross(k, both, dim=-1) * sin + k * (k * both).sum(-1, keepdim=True) * (1 - cos)


def mirror_permutation(joints: tuple[str, ...] = FORECAST_JOINTS) -> list[int]:
    """Index of each joint's mirror image (``L*`` <-> ``R*``; others map to themselves).

    Raises:
        ValueError: when a left joint has no right counterpart or the other way round.
    """
    index = {name: i for i, name in enumerate(joints)}
    out = []
    for name in joints:
        other = {"L": "R", "R": "L"}.get(name[:1], "") + name[1:] if name[:1] in "LR" else name
        if other not in index:
            raise ValueError(f"mirror: joint {name!r} has no mirror joint {other!r} in {joints}")
        out.append(index[other])
    return out


def augment_batch(
    history: torch.Tensor,
    future: torch.Tensor,
    config: AugmentConfig,
    generator: torch.Generator,
    joints: tuple[str, ...] = FORECAST_JOINTS,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Mirror, scale and rotate a batch of windows (new tensors; the inputs are left as they are).

    Args:
        history: ``(B, T_hist, J, 3)`` local positions in metres.
        future: ``(B, T_fut, J, 3)`` local positions in metres.
        config: what to apply.
        generator: the random stream (on the batch's device).
        joints: the ``J`` joint names (for the left-right swap).

    Returns:
        The augmented ``(history, future)``, same shapes and dtype.
    """
    history, future, _ = augment_windows(history, future, None, config, generator, joints)
    return history, future


def augment_windows(
    history: torch.Tensor,
    future: torch.Tensor,
    waist: torch.Tensor | None,
    config: AugmentConfig,
    generator: torch.Generator,
    joints: tuple[str, ...] = FORECAST_JOINTS,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """:func:`augment_batch` that also moves the waist's history with its window.

    The waist is transformed as one more (unpaired, middle) joint of the observed frames, so a
    mirrored, scaled, rotated, swayed or leaning window keeps its waist where its body is. With
    ``waist=None`` the draws, hence the augmented joints, are those of :func:`augment_batch`.

    Args:
        history: ``(B, T_hist, J, 3)`` local positions in metres.
        future: ``(B, T_fut, J, 3)`` local positions in metres.
        waist: ``(B, T_hist, 3)`` the waist's local positions in metres, or ``None``.
        config: what to apply.
        generator: the random stream (on the batch's device).
        joints: the ``J`` joint names (for the left-right swap).

    Returns:
        The augmented ``(history, future, waist)``, same shapes and dtype (``waist`` None if given None).
    """
    if not config.per_batch:
        return history, future, waist
    both = torch.cat([history, future], dim=1)  # (B, T, J, 3)
    t_hist, n_joints = history.shape[1], history.shape[2]
    permutation = mirror_permutation(joints) if config.mirror else []
    if waist is not None:
        # One more joint: the waist over the observed frames (the future part is padding, dropped).
        track = torch.cat([waist, torch.zeros_like(future[:, :, 0])], dim=1)  # (B, T, 3)
        both = torch.cat([both, track[:, :, None, :]], dim=2)  # (B, T, J + 1, 3)
        permutation = [*permutation, n_joints] if config.mirror else []
    b, device, dtype = both.shape[0], both.device, both.dtype
    if config.mirror:
        flip = torch.rand(b, generator=generator, device=device) < 0.5
        mirrored = both[:, :, permutation] * torch.tensor([1.0, -1.0, 1.0], device=device, dtype=dtype)
        both = torch.where(flip[:, None, None, None], mirrored, both)
    if config.scale > 0:
        factor = 1.0 + config.scale * (
            2.0 * torch.rand(b, generator=generator, device=device, dtype=dtype) - 1.0
        )
        both = both * factor[:, None, None, None]
    if config.rotate_deg > 0:
        angle = math.radians(config.rotate_deg) * (
            2.0 * torch.rand(b, generator=generator, device=device, dtype=dtype) - 1.0
        )
        c, s = torch.cos(angle), torch.sin(angle)
        x, y = both[..., 0], both[..., 1]
        cc, ss = c[:, None, None], s[:, None, None]
        both = torch.stack([cc * x - ss * y, ss * x + cc * y, both[..., 2]], dim=-1)
    if config.sway_m > 0:
        both = both + _sway(b, both.shape[1], t_hist, config.sway_m, generator, device, dtype)
    if config.lean_deg > 0:
        both = _lean(both, t_hist, math.radians(config.lean_deg), generator)
    out_waist = None if waist is None else both[:, :t_hist, n_joints].contiguous()
    joints_part = both[:, :, :n_joints]
    return joints_part[:, :t_hist].contiguous(), joints_part[:, t_hist:].contiguous(), out_waist
