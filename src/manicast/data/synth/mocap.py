"""What an optical motion-capture system does to perfect marker paths: noise, skin wobble, dropouts.

* **Jitter**: white noise per frame and axis (the camera reconstruction error), sub-millimetre.
* **Soft-tissue wobble**: markers sit on skin and clothing, not on bone; each marker drifts slowly around
  its nominal offset by about a millimetre. Jitter and wobble together give 1-2 mm of marker noise.
* **Dropouts**: runs of frames in which a marker is not seen (occluded by the other arm, the body, the
  pot). CoMaD writes such a marker as ``[0, 0, 0]``; here it becomes ``missing=True`` and the CoMaD
  writer writes the zeros. Hand and wrist markers drop out more often than trunk markers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from manicast.data.synth.motion import smooth_noise
from manicast.skeleton import COMAD_MARKERS

#: Decimal places of written positions: 0.1 mm, the precision of the real files.
WRITE_DECIMALS: int = 4

#: Markers that are occluded more often (hands and inner wrists move among objects and the body).
OFTEN_OCCLUDED: tuple[str, ...] = ("LHandOut", "RHandOut", "LWristIn", "RWristIn", "Chest", "HeadSide")


@dataclass(frozen=True)
class MocapNoise:
    """Mocap artefact levels.

    Attributes:
        jitter_m: standard deviation of the white per-frame noise, per axis, metres.
        wobble_m: standard deviation of the slow soft-tissue drift, per axis, metres.
        wobble_knot_s: time scale of the drift, seconds.
        dropouts_per_min: mean number of dropout runs per marker and minute.
        occluded_factor: how many times more often :data:`OFTEN_OCCLUDED` markers drop out.
        mean_dropout_s: mean length of a dropout run, seconds (geometric distribution).
        max_dropout_s: longest dropout run, seconds.
    """

    jitter_m: float = 0.0004
    wobble_m: float = 0.0008
    wobble_knot_s: float = 0.35
    dropouts_per_min: float = 0.12
    occluded_factor: float = 4.0
    mean_dropout_s: float = 0.06
    max_dropout_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("jitter_m", "wobble_m", "dropouts_per_min", "occluded_factor"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"MocapNoise.{name} must be a finite number >= 0 (got {value!r})")
        for name in ("wobble_knot_s", "mean_dropout_s", "max_dropout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"MocapNoise.{name} must be > 0 s (got {value!r})")

    @property
    def total_sd_m(self) -> float:
        """Standard deviation of the marker error per axis, metres."""
        return math.hypot(self.jitter_m, self.wobble_m)


#: No artefacts at all (for checks of the clean kinematics).
CLEAN = MocapNoise(jitter_m=0.0, wobble_m=0.0, dropouts_per_min=0.0)


def apply_mocap_artifacts(
    markers: np.ndarray, rng: np.random.Generator, rate_hz: float, noise: MocapNoise
) -> tuple[np.ndarray, np.ndarray]:
    """Noisy marker positions and the dropout mask.

    Args:
        markers: ``(F, 25, 3)`` clean marker positions, metres (CoMaD marker order).
        rng: random stream.
        rate_hz: frame rate, Hz.
        noise: artefact levels.

    Returns:
        ``(positions, missing)``: ``(F, 25, 3)`` float32 metres with missing entries set to 0, and the
        ``(F, 25)`` bool mask.
    """
    f, m, _ = markers.shape
    noisy = markers.astype(np.float64).copy()
    if noise.wobble_m > 0:
        noisy += smooth_noise(rng, f, rate_hz, m * 3, noise.wobble_m, noise.wobble_knot_s).reshape(f, m, 3)
    if noise.jitter_m > 0:
        noisy += rng.normal(0.0, noise.jitter_m, size=noisy.shape)
    missing = np.zeros((f, m), dtype=bool)
    minutes = f / rate_hz / 60.0
    mean_len = max(1.0, noise.mean_dropout_s * rate_hz)
    max_len = max(1, int(noise.max_dropout_s * rate_hz))
    for k, name in enumerate(COMAD_MARKERS):
        rate = noise.dropouts_per_min * (noise.occluded_factor if name in OFTEN_OCCLUDED else 1.0)
        for _ in range(rng.poisson(rate * minutes)):
            length = min(max_len, int(rng.geometric(1.0 / mean_len)))
            start = int(rng.integers(0, max(1, f - length)))
            missing[start : start + length, k] = True
    positions = noisy.astype(np.float32)
    positions[missing] = 0.0
    return positions, missing
