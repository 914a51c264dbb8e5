"""Per-person body dimensions and motor style, drawn from standard anthropometric ratios.

Segment lengths are fractions of stature (Drillis and Contini, as tabulated in Winter, *Biomechanics and
Motor Control of Human Movement*, 4th ed., Fig. 4.1): shoulder height 0.818 H, hip (greater trochanter)
0.530 H, upper arm 0.186 H, forearm 0.146 H, hand 0.108 H, biacromial width 0.259 H, hip width
0.191 H. Each person deviates from the ratios by a few per cent per segment, as real people do. The
skeleton built from these numbers is rigid: its bone lengths never change within an episode.

A person also has a motor *style*: how fast they move (Fitts-law intercept and slope), how much they lean,
how far their elbows swing out, how much they sway. Styles differ between people and make one
participant's reaches recognisably theirs, as in the two-person CoMaD recordings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Stature range of generated people, metres.
HEIGHT_RANGE_M: tuple[float, float] = (1.55, 1.95)


@dataclass(frozen=True)
class Body:
    """One person's skeleton dimensions, metres.

    Attributes:
        height: stature ``H``.
        hip_height: height of the hip-joint centre (the pelvis origin) when standing upright.
        trunk_length: hip-joint centre to the neck base (the point between the shoulders).
        shoulder_half_width: neck base to each shoulder (gleno-humeral) joint centre, sideways.
        shoulder_drop: how far the shoulder joints sit below the neck base.
        upper_arm: shoulder to elbow joint centre.
        forearm: elbow to wrist joint centre.
        hand: wrist to the knuckles.
        neck: neck base to the head centre.
        head_radius: head centre to the top of the head.
        pelvis_half_width: half the distance between the front waist markers.
        torso_depth: scale of front/back marker offsets (1 = average build).
        wrist_half_width: half the wrist width (WristIn to WristOut).
    """

    height: float
    hip_height: float
    trunk_length: float
    shoulder_half_width: float
    shoulder_drop: float
    upper_arm: float
    forearm: float
    hand: float
    neck: float
    head_radius: float
    pelvis_half_width: float
    torso_depth: float
    wrist_half_width: float

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"Body.{name} must be a positive number of metres (got {value!r})")
        if not HEIGHT_RANGE_M[0] - 0.2 <= self.height <= HEIGHT_RANGE_M[1] + 0.2:
            raise ValueError(f"Body.height must be a human stature in metres (got {self.height!r})")

    @property
    def arm_length(self) -> float:
        """Shoulder to wrist with the elbow straight, metres."""
        return self.upper_arm + self.forearm

    @property
    def shoulder_height(self) -> float:
        """Height of the shoulder joints when standing upright, metres."""
        return self.hip_height + self.trunk_length - self.shoulder_drop

    @classmethod
    def from_height(cls, height: float, rng: np.random.Generator | None = None) -> Body:
        """Dimensions of a person of stature ``height`` metres.

        Args:
            height: stature in metres.
            rng: when given, each segment deviates from the standard ratio (3 % standard deviation;
                widths 5 %, build 8 %); when None, the standard ratios exactly.
        """

        def vary(sd: float) -> float:
            return 1.0 if rng is None else float(np.clip(rng.normal(1.0, sd), 1.0 - 2.5 * sd, 1.0 + 2.5 * sd))

        h = float(height)
        return cls(
            height=h,
            hip_height=0.530 * h * vary(0.02),
            trunk_length=0.292 * h * vary(0.03),
            shoulder_half_width=0.112 * h * vary(0.05),
            shoulder_drop=0.012 * h * vary(0.1),
            upper_arm=0.186 * h * vary(0.03),
            forearm=0.146 * h * vary(0.03),
            hand=0.108 * h * vary(0.03),
            neck=0.100 * h * vary(0.04),
            head_radius=0.075 * h * vary(0.04),
            pelvis_half_width=0.068 * h * vary(0.05),
            torso_depth=vary(0.08),
            wrist_half_width=0.016 * h * vary(0.05),
        )


@dataclass(frozen=True)
class MotorStyle:
    """How one person moves.

    Attributes:
        fitts_a: Fitts-law intercept in seconds (movement time = a + b log2(D / W + 1)).
        fitts_b: Fitts-law slope in seconds per bit.
        reach_jitter: log-normal standard deviation of a single reach's duration around the law.
        peak_skew: velocity-profile skew: > 1 accelerates faster than it decelerates (1 = symmetric).
        path_curvature: typical sideways bow of a reach, as a fraction of its length.
        lean_gain: how readily the trunk leans for far targets (1 = average).
        upright_lean: the trunk's habitual forward lean, radians.
        elbow_swivel: habitual elbow swivel (out of the arm plane), radians.
        sway: postural sway amplitude, metres.
        reaction_time: typical reaction to the partner, seconds.
        handedness: +1 right-handed, -1 left-handed.
    """

    fitts_a: float
    fitts_b: float
    reach_jitter: float
    peak_skew: float
    path_curvature: float
    lean_gain: float
    upright_lean: float
    elbow_swivel: float
    sway: float
    reaction_time: float
    handedness: int

    def __post_init__(self) -> None:
        if not (0.0 < self.fitts_a < 1.0 and 0.0 < self.fitts_b < 0.5):
            raise ValueError(
                f"MotorStyle: Fitts constants out of range (got a={self.fitts_a}, b={self.fitts_b})"
            )
        if self.handedness not in (-1, 1):
            raise ValueError(f"MotorStyle.handedness must be +1 or -1 (got {self.handedness!r})")

    @classmethod
    def sample(cls, rng: np.random.Generator) -> MotorStyle:
        """A random but plausible style (unhurried table-top reaches of 0.6-1.2 s, as in natural tasks)."""
        return cls(
            fitts_a=float(rng.uniform(0.20, 0.34)),
            fitts_b=float(rng.uniform(0.12, 0.19)),
            reach_jitter=float(rng.uniform(0.10, 0.18)),
            peak_skew=float(rng.uniform(1.0, 1.35)),
            path_curvature=float(rng.uniform(0.03, 0.08)),
            lean_gain=float(rng.uniform(0.8, 1.2)),
            upright_lean=float(rng.uniform(0.02, 0.10)),
            elbow_swivel=float(rng.uniform(0.10, 0.35)),
            sway=float(rng.uniform(0.006, 0.014)),
            reaction_time=float(rng.uniform(0.25, 0.5)),
            handedness=1 if rng.random() < 0.88 else -1,
        )


@dataclass(frozen=True)
class Person:
    """A generated participant: a name, a body and a motor style."""

    name: str
    body: Body
    style: MotorStyle

    @classmethod
    def sample(cls, name: str, rng: np.random.Generator, height: float | None = None) -> Person:
        """A random person; ``height`` in metres, drawn from :data:`HEIGHT_RANGE_M` when None."""
        h = float(rng.uniform(*HEIGHT_RANGE_M)) if height is None else float(height)
        return cls(name=name, body=Body.from_height(h, rng), style=MotorStyle.sample(rng))
