"""The human as the robot sees it: capsules (segments with a radius) around the forecast joints.

A forecast gives 7 upper-body joints ``(T_fut, J, 3)`` at 25 Hz; the torso, upper arms, forearms and
hands become capsules (:class:`HumanCapsules`, radii from :class:`HumanBodyConfig`). The planner scores
``K`` particles over ``H`` steps at 50 Hz, so the capsules are first resampled to the MPC clock
(:func:`interpolate_to_horizon`). The distances from robot spheres to these capsules are in
:mod:`manicast.robot.distances`.

Forecast timing: forecast step ``k`` (0-based) is at ``(k + 1) / rate`` seconds after the last
observation; MPC step ``h`` is at ``(h + 1) * dt``. All positions are world-frame metres (the frame
of :class:`~manicast.robot.config.FrankaConfig`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from manicast.conventions import MODEL_RATE_HZ
from manicast.skeleton import (
    ELBOW_INDICES,
    FORECAST_JOINT_INDEX,
    FORECAST_JOINTS,
    SHOULDER_INDICES,
    WRIST_INDICES,
)

#: Capsule names, in the order of the ``C`` axis of :class:`HumanCapsules` from a forecast.
CAPSULE_NAMES: tuple[str, ...] = (
    "torso",
    "left_upper_arm",
    "right_upper_arm",
    "left_forearm",
    "right_forearm",
    "left_hand",
    "right_hand",
)


@dataclass(frozen=True)
class HumanBodyConfig:
    """Capsule radii and hand length of the human model, metres.

    The forecast joints are back-of-body markers (BackTop, ShoulderBack, ElbowOut, WristOut), so
    radii are generous: a torso capsule from BackTop to the waist marker with radius 0.2 m covers
    the chest in front of the markers.

    Attributes:
        torso_radius: BackTop-waist capsule radius.
        upper_arm_radius: shoulder-elbow capsule radius.
        forearm_radius: elbow-wrist capsule radius.
        hand_radius: hand capsule radius.
        hand_length: the hand capsule extends the forearm beyond the wrist by this length.
        reach_radius: radius of the WORST-case spheres centred at the shoulders (arm length);
            ``None`` measures it from the pose (shoulder-elbow + elbow-wrist + ``hand_length``).
    """

    torso_radius: float = 0.20
    upper_arm_radius: float = 0.07
    forearm_radius: float = 0.06
    hand_radius: float = 0.06
    hand_length: float = 0.12
    reach_radius: float | None = None

    def __post_init__(self) -> None:
        for name in ("torso_radius", "upper_arm_radius", "forearm_radius", "hand_radius"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"HumanBodyConfig: {name}: must be positive (got {value!r})")
        if not (math.isfinite(self.hand_length) and self.hand_length >= 0):
            raise ValueError(f"HumanBodyConfig: hand_length: must be >= 0 (got {self.hand_length!r})")
        if self.reach_radius is not None and not (math.isfinite(self.reach_radius) and self.reach_radius > 0):
            raise ValueError(
                f"HumanBodyConfig: reach_radius: must be positive or None (got {self.reach_radius!r})"
            )


def _check_points(name: str, value: torch.Tensor, shape_tail: tuple[int, ...]) -> None:
    if not isinstance(value, torch.Tensor):
        raise ValueError(f"{name}: expected a torch.Tensor (got {type(value).__name__})")
    if value.ndim < len(shape_tail) or tuple(value.shape[-len(shape_tail) :]) != shape_tail:
        raise ValueError(
            f"{name}: expected shape (..., {', '.join(map(str, shape_tail))}) (got {tuple(value.shape)})"
        )
    if not torch.isfinite(value).all():
        bad = torch.nonzero(~torch.isfinite(value))[0].tolist()
        raise ValueError(f"{name}: non-finite value at index {bad} (got {value[tuple(bad)]!r})")


def interpolate_to_horizon(
    forecast: torch.Tensor,
    horizon: int,
    dt: float,
    rate: float = MODEL_RATE_HZ,
    current: torch.Tensor | None = None,
) -> torch.Tensor:
    """Resample a forecast onto the MPC clock by linear interpolation in time.

    Args:
        forecast: ``(T_fut, ...)`` positions; step ``k`` is at ``(k + 1) / rate`` seconds.
        horizon: number of MPC steps ``H``; step ``h`` is at ``(h + 1) * dt`` seconds.
        dt: MPC step, seconds (0.02 s at 50 Hz).
        rate: forecast rate, Hz.
        current: optional ``(...)`` observed pose at time 0; without it the first forecast frame
            is held before ``1 / rate``. Times past the last forecast frame hold the last frame.

    Returns:
        ``(H, ...)``, same dtype and device as ``forecast``.
    """
    if not isinstance(forecast, torch.Tensor) or forecast.ndim < 1 or forecast.shape[0] < 1:
        raise ValueError(
            f"interpolate_to_horizon: forecast: expected a (T_fut, ...) tensor (got "
            f"{getattr(forecast, 'shape', type(forecast).__name__)})"
        )
    if horizon < 1 or not dt > 0 or not rate > 0:
        raise ValueError(
            f"interpolate_to_horizon: horizon/dt/rate: must be positive (got {horizon}, {dt}, {rate})"
        )
    frames = forecast
    t0 = 1.0 / rate
    if current is not None:
        if tuple(current.shape) != tuple(forecast.shape[1:]):
            raise ValueError(
                f"interpolate_to_horizon: current: expected shape {tuple(forecast.shape[1:])} "
                f"(got {tuple(current.shape)})"
            )
        frames = torch.cat((current.to(forecast).unsqueeze(0), forecast), dim=0)
        t0 = 0.0
    times = torch.arange(1, horizon + 1, dtype=torch.float64) * dt
    pos = ((times - t0) * rate).clamp(0.0, frames.shape[0] - 1)  # fractional frame index
    lo = pos.floor().long().clamp(max=frames.shape[0] - 1)
    hi = (lo + 1).clamp(max=frames.shape[0] - 1)
    w = (pos - lo.double()).to(device=forecast.device, dtype=forecast.dtype)
    w = w.reshape(-1, *([1] * (forecast.ndim - 1)))
    lo, hi = lo.to(forecast.device), hi.to(forecast.device)
    return frames[lo] * (1 - w) + frames[hi] * w


@dataclass(frozen=True)
class HumanCapsules:
    """Capsules of the human at each MPC step, world frame, metres.

    A capsule is the set of points within ``radius`` of the segment ``a``-``b``; a sphere is a
    capsule with ``a == b``.

    Attributes:
        a: segment starts ``(H, C, 3)``.
        b: segment ends ``(H, C, 3)``.
        radii: capsule radii ``(C,)``.
        names: one name per capsule ``(C,)``.
    """

    a: torch.Tensor
    b: torch.Tensor
    radii: torch.Tensor
    names: tuple[str, ...]

    def __post_init__(self) -> None:
        _check_points("HumanCapsules.a", self.a, (3,))
        _check_points("HumanCapsules.b", self.b, (3,))
        if self.a.ndim != 3 or self.a.shape != self.b.shape:
            raise ValueError(
                f"HumanCapsules: a/b: expected equal (H, C, 3) shapes (got {tuple(self.a.shape)} "
                f"and {tuple(self.b.shape)})"
            )
        c = self.a.shape[1]
        if tuple(self.radii.shape) != (c,) or len(self.names) != c:
            raise ValueError(
                f"HumanCapsules: radii/names: expected {c} of each (got {tuple(self.radii.shape)} "
                f"radii, {len(self.names)} names)"
            )
        if not bool((self.radii >= 0).all()):
            raise ValueError(f"HumanCapsules: radii: must be >= 0 (got {self.radii.tolist()})")

    @property
    def horizon(self) -> int:
        """Number of MPC steps ``H``."""
        return self.a.shape[0]

    @property
    def num_capsules(self) -> int:
        """Number of capsules ``C``."""
        return self.a.shape[1]

    def to(self, device: torch.device | str, dtype: torch.dtype | None = None) -> HumanCapsules:
        """These capsules on ``device`` (and ``dtype``): ``self`` when they are there already.

        The moved copy is not checked again (these capsules were checked when built), so moving
        to a GPU costs no device synchronisation.
        """
        dtype = dtype or self.a.dtype
        device = torch.device(device)
        if self.a.device == device and self.a.dtype == dtype and self.radii.dtype == dtype:
            return self
        return self.moved(
            self.a.to(device=device, dtype=dtype),
            self.b.to(device=device, dtype=dtype),
            self.radii.to(device=device, dtype=dtype),
        )

    def moved(self, a: torch.Tensor, b: torch.Tensor, radii: torch.Tensor) -> HumanCapsules:
        """These capsules with their values moved to another device or dtype, unchecked.

        Args:
            a: segment starts ``(H, C, 3)``, the values of ``self.a`` (see :meth:`to`).
            b: segment ends ``(H, C, 3)``.
            radii: ``(C,)``.

        Raises:
            ValueError: for shapes other than this object's.
        """
        if a.shape != self.a.shape or b.shape != self.b.shape or radii.shape != self.radii.shape:
            raise ValueError(
                f"HumanCapsules.moved: expected shapes {tuple(self.a.shape)}, {tuple(self.b.shape)}, "
                f"{tuple(self.radii.shape)} (got {tuple(a.shape)}, {tuple(b.shape)}, {tuple(radii.shape)})"
            )
        return HumanCapsules._unchecked(a, b, radii, self.names)

    @classmethod
    def _unchecked(
        cls, a: torch.Tensor, b: torch.Tensor, radii: torch.Tensor, names: tuple[str, ...]
    ) -> HumanCapsules:
        """Capsules of values that are valid by construction, without ``__post_init__``'s checks."""
        out = object.__new__(cls)
        for name, value in (("a", a), ("b", b), ("radii", radii), ("names", names)):
            object.__setattr__(out, name, value)
        return out

    @classmethod
    def from_joints(
        cls, joints: torch.Tensor, waist: torch.Tensor, body: HumanBodyConfig | None = None
    ) -> HumanCapsules:
        """Capsules of poses already on the MPC clock.

        Args:
            joints: ``(H, J, 3)`` world-frame forecast joints in :data:`FORECAST_JOINTS` order.
            waist: ``(3,)`` or ``(H, 3)`` world-frame waist (``WaistLBack``) position.
            body: radii and hand length.
        """
        body = body or HumanBodyConfig()
        _check_points("HumanCapsules.from_joints: joints", joints, (len(FORECAST_JOINTS), 3))
        if joints.ndim != 3:
            raise ValueError(
                f"HumanCapsules.from_joints: joints: expected (H, J, 3) (got {tuple(joints.shape)})"
            )
        _check_points("HumanCapsules.from_joints: waist", waist, (3,))
        h = joints.shape[0]
        waist = waist.to(joints).expand(h, 3)
        back = joints[:, FORECAST_JOINT_INDEX["BackTop"]]
        sh = joints[:, list(SHOULDER_INDICES)]
        el = joints[:, list(ELBOW_INDICES)]
        wr = joints[:, list(WRIST_INDICES)]
        forearm = wr - el
        direction = forearm / forearm.norm(dim=-1, keepdim=True).clamp(min=1e-6)
        hand_end = wr + body.hand_length * direction
        a = torch.stack((back, sh[:, 0], sh[:, 1], el[:, 0], el[:, 1], wr[:, 0], wr[:, 1]), dim=1)
        b = torch.stack(
            (waist, el[:, 0], el[:, 1], wr[:, 0], wr[:, 1], hand_end[:, 0], hand_end[:, 1]), dim=1
        )
        radii = torch.tensor(
            (
                body.torso_radius,
                body.upper_arm_radius,
                body.upper_arm_radius,
                body.forearm_radius,
                body.forearm_radius,
                body.hand_radius,
                body.hand_radius,
            ),
            device=joints.device,
            dtype=joints.dtype,
        )
        # Not checked again: a and b are the checked joints and waist (the hand's end a unit step
        # from the wrist), the radii a validated HumanBodyConfig's, the names the fixed ones.
        return cls._unchecked(a, b, radii, CAPSULE_NAMES)

    @classmethod
    def from_forecast(
        cls,
        forecast: torch.Tensor,
        waist: torch.Tensor,
        horizon: int,
        dt: float,
        body: HumanBodyConfig | None = None,
        rate: float = MODEL_RATE_HZ,
        current: torch.Tensor | None = None,
    ) -> HumanCapsules:
        """Capsules at each MPC step from a 25 Hz forecast.

        Args:
            forecast: ``(T_fut, J, 3)`` world-frame joints (add the waist position to a
                waist-relative forecast first), step ``k`` at ``(k + 1) / rate`` s.
            waist: ``(3,)`` world waist at the last observation, or ``(T_fut, 3)`` over the forecast.
            horizon: MPC steps ``H``; step ``h`` at ``(h + 1) * dt`` s.
            dt: MPC step, seconds.
            body: radii and hand length.
            rate: forecast rate, Hz.
            current: optional ``(J, 3)`` observed pose at time 0 (interpolation anchor).
        """
        joints = interpolate_to_horizon(forecast, horizon, dt, rate, current)
        if waist.ndim == 2:
            waist = interpolate_to_horizon(waist, horizon, dt, rate)
        return cls.from_joints(joints, waist, body)

    @classmethod
    def reach_spheres(
        cls,
        joints: torch.Tensor,
        horizon: int,
        body: HumanBodyConfig | None = None,
    ) -> HumanCapsules:
        """The WORST-case model: one sphere of arm-length radius at each shoulder, held still.

        Args:
            joints: ``(J, 3)`` world-frame current pose (shoulders, and elbows/wrists to measure
                the arm length when ``body.reach_radius`` is ``None``).
            horizon: MPC steps ``H`` (the spheres repeat at every step).
            body: ``reach_radius`` and ``hand_length``.
        """
        body = body or HumanBodyConfig()
        _check_points("HumanCapsules.reach_spheres: joints", joints, (len(FORECAST_JOINTS), 3))
        if joints.ndim != 2:
            raise ValueError(
                f"HumanCapsules.reach_spheres: joints: expected (J, 3) (got {tuple(joints.shape)})"
            )
        sh = joints[list(SHOULDER_INDICES)]
        if body.reach_radius is not None:
            radius = torch.full((2,), body.reach_radius, dtype=joints.dtype, device=joints.device)
        else:
            el = joints[list(ELBOW_INDICES)]
            wr = joints[list(WRIST_INDICES)]
            radius = (el - sh).norm(dim=-1) + (wr - el).norm(dim=-1) + body.hand_length
        centres = sh.unsqueeze(0).expand(horizon, 2, 3).contiguous()
        return cls(a=centres, b=centres.clone(), radii=radius, names=("left_reach", "right_reach"))
