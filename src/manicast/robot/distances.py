"""The robot-sphere-to-human-capsule distance the MPC minimises over, exact and culled.

The signed distance from every robot sphere to every capsule is reduced to one number per particle
and step. That distance dominates the MPC step, so :class:`SphereCapsuleDistance` has an exact
reference and a culled fast path that is exact wherever it matters (below a margin). Positions are
world-frame metres.
"""

from __future__ import annotations

import math

import torch

from manicast.robot import _kernels
from manicast.robot.human_model import HumanCapsules
from manicast.robot.spheres import SphereModel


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


#: Distance backends: ``"auto"`` (numba on the CPU when installed, else the culled torch path;
#: the dense torch path on a GPU), ``"numba"`` (CPU; the dense torch path on a GPU), ``"torch"``
#: (culled: per-step bounds pick the pairs to compute, which costs a device synchronisation on a
#: GPU) and ``"dense"`` (every pair, no synchronisation: the GPU path).
BACKENDS: tuple[str, ...] = ("auto", "numba", "torch", "dense")


def resolve_backend(backend: str, device: torch.device, owner: str) -> str:
    """The backend that runs for ``backend`` on ``device`` (``"numba"``, ``"torch"`` or ``"dense"``)."""
    if backend not in BACKENDS:
        raise ValueError(f"{owner}: backend: expected one of {BACKENDS} (got {backend!r})")
    if backend in ("torch", "dense"):
        return backend
    if device.type != "cpu":
        return "dense"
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
    * :meth:`__call__` with the ``dense`` backend (the GPU path): every pair, exact everywhere,
      with no host synchronisation.
    * :meth:`__call__` with the ``torch`` backend (CPU without numba): MPPI particles at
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
        backend = resolve_backend(self.backend, spheres.device, "SphereCapsuleDistance")
        if backend == "numba":
            return self._numba_min(spheres, radii, caps, k, h)
        if backend == "dense":
            return self._dense_min(spheres, radii, caps, k, h)
        return self._culled_min(spheres, radii, caps, k)

    def _dense_min(
        self, spheres: torch.Tensor, radii: torch.Tensor, caps: HumanCapsules, k: int, h: int
    ) -> torch.Tensor:
        """Every sphere against every capsule, no culling (exact everywhere): ``(K, H)`` metres."""
        if caps.num_capsules == 0:
            return torch.full((k, h), math.inf, dtype=spheres.dtype, device=spheres.device)
        centres = spheres[:, :, self.used]
        d = sphere_capsule_distance(centres, radii, caps.a.unsqueeze(0), caps.b.unsqueeze(0), caps.radii)
        return d.amin(dim=(-2, -1))

    def _numba_min(
        self, spheres: torch.Tensor, radii: torch.Tensor, caps: HumanCapsules, k: int, h: int
    ) -> torch.Tensor:
        """The fused numba pass (CPU): ``(K, H)`` metres, pairs beyond ``margin`` culled."""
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

    def _culled_min(
        self, spheres: torch.Tensor, radii: torch.Tensor, caps: HumanCapsules, k: int
    ) -> torch.Tensor:
        """The torch path: per-step bounding balls cull (step, sphere, capsule) triples; ``(K, H)`` metres."""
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
