"""Human occupancy as capsules, and the robot-sphere-to-capsule distance the MPC minimises over.

A forecast gives 7 upper-body joints ``(T_fut, J, 3)`` at 25 Hz; the torso, upper arms, forearms and
hands become capsules (segments with a radius). The planner scores ``K`` particles over ``H`` steps
at 50 Hz, so the capsules are first resampled to the MPC clock (:func:`interpolate_to_horizon`),
then the signed distance from every robot sphere to every capsule is reduced to one number per
particle and step. That distance dominates the MPC step, so :class:`SphereCapsuleDistance` has an
exact reference and a culled fast path that is exact wherever it matters (below a margin).

Forecast timing: forecast step ``k`` (0-based) is at ``(k + 1) / rate`` seconds after the last
observation; MPC step ``h`` is at ``(h + 1) * dt``. All positions are world-frame metres (the frame
of :class:`~manicast.robot.config.FrankaConfig`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import torch

from manicast.conventions import MODEL_RATE_HZ
from manicast.robot import _kernels
from manicast.robot.spheres import SphereModel
from manicast.skeleton import (
    ELBOW_INDICES,
    FORECAST_JOINT_INDEX,
    FORECAST_JOINTS,
    SHOULDER_INDICES,
    WRIST_INDICES,
)

logger = logging.getLogger(__name__)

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
        """A copy on ``device`` (and ``dtype``)."""
        dtype = dtype or self.a.dtype
        return HumanCapsules(
            a=self.a.to(device=device, dtype=dtype),
            b=self.b.to(device=device, dtype=dtype),
            radii=self.radii.to(device=device, dtype=dtype),
            names=self.names,
        )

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
        return cls(a=a, b=b, radii=radii, names=CAPSULE_NAMES)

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


def sphere_capsule_distance(
    centres: torch.Tensor,
    radii: torch.Tensor,
    a: torch.Tensor,
    b: torch.Tensor,
    capsule_radii: torch.Tensor,
) -> torch.Tensor:
    """Exact signed distance between spheres and capsules (surface to surface, < 0 = overlap).

    Args:
        centres: sphere centres ``(..., S, 3)``.
        radii: sphere radii ``(S,)``.
        a: capsule segment starts ``(..., C, 3)`` (broadcast against ``centres``' leading axes).
        b: capsule segment ends ``(..., C, 3)``.
        capsule_radii: ``(C,)``.

    Returns:
        ``(..., S, C)`` metres.
    """
    p = centres.unsqueeze(-2)  # (..., S, 1, 3)
    a = a.unsqueeze(-3)  # (..., 1, C, 3)
    u = b.unsqueeze(-3) - a
    ap = p - a
    uu = (u * u).sum(-1).clamp(min=1e-12)
    t = ((ap * u).sum(-1) / uu).clamp(0.0, 1.0)
    gap = ap - t.unsqueeze(-1) * u
    return gap.norm(dim=-1) - radii.unsqueeze(-1) - capsule_radii


def _bundle_bounds(soa: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Ball around each sphere's centres over all particles at each step.

    Args:
        soa: sphere centres in batch-last layout ``(S, 3, K, H)``.

    Returns:
        centres ``(H, S, 3)`` and radii ``(H, S)`` of balls that contain, for every step ``h``
        and sphere ``s``, the centre of sphere ``s`` of every particle (box centre, half diagonal).
    """
    lo, hi = torch.aminmax(soa, dim=2)  # (S, 3, H)
    centre = (lo + hi) * 0.5
    radius = (hi - lo).norm(dim=1) * 0.5
    return centre.permute(2, 0, 1), radius.t()


#: Distance backends: ``"auto"`` (numba on CPU when installed, else torch), ``"numba"``, ``"torch"``.
BACKENDS: tuple[str, ...] = ("auto", "numba", "torch")


def resolve_backend(backend: str, device: torch.device, owner: str) -> str:
    """The backend that runs for ``backend`` on ``device`` (``"numba"`` or ``"torch"``)."""
    if backend not in BACKENDS:
        raise ValueError(f"{owner}: backend: expected one of {BACKENDS} (got {backend!r})")
    if backend == "torch" or device.type != "cpu":
        return "torch"
    if not _kernels.AVAILABLE:
        if backend == "numba":
            raise ValueError(f"{owner}: backend: 'numba' asked for but numba is not installed")
        return "torch"
    return "numba"


#: Slack added to the cut-off of the culling tests so float rounding never culls a pair that is
#: closer than the margin (metres).
CULL_SLACK: float = 1e-5


class SphereCapsuleDistance:
    """Minimum signed distance from a robot sphere model to human capsules, per particle and step.

    Implementations:

    * :meth:`reference`: every sphere against every capsule, plain torch, exact.
    * :meth:`__call__` with the ``numba`` backend (CPU): one fused, vectorised pass (the reference's
      formula; products by ``1 / |b - a|^2`` instead of divisions, so results agree to float
      rounding), skipping the particle loop of (step, sphere, capsule) triples whose bound (below)
      is beyond ``margin``. ``margin=math.inf`` makes it exact everywhere.
    * :meth:`__call__` with the ``torch`` backend (GPU, or CPU without numba): MPPI particles at
      one step are close to each other, so for each step ``h`` and sphere ``s`` one ball bounds
      that sphere's centres over all ``K`` particles.
      Ball-to-capsule distances (``H x S x C`` numbers, independent of ``K``) give lower bounds;
      only (step, sphere, capsule) triples whose bound is below ``margin`` get exact distances,
      for all ``K`` particles at once.

    Guarantee of both fast paths, with ``d*`` the exact minimum of a particle and step: if
    ``d* < margin`` the result equals ``d*`` (the reference's arithmetic, up to float rounding);
    otherwise ``margin <= result <= d*``. So a cost that is flat beyond ``margin`` (a hinge, a
    barrier, a threshold) sees exact values. The fast path's time grows with the number of
    triples near the human (worst case: the reference's work plus the bounds).

    Args:
        model: the robot's sphere model (must match the spheres passed in).
        margin: cut-off distance, metres (at least the distance at which the cost starts).
        include_base: also use ``link0`` spheres (they never move; off by default so a human near
            the base does not mask the moving links).
        backend: one of :data:`BACKENDS`.
    """

    def __init__(
        self,
        model: SphereModel,
        margin: float = 0.3,
        include_base: bool = False,
        backend: str = "auto",
    ):
        resolve_backend(backend, torch.device("cpu"), "SphereCapsuleDistance")
        self.backend = backend
        if not margin > 0:
            raise ValueError(f"SphereCapsuleDistance: margin: must be positive or inf (got {margin!r})")
        self.model = model
        self.margin = float(margin)
        first = 0 if include_base else min(model.moving, default=model.num_spheres)
        if first >= model.num_spheres:
            raise ValueError(
                f"SphereCapsuleDistance: model {model.name!r}: no moving spheres (got {model.links!r})"
            )
        # link0 spheres come first (chain order), so the used spheres are one contiguous slice.
        self.used = slice(first, model.num_spheres)
        self._radii64 = torch.tensor(model.radii[first:], dtype=torch.float64)
        self._cache: dict[tuple[torch.device, torch.dtype], torch.Tensor] = {}

    def _radii(self, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
        key = (device, dtype)
        if key not in self._cache:
            self._cache[key] = self._radii64.to(device=device, dtype=dtype)
        return self._cache[key]

    def _check(self, spheres: torch.Tensor, capsules: HumanCapsules) -> tuple[int, int]:
        s = self.model.num_spheres
        if spheres.ndim != 4 or spheres.shape[2] != s or spheres.shape[3] != 3:
            raise ValueError(
                f"SphereCapsuleDistance: spheres: expected (K, H, {s}, 3) for sphere model "
                f"{self.model.name!r} (got {tuple(spheres.shape)})"
            )
        if spheres.shape[1] != capsules.horizon:
            raise ValueError(
                f"SphereCapsuleDistance: spheres: horizon {spheres.shape[1]} does not match the "
                f"capsules' horizon (got {capsules.horizon})"
            )
        return spheres.shape[0], spheres.shape[1]

    def pairwise(self, spheres: torch.Tensor, capsules: HumanCapsules) -> torch.Tensor:
        """Exact distance of every used sphere to every capsule ``(K, H, S_used, C)``, metres."""
        self._check(spheres, capsules)
        radii = self._radii(spheres.device, spheres.dtype)
        caps = capsules.to(spheres.device, spheres.dtype)
        centres = spheres[:, :, self.used].contiguous()  # broadcasting is slow on permuted views
        return sphere_capsule_distance(centres, radii, caps.a.unsqueeze(0), caps.b.unsqueeze(0), caps.radii)

    def reference(self, spheres: torch.Tensor, capsules: HumanCapsules, chunk: int = 64) -> torch.Tensor:
        """Exact minimum signed distance ``(K, H)`` (every pair; chunked over particles).

        Args:
            spheres: robot sphere centres ``(K, H, S, 3)``, world metres.
            capsules: human capsules with horizon ``H``.
            chunk: particles per chunk (bounds memory).
        """
        k, _ = self._check(spheres, capsules)
        out = [self.pairwise(spheres[i : i + chunk], capsules).amin(dim=(-2, -1)) for i in range(0, k, chunk)]
        return torch.cat(out, dim=0)

    def __call__(self, spheres: torch.Tensor, capsules: HumanCapsules) -> torch.Tensor:
        """Fast minimum signed distance ``(K, H)``, metres (see the class guarantee).

        Args:
            spheres: robot sphere centres ``(K, H, S, 3)``, world metres; the permuted view that
                :meth:`FrankaKinematics.forward` returns is used without a copy.
            capsules: human capsules with horizon ``H``.

        Returns:
            ``(K, H)`` metres (a transposed view; not differentiable on the numba backend).
        """
        k, h = self._check(spheres, capsules)
        radii = self._radii(spheres.device, spheres.dtype)
        caps = capsules.to(spheres.device, spheres.dtype)
        if resolve_backend(self.backend, spheres.device, "SphereCapsuleDistance") == "numba":
            u = caps.b - caps.a
            inv_uu = 1.0 / (u * u).sum(-1).clamp(min=1e-12)
            out = torch.empty(h, k, dtype=spheres.dtype)
            _kernels.capsule_min_distance(
                _kernels.as_numpy(spheres[:, :, self.used].permute(2, 3, 1, 0)),  # (S, 3, H, K)
                _kernels.as_numpy(radii),
                _kernels.as_numpy(caps.a),
                _kernels.as_numpy(u),
                _kernels.as_numpy(inv_uu),
                _kernels.as_numpy(caps.radii),
                self.margin,
                out.numpy(),
            )
            return out.t()
        soa = spheres[:, :, self.used].permute(2, 3, 0, 1)  # (S, 3, K, H)
        centre, spread = _bundle_bounds(soa)
        bound = sphere_capsule_distance(centre, radii, caps.a, caps.b, caps.radii)  # (H, S, C)
        bound = bound - spread.unsqueeze(-1)
        near = bound < self.margin + CULL_SLACK
        floor = torch.where(near, torch.full_like(bound, math.inf), bound).amin(dim=(1, 2))
        out = floor.unsqueeze(1).repeat(1, k)  # (H, K)
        h_idx, s_idx, c_idx = torch.nonzero(near, as_tuple=True)
        if h_idx.numel():
            p = soa[s_idx, :, :, h_idx]  # (M, 3, K)
            a = caps.a[h_idx, c_idx].unsqueeze(-1)  # (M, 3, 1)
            u = caps.b[h_idx, c_idx].unsqueeze(-1) - a
            ap = p - a
            uu = (u * u).sum(1).clamp(min=1e-12)
            t = ((ap * u).sum(1) / uu).clamp(0.0, 1.0)  # (M, K)
            gap = ap - t.unsqueeze(1) * u
            d = gap.norm(dim=1) - radii[s_idx].unsqueeze(1) - caps.radii[c_idx].unsqueeze(1)
            out.scatter_reduce_(0, h_idx.unsqueeze(1).expand_as(d), d, reduce="amin")
        return out.t()
