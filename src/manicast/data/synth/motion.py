"""Building blocks of human-like movement: minimum-jerk reaches, Fitts timing, sway and noise.

Hand paths are **sums of minimum-jerk sub-movements** (Flash and Hogan 1985; Flash and Henis 1991): each
reach adds ``delta * s(tau)`` with ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``, which gives the bell-shaped speed
of real reaches. A sub-movement may start before the previous one ends (superposition), which is how
people correct, redirect and abort movements: the path stays smooth and still ends where the last
target says. Each reach also carries a small bow (``bump``: a via-point-like sideways or upward arc that
vanishes with zero velocity at both ends) and a skewed velocity profile (faster acceleration than
deceleration, as measured for aimed reaches).

Movement time follows Fitts' law (Shannon form) ``MT = a + b log2(D / W + 1)``, with ``a`` and ``b`` per
person and a log-normal factor per reach.

Everything is rendered vectorised over the frames of an episode: a path holds a list of sub-movements
and periodic overlays, and :meth:`SuperposedPath.render` fills an ``(F, dim)`` array in one pass per
sub-movement.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np

from manicast.data.synth.anthropometry import MotorStyle

#: A point or direction in metres: a sequence or an array, ``(3,)`` (``(2,)`` on the floor).
Point: TypeAlias = "Sequence[float] | np.ndarray"


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk position profile ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` on ``[0, 1]`` (clipped)."""
    t = np.clip(tau, 0.0, 1.0)
    return t * t * t * (10.0 + t * (-15.0 + 6.0 * t))


def skewed_time(tau: np.ndarray, skew: float) -> np.ndarray:
    """Time warp ``1 - (1 - tau)^skew``: with ``skew > 1`` the speed peaks before mid-movement.

    The warp has zero slope at ``tau = 1`` for ``skew > 1`` and slope ``skew`` at ``tau = 0``; composed with
    :func:`minimum_jerk` the movement still starts and ends at rest.
    """
    t = np.clip(tau, 0.0, 1.0)
    return 1.0 - (1.0 - t) ** skew


def bump_profile(tau: np.ndarray) -> np.ndarray:
    """``64 tau^3 (1 - tau)^3``: 0 at both ends with zero velocity and acceleration, 1 at mid-movement."""
    t = np.clip(tau, 0.0, 1.0)
    return 64.0 * (t * (1.0 - t)) ** 3


def fitts_duration(distance: float, tolerance: float, style: MotorStyle, factor: float = 1.0) -> float:
    """Movement time in seconds of a reach of ``distance`` metres to a target of width ``tolerance`` metres.

    Args:
        distance: straight-line distance of the reach, metres.
        tolerance: target width ``W`` in metres (precision needed at the end).
        style: the person's Fitts constants.
        factor: per-reach multiplier (urgency < 1, care > 1).
    """
    if tolerance <= 0:
        raise ValueError(f"fitts_duration: tolerance must be > 0 m (got {tolerance!r})")
    bits = math.log2(max(distance, 0.0) / tolerance + 1.0)
    return float(factor * (style.fitts_a + style.fitts_b * bits))


@dataclass(frozen=True)
class SubMovement:
    """One minimum-jerk sub-movement.

    Attributes:
        start: start time, seconds.
        duration: movement time, seconds (> 0).
        delta: displacement it adds, ``(dim,)``.
        bump: peak of the arc it adds mid-movement (and removes again), ``(dim,)``.
        skew: velocity-profile skew (see :func:`skewed_time`).
    """

    start: float
    duration: float
    delta: np.ndarray
    bump: np.ndarray
    skew: float = 1.0


@dataclass(frozen=True)
class Overlay:
    """An additive, smoothly faded motion over ``[start, end]`` seconds.

    Attributes:
        start: start time, seconds.
        end: end time, seconds.
        fade: fade-in and fade-out time, seconds.
        offsets: function of local time ``(n,)`` seconds (0 at ``start``) returning ``(n, dim)`` offsets.
    """

    start: float
    end: float
    fade: float
    offsets: Callable[[np.ndarray], np.ndarray]


class SuperposedPath:
    """A ``dim``-dimensional trajectory made of superposed minimum-jerk moves plus faded overlays.

    The *planned* position (:attr:`planned`) is where the path ends once every scheduled move has
    finished; :meth:`move_to` adds the move that brings it to a new target.

    Args:
        start: ``(dim,)`` initial position.
    """

    def __init__(self, start: Sequence[float] | np.ndarray):
        self.start = np.asarray(start, dtype=np.float64).copy()
        self.planned = self.start.copy()
        self.moves: list[SubMovement] = []
        self.overlays: list[Overlay] = []
        self.busy_until = 0.0

    @property
    def dim(self) -> int:
        """Number of coordinates."""
        return int(self.start.shape[0])

    def move_to(
        self,
        target: Sequence[float] | np.ndarray,
        start: float,
        duration: float,
        *,
        bump: Sequence[float] | np.ndarray | None = None,
        skew: float = 1.0,
    ) -> float:
        """Schedule a move from the planned position to ``target``; returns its end time in seconds."""
        if not (duration > 0 and math.isfinite(duration)):
            raise ValueError(f"move duration must be a positive number of seconds (got {duration!r})")
        target = np.asarray(target, dtype=np.float64)
        delta = target - self.planned
        b = np.zeros(self.dim) if bump is None else np.asarray(bump, dtype=np.float64)
        self.moves.append(SubMovement(float(start), float(duration), delta, b, float(skew)))
        self.planned = target.copy()
        end = float(start + duration)
        self.busy_until = max(self.busy_until, end)
        return end

    def add_overlay(
        self, start: float, end: float, offsets: Callable[[np.ndarray], np.ndarray], fade: float = 0.3
    ) -> None:
        """Add ``offsets(t - start)`` over ``[start, end]`` seconds, faded in and out over ``fade`` s."""
        if end > start:
            self.overlays.append(Overlay(float(start), float(end), float(fade), offsets))

    def render(self, num_frames: int, rate_hz: float) -> np.ndarray:
        """``(num_frames, dim)`` float64 positions at ``rate_hz``."""
        out = np.zeros((num_frames, self.dim))
        steps = np.zeros((num_frames + 1, self.dim))
        out += self.start
        for m in self.moves:
            i0 = max(0, math.ceil(m.start * rate_hz - 1e-9))
            i1 = min(num_frames, math.ceil((m.start + m.duration) * rate_hz - 1e-9))
            if i0 >= num_frames:
                continue
            if i1 > i0:
                tau = (np.arange(i0, i1) / rate_hz - m.start) / m.duration
                s = minimum_jerk(skewed_time(tau, m.skew))
                out[i0:i1] += s[:, None] * m.delta + bump_profile(tau)[:, None] * m.bump
            steps[max(i1, i0)] += m.delta
        out += np.cumsum(steps[:num_frames], axis=0)
        for ov in self.overlays:
            i0 = max(0, math.ceil(ov.start * rate_hz - 1e-9))
            i1 = min(num_frames, math.ceil(ov.end * rate_hz - 1e-9))
            if i1 <= i0:
                continue
            t = np.arange(i0, i1) / rate_hz
            out[i0:i1] += fade_envelope(t, ov.start, ov.end, ov.fade)[:, None] * ov.offsets(t - ov.start)
        return out


def fade_envelope(t: np.ndarray, start: float, end: float, fade: float) -> np.ndarray:
    """Smooth 0 -> 1 -> 0 envelope over ``[start, end]`` with minimum-jerk ramps of ``fade`` seconds."""
    fade = max(min(fade, 0.5 * (end - start)), 1e-6)
    return minimum_jerk((t - start) / fade) * minimum_jerk((end - t) / fade)


def smooth_noise(
    rng: np.random.Generator, num_frames: int, rate_hz: float, dim: int, sd: float, knot_s: float
) -> np.ndarray:
    """Band-limited noise ``(num_frames, dim)``: random knots every ``knot_s`` seconds, cubic-interpolated.

    The standard deviation is about ``sd``; the spectrum falls off above ``1 / (2 knot_s)`` Hz, so
    ``knot_s = 1`` gives the slow drift of postural sway and ``knot_s = 0.1`` soft-tissue wobble.
    """
    n_knots = int(math.ceil(num_frames / (rate_hz * knot_s))) + 4
    knots = rng.normal(0.0, sd, size=(n_knots, dim))
    pos = np.arange(num_frames) / (rate_hz * knot_s) + 1.0
    i = np.floor(pos).astype(np.int64)
    f = (pos - i)[:, None]
    p0, p1, p2, p3 = knots[i - 1], knots[i], knots[i + 1], knots[i + 2]
    # Uniform cubic B-spline basis: C2-smooth; its variance is about 0.48 of the knots', corrected below.
    b0 = (1 - f) ** 3 / 6.0
    b1 = (3 * f**3 - 6 * f**2 + 4) / 6.0
    b2 = (-3 * f**3 + 3 * f**2 + 3 * f + 1) / 6.0
    b3 = f**3 / 6.0
    return (b0 * p0 + b1 * p1 + b2 * p2 + b3 * p3) / 0.69


def phase_from_frequency(
    rng: np.random.Generator, t: np.ndarray, freq_hz: float, jitter: float, knot_s: float = 1.5
) -> np.ndarray:
    """Phase in radians of an oscillation whose frequency wanders around ``freq_hz`` (relative ``jitter``).

    Real periodic work (stirring, chopping) is not a metronome: its rate drifts over seconds.
    """
    if t.size == 0:
        return np.zeros(0)
    dt = np.diff(t, prepend=t[0])
    rate = 1.0 / np.median(np.diff(t)) if t.size > 1 else 120.0
    wobble = smooth_noise(rng, t.size, rate, 1, jitter, knot_s)[:, 0]
    freq = freq_hz * np.exp(wobble)
    return 2.0 * np.pi * np.cumsum(freq * dt) + rng.uniform(0, 2 * np.pi)


def circle_overlay(
    rng: np.random.Generator,
    radius: float,
    freq_hz: float,
    *,
    direction: int = 1,
    tilt: float = 0.1,
    ellipticity: float = 0.15,
) -> Callable[[np.ndarray], np.ndarray]:
    """Stirring: the hand circles in a (slightly tilted, slightly elliptic) horizontal plane."""
    phase_seed = int(rng.integers(1 << 31))
    axis_angle = float(rng.uniform(0, np.pi))
    tilt_angle = float(rng.normal(0.0, tilt))

    def offsets(t: np.ndarray) -> np.ndarray:
        local = np.random.default_rng(phase_seed)
        phase = direction * phase_from_frequency(local, t, freq_hz, 0.08)
        r = radius * np.exp(smooth_noise(local, t.size, 120.0, 1, 0.12, 0.8)[:, 0])
        a = r * (1.0 + ellipticity) * np.cos(phase)
        b = r * (1.0 - ellipticity) * np.sin(phase)
        c, s = math.cos(axis_angle), math.sin(axis_angle)
        x = c * a - s * b
        y = s * a + c * b
        z = tilt_angle * x + 0.004 * np.sin(2 * phase)
        return np.stack([x, y, z], axis=-1)

    return offsets


def chop_overlay(
    rng: np.random.Generator, amplitude: float, freq_hz: float, advance: Point
) -> Callable[[np.ndarray], np.ndarray]:
    """Chopping: quick down-up strokes of the knife hand while it slowly advances along the food.

    Args:
        rng: randomness (the overlay is deterministic once made).
        amplitude: stroke height in metres.
        freq_hz: stroke rate in Hz.
        advance: ``(3,)`` metres per second the hand drifts along the food while chopping.
    """
    seed = int(rng.integers(1 << 31))
    drift = np.asarray(advance, dtype=np.float64)

    def offsets(t: np.ndarray) -> np.ndarray:
        local = np.random.default_rng(seed)
        phase = phase_from_frequency(local, t, freq_hz, 0.12, knot_s=0.8)
        amp = amplitude * np.exp(smooth_noise(local, t.size, 120.0, 1, 0.2, 0.5)[:, 0])
        # Strokes: the hand rises, then comes down quickly: a skewed cosine.
        wave = 0.5 - 0.5 * np.cos(phase + 0.35 * np.sin(phase))
        z = amp * wave
        forward = 0.15 * amp * np.sin(phase)
        return np.stack([forward, np.zeros_like(z), z], axis=-1) + t[:, None] * drift

    return offsets


def wipe_overlay(
    rng: np.random.Generator, amplitude: float, freq_hz: float, direction: Point
) -> Callable[[np.ndarray], np.ndarray]:
    """Wiping: back-and-forth strokes (a flat ellipse) along ``direction`` in the table plane."""
    seed = int(rng.integers(1 << 31))
    d = np.asarray(direction, dtype=np.float64)
    d = d / max(float(np.linalg.norm(d)), 1e-9)
    side = np.array([-d[1], d[0], 0.0])

    def offsets(t: np.ndarray) -> np.ndarray:
        local = np.random.default_rng(seed)
        phase = phase_from_frequency(local, t, freq_hz, 0.1)
        return (
            amplitude * np.sin(phase)[:, None] * d
            + 0.25 * amplitude * np.cos(phase)[:, None] * side
            + 0.004 * np.cos(2 * phase)[:, None] * np.array([0.0, 0.0, 1.0])
        )

    return offsets


def shake_overlay(
    rng: np.random.Generator, amplitude: float, freq_hz: float
) -> Callable[[np.ndarray], np.ndarray]:
    """Small fast shaking (tapping vegetables off a board, waving): mostly vertical."""
    seed = int(rng.integers(1 << 31))

    def offsets(t: np.ndarray) -> np.ndarray:
        local = np.random.default_rng(seed)
        phase = phase_from_frequency(local, t, freq_hz, 0.15, knot_s=0.5)
        z = amplitude * np.sin(phase)
        x = 0.3 * amplitude * np.sin(phase + 0.8)
        return np.stack([x, 0.2 * x, z], axis=-1)

    return offsets


def wave_overlay(
    rng: np.random.Generator, amplitude: float, freq_hz: float, lateral: Point
) -> Callable[[np.ndarray], np.ndarray]:
    """Waving a hand: side-to-side oscillation along ``lateral`` with a slight vertical arc."""
    seed = int(rng.integers(1 << 31))
    d = np.asarray(lateral, dtype=np.float64)
    d = d / max(float(np.linalg.norm(d)), 1e-9)

    def offsets(t: np.ndarray) -> np.ndarray:
        local = np.random.default_rng(seed)
        phase = phase_from_frequency(local, t, freq_hz, 0.1)
        return amplitude * np.sin(phase)[:, None] * d + 0.2 * amplitude * (
            np.cos(2 * phase)[:, None]
        ) * np.array([0.0, 0.0, 1.0])

    return offsets


def reach_bump(
    rng: np.random.Generator,
    start: np.ndarray,
    target: np.ndarray,
    style: MotorStyle,
    lift: float = 0.0,
) -> np.ndarray:
    """The arc of a reach: sideways bow of about ``style.path_curvature`` of its length, plus ``lift`` up.

    Real reaches are slightly curved (a few per cent of their length) and, over a table, lift the hand
    over what is in the way.
    """
    delta = np.asarray(target, dtype=np.float64) - np.asarray(start, dtype=np.float64)
    length = float(np.linalg.norm(delta))
    if length < 1e-6:
        return np.zeros(3)
    horizontal = np.array([delta[0], delta[1], 0.0])
    side = np.cross(horizontal, [0.0, 0.0, 1.0])
    norm = np.linalg.norm(side)
    side = side / norm if norm > 1e-6 else np.array([0.0, 1.0, 0.0])
    bow = rng.normal(1.0, 0.4) * style.path_curvature * length
    up = lift + abs(rng.normal(0.0, 0.25)) * style.path_curvature * length
    return bow * side + np.array([0.0, 0.0, up])
