"""The human as the planner sees it: a forecast, or a worst-case occupancy, over the horizon.

The planner never imports :mod:`manicast.forecast`; the two meet through plain arrays. A
:class:`HumanForecast` is the world-frame forecast ``(T_fut, J=7, 3)`` at 25 Hz in the joint order
of :data:`manicast.skeleton.FORECAST_JOINTS`, plus the waist position ``(3,)``; frame ``k`` is the
pose ``(k + 1) / rate_hz`` seconds from now. A :class:`WorstOccupancy` is the paper's WORST
baseline: spheres (one per shoulder, arm-length radius) held for the whole horizon. Both become
the robot's :class:`~manicast.robot.human_model.HumanCapsules` at the horizon's step times.

Risk-bounded planning: a forecast may carry calibrated radii ``(T_fut, 7)`` or ``(T_fut, 9)``
(metres; e.g. the split-conformal radii of :mod:`manicast.forecast.conformal`: the true point lies
within that distance of the forecast with probability ``1 - alpha``; the 9-point form adds the two
hand tips, ``wrist + hand_length * forearm direction``, after the joints). They are interpolated to
the MPC's step times and every capsule grows by the radius of its end points
(:func:`capsule_inflation`), so the inflated capsules contain the capsules of any pose whose points
lie inside their balls. Capsule
radii are one per capsule in :class:`~manicast.robot.human_model.HumanCapsules`, so a radius that
grows along the horizon is represented by ``radius_segments`` copies of each capsule, each present
in one time segment of the horizon with the largest radius of that segment, and parked far away
(:data:`PARKED`) elsewhere (:func:`inflate_capsules`): a superset of the per-step set, which every
consumer of the capsules (the planner's and the tasks' collision terms) handles unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from manicast.conventions import MODEL_RATE_HZ
from manicast.robot.human_model import HumanBodyConfig, HumanCapsules
from manicast.skeleton import ELBOW_INDICES, FORECAST_JOINTS, SHOULDER_INDICES, WRIST_INDICES

#: Where inflated capsule copies wait outside their time segment, world metres: far beyond any
#: collision margin, yet inside the planner's plausibility bound (``max_human_coordinate_m``, 100 m).
PARKED: float = 50.0


def _finite_array(value: object, shape: tuple[int | None, ...], owner: str, field: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != len(shape) or any(s is not None and a != s for a, s in zip(arr.shape, shape, strict=True)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{owner}.{field}: expected shape {want} (got {arr.shape})")
    return arr


def _first_non_finite(arr: np.ndarray) -> tuple[tuple[int, ...], float] | None:
    bad = np.argwhere(~np.isfinite(arr))
    if len(bad) == 0:
        return None
    index = tuple(int(i) for i in bad[0])
    return index, float(arr[index])


@dataclass(frozen=True)
class HumanForecast:
    """A world-frame forecast of one person's upper body.

    Attributes:
        joints: ``(T_fut, 7, 3)`` positions in metres, joint order of ``FORECAST_JOINTS``.
        waist: ``(3,)`` waist reference (``WaistLBack``) at the last observed frame, metres.
        rate_hz: frame rate of ``joints``; frame k lies ``(k + 1) / rate_hz`` s ahead.
        radii: optional ``(T_fut, 7)`` calibrated radius of each forecast joint and frame, or
            ``(T_fut, 9)`` with the left and right hand tips after the joints (calibrated with the
            planner's ``HumanBodyConfig.hand_length``), metres (None: the point forecast alone).
        radius_segments: time segments of the horizon for the inflated capsules (see the module
            docstring); more is tighter and costs more capsules.
    """

    joints: np.ndarray
    waist: np.ndarray
    rate_hz: float = MODEL_RATE_HZ
    radii: np.ndarray | None = None
    radius_segments: int = 5

    def __post_init__(self) -> None:
        joints = _finite_array(self.joints, (None, len(FORECAST_JOINTS), 3), "HumanForecast", "joints")
        waist = _finite_array(self.waist, (3,), "HumanForecast", "waist")
        if joints.shape[0] < 1:
            raise ValueError("HumanForecast.joints: needs at least one frame (got 0)")
        if not self.rate_hz > 0:
            raise ValueError(f"HumanForecast.rate_hz={self.rate_hz!r}: must be > 0 Hz")
        if self.radii is not None:
            radii = _finite_array(self.radii, (joints.shape[0], None), "HumanForecast", "radii")
            if radii.shape[1] not in (len(FORECAST_JOINTS), len(FORECAST_JOINTS) + 2):
                raise ValueError(
                    f"HumanForecast.radii: expected (T_fut, 7) joints or (T_fut, 9) joints and hand tips "
                    f"(got {radii.shape})"
                )
            if np.any(radii < 0):
                raise ValueError(f"HumanForecast.radii: must be >= 0 metres (smallest {radii.min()!r})")
            object.__setattr__(self, "radii", radii)
        if not isinstance(self.radius_segments, int) or self.radius_segments < 1:
            raise ValueError(f"HumanForecast.radius_segments={self.radius_segments!r}: must be an int >= 1")
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "waist", waist)

    def non_finite(self) -> str | None:
        """Where the first NaN/inf lies (a message), or None when every value is finite."""
        for field in ("joints", "waist", "radii"):
            if getattr(self, field) is None:
                continue
            hit = _first_non_finite(getattr(self, field))
            if hit is not None:
                return f"HumanForecast.{field}{list(hit[0])} = {hit[1]!r}"
        return None

    def radii_at(self, times: np.ndarray) -> np.ndarray | None:
        """Calibrated radii ``(H, 7 or 9)`` at ``times (H,)`` seconds (linear in time; ends held), metres."""
        if self.radii is None:
            return None
        weights = interpolation_weights(np.asarray(times, dtype=np.float64), self.frame_times())
        return weights @ self.radii

    def frame_times(self) -> np.ndarray:
        """``(T_fut,)`` time of each frame from now, seconds."""
        return (np.arange(self.joints.shape[0]) + 1.0) / self.rate_hz

    def joints_at(self, times: np.ndarray) -> np.ndarray:
        """Joint positions ``(H, 7, 3)`` at ``times (H,)`` seconds, linearly interpolated.

        Times before the first frame take the first frame, times after the last the last (the
        forecast says nothing beyond its horizon, so the person is held still).
        """
        weights = interpolation_weights(np.asarray(times, dtype=np.float64), self.frame_times())
        return np.einsum("ht,tjc->hjc", weights, self.joints)


@dataclass(frozen=True)
class WorstOccupancy:
    """The WORST baseline: fixed spheres (centres ``(N, 3)`` metres, radii ``(N,)`` metres).

    :meth:`from_pose` builds the paper's version: one sphere per shoulder, arm-length radius.
    """

    centres: np.ndarray
    radii: np.ndarray

    def __post_init__(self) -> None:
        centres = _finite_array(self.centres, (None, 3), "WorstOccupancy", "centres")
        radii = np.asarray(self.radii, dtype=np.float64).reshape(-1)
        if radii.shape != (centres.shape[0],):
            raise ValueError(
                f"WorstOccupancy.radii: expected {centres.shape[0]} radii (got shape {radii.shape})"
            )
        object.__setattr__(self, "centres", centres)
        object.__setattr__(self, "radii", radii)

    @classmethod
    def from_pose(cls, joints: np.ndarray, body: HumanBodyConfig | None = None) -> WorstOccupancy:
        """The paper's WORST model from the current pose ``(7, 3)`` (world frame, metres)."""
        pose = torch.as_tensor(np.asarray(joints, dtype=np.float64))
        caps = HumanCapsules.reach_spheres(pose, 1, body)
        return cls(caps.a[0].numpy(), caps.radii.numpy())

    def non_finite(self) -> str | None:
        """Where the first NaN/inf lies, or None."""
        for field in ("centres", "radii"):
            hit = _first_non_finite(getattr(self, field))
            if hit is not None:
                return f"WorstOccupancy.{field}{list(hit[0])} = {hit[1]!r}"
        if np.any(self.radii < 0):
            return f"WorstOccupancy.radii = {self.radii.tolist()} (negative)"
        return None


def interpolation_weights(times: np.ndarray, frame_times: np.ndarray) -> np.ndarray:
    """Linear-interpolation weights ``(H, T)`` of frames at ``frame_times`` for ``times``.

    Each row sums to one; times outside the frames take the nearest end frame.
    """
    t = np.clip(times, frame_times[0], frame_times[-1])
    weights = np.zeros((len(times), len(frame_times)))
    if len(frame_times) == 1:
        weights[:, 0] = 1.0
        return weights
    upper = np.clip(np.searchsorted(frame_times, t, side="right"), 1, len(frame_times) - 1)
    lower = upper - 1
    span = frame_times[upper] - frame_times[lower]
    frac = (t - frame_times[lower]) / span
    rows = np.arange(len(times))
    weights[rows, lower] = 1.0 - frac
    weights[rows, upper] += frac
    return weights


def capsules_over_horizon(
    human: HumanForecast | WorstOccupancy | HumanCapsules,
    times: np.ndarray,
    device: torch.device,
    dtype: torch.dtype,
    body: HumanBodyConfig | None = None,
) -> HumanCapsules:
    """The human's capsules at each horizon step (the robot's occupancy model).

    Args:
        human: a forecast (turned into torso, arm and hand capsules at ``times``), a WORST
            occupancy (its spheres at every step), or capsules already on the MPC clock.
        times: ``(H,)`` time of each horizon step from now, seconds.
        device: torch device of the result.
        dtype: float dtype of the result.
        body: capsule radii of the human model (robot default when None).

    Returns:
        :class:`~manicast.robot.human_model.HumanCapsules` with horizon H.

    Raises:
        ValueError: capsules given with another horizon than ``len(times)``.
    """
    kw: dict[str, Any] = {"device": device, "dtype": dtype}
    if isinstance(human, HumanCapsules):
        if human.horizon != len(times):
            raise ValueError(
                f"forecast: HumanCapsules with horizon {human.horizon}, the MPC horizon is {len(times)}"
            )
        return human.to(device, dtype)
    if isinstance(human, WorstOccupancy):
        centres = torch.as_tensor(human.centres, **kw).unsqueeze(0).expand(len(times), -1, -1)
        names = tuple(f"worst_{i}" for i in range(centres.shape[1]))
        return HumanCapsules(centres.contiguous(), centres.clone(), torch.as_tensor(human.radii, **kw), names)
    joints = torch.as_tensor(human.joints_at(times), **kw)
    caps = HumanCapsules.from_joints(joints, torch.as_tensor(human.waist, **kw), body)
    radii = human.radii_at(times)
    if radii is None:
        return caps
    inflation = capsule_inflation(joints, torch.as_tensor(radii, **kw), body)
    return inflate_capsules(caps, inflation, human.radius_segments)


def capsule_inflation(
    joints: torch.Tensor, radii: torch.Tensor, body: HumanBodyConfig | None = None
) -> torch.Tensor:
    """How much each capsule of :meth:`HumanCapsules.from_joints` must grow, ``(H, C)`` metres.

    If every true point lies within its radius of the forecast point, every true capsule lies
    inside the forecast capsule grown by:

    * torso (BackTop to the waist reference): the BackTop radius (the waist end is the observed
      reference; its motion is inside the score, which is measured from it);
    * upper arm, forearm: the larger radius of its two joints (a segment's points are convex
      combinations of its ends);
    * hand (wrist to its tip ``hand_length`` beyond it, along the forearm): with hand-tip radii
      (9 columns), the larger of the wrist's and the tip's, like any other segment; with joint
      radii alone (7 columns), the wrist radius plus ``hand_length`` times the largest change of
      the forearm's direction, ``min(2, 2 (r_e + r_w) / |w - e|)`` (a worst-case bound).

    Args:
        joints: ``(H, 7, 3)`` forecast joints on the MPC clock, metres.
        radii: ``(H, 7)`` their radii, or ``(H, 9)`` with the left and right hand tips' radii
            (calibrated with ``body.hand_length``) after them, metres.
        body: hand length (robot default when None).
    """
    body = body or HumanBodyConfig()
    back = radii[:, FORECAST_JOINTS.index("BackTop")]
    sh = radii[:, list(SHOULDER_INDICES)]
    el = radii[:, list(ELBOW_INDICES)]
    wr = radii[:, list(WRIST_INDICES)]
    if radii.shape[1] == len(FORECAST_JOINTS) + 2:
        hand = torch.maximum(wr, radii[:, len(FORECAST_JOINTS) :])
    else:
        length = (joints[:, list(WRIST_INDICES)] - joints[:, list(ELBOW_INDICES)]).norm(dim=-1)
        turn = torch.clamp(2.0 * (el + wr) / length.clamp(min=1e-6), max=2.0)
        hand = torch.maximum(wr, wr + body.hand_length * turn)
    return torch.stack(
        (
            back,
            torch.maximum(sh[:, 0], el[:, 0]),
            torch.maximum(sh[:, 1], el[:, 1]),
            torch.maximum(el[:, 0], wr[:, 0]),
            torch.maximum(el[:, 1], wr[:, 1]),
            hand[:, 0],
            hand[:, 1],
        ),
        dim=1,
    )


def inflate_capsules(caps: HumanCapsules, inflation: torch.Tensor, segments: int = 5) -> HumanCapsules:
    """Capsules grown by a per-step, per-capsule ``inflation (H, C)`` metres (see the module docstring).

    The horizon is cut into ``segments`` near-equal time segments; capsule ``c``'s copy for segment
    ``g`` has radius ``radii[c] + max(inflation[segment g, c])`` and sits at the capsule's place in
    that segment, parked at ``(PARKED, PARKED, PARKED)`` elsewhere. The result holds ``C * segments``
    capsules (names ``"<name>@<g>"``) and contains the per-step inflated capsules at every step.

    Raises:
        ValueError: for an inflation of another shape than ``(H, C)`` or a negative one.
    """
    h, c = caps.horizon, caps.num_capsules
    if tuple(inflation.shape) != (h, c):
        raise ValueError(
            f"inflate_capsules: inflation: expected shape ({h}, {c}) (got {tuple(inflation.shape)})"
        )
    if bool((inflation < 0).any()):
        raise ValueError("inflate_capsules: inflation: must be >= 0 metres")
    g = max(1, min(int(segments), h))
    edges = np.linspace(0, h, g + 1).round().astype(int)
    a, b, radii, names = [], [], [], []
    for k in range(g):
        lo, hi = int(edges[k]), int(edges[k + 1])
        active = torch.zeros(h, 1, 1, dtype=torch.bool, device=caps.a.device)
        active[lo:hi] = True
        parked = torch.full_like(caps.a, PARKED)
        a.append(torch.where(active, caps.a, parked))
        b.append(torch.where(active, caps.b, parked))
        radii.append(caps.radii + inflation[lo:hi].amax(dim=0).to(caps.radii))
        names += [f"{n}@{k}" for n in caps.names]
    return HumanCapsules(torch.cat(a, dim=1), torch.cat(b, dim=1), torch.cat(radii), tuple(names))
