"""Self-collision distance of the arm: minimum signed distance between spheres of distant links.

STORM learns this distance with a network (jointNERF); with spheres it is exact, and cheap with a
fused kernel. Pairs come from :attr:`SphereModel.self_collision_pairs`: the shoulder links against
the forearm, wrist and hand (:data:`~manicast.robot.spheres.SELF_COLLISION_LINK_PAIRS`).
"""

from __future__ import annotations

import math

import torch

from manicast.robot import _kernels
from manicast.robot.distances import CULL_SLACK, resolve_backend
from manicast.robot.spheres import SphereModel


class SelfCollisionDistance:
    """Minimum over checked sphere pairs of ``|c_i - c_j| - r_i - r_j`` (metres, < 0 = overlap).

    Both culled paths (:meth:`__call__`: a fused numba kernel on CPU when numba is installed, backend
    ``"numba"``; torch otherwise) bound each sphere's centres over all ``K``
    particles of a step by one ball, so
    ``|m_i - m_j| - rho_i - rho_j - r_i - r_j`` lower-bounds the pair's
    distance for every particle; only (step, pair) combinations whose bound is below ``margin``
    get exact distances. Guarantee, with ``d*`` the exact minimum: ``result == d*`` when
    ``d* < margin`` (up to float rounding), else ``margin <= result <= d*``.

    Args:
        model: the robot's sphere model (must match the spheres passed in).
        margin: cut-off distance of the fast paths, metres (``math.inf``: exact everywhere).
        backend: one of :data:`~manicast.robot.distances.BACKENDS` (on a GPU ``"auto"`` is
            ``"dense"``: every pair, exact, no host synchronisation).
    """

    def __init__(self, model: SphereModel, margin: float = 0.1, backend: str = "auto"):
        resolve_backend(backend, torch.device("cpu"), "SelfCollisionDistance")
        self.backend = backend
        if not margin > 0:
            raise ValueError(f"SelfCollisionDistance: margin: must be positive or inf (got {margin!r})")
        pairs = model.self_collision_pairs
        if not pairs:
            raise ValueError(
                f"SelfCollisionDistance: model {model.name!r}: no sphere pairs to check (got "
                f"{model.num_spheres} spheres)"
            )
        self.model = model
        self.margin = float(margin)
        self.pairs = pairs
        radii = torch.tensor(model.radii, dtype=torch.float64)
        self._pair_i = torch.tensor([i for i, _ in pairs])
        self._pair_j = torch.tensor([j for _, j in pairs])
        self._rsum64 = radii[self._pair_i] + radii[self._pair_j]
        self._cache: dict[tuple[torch.device, torch.dtype], tuple[torch.Tensor, ...]] = {}

    @property
    def num_pairs(self) -> int:
        """Number of checked sphere pairs ``P``."""
        return len(self.pairs)

    def _constants(self, device: torch.device, dtype: torch.dtype) -> tuple[torch.Tensor, ...]:
        key = (device, dtype)
        if key not in self._cache:
            self._cache[key] = (
                self._pair_i.to(device),
                self._pair_j.to(device),
                self._rsum64.to(device=device, dtype=dtype),
            )
        return self._cache[key]

    def _check(self, spheres: torch.Tensor, batched: bool) -> None:
        s = self.model.num_spheres
        ok = spheres.ndim == 4 if batched else spheres.ndim >= 2
        if not ok or spheres.shape[-2] != s or spheres.shape[-1] != 3:
            want = f"(K, H, {s}, 3)" if batched else f"(..., {s}, 3)"
            raise ValueError(
                f"SelfCollisionDistance: spheres: expected {want} for sphere model "
                f"{self.model.name!r} (got {tuple(spheres.shape)})"
            )

    def pairwise(self, spheres: torch.Tensor) -> torch.Tensor:
        """Exact signed distance of every checked pair ``(..., P)``, metres.

        Args:
            spheres: sphere centres ``(..., S, 3)``, metres.
        """
        self._check(spheres, batched=False)
        pi, pj, rsum = self._constants(spheres.device, spheres.dtype)
        return (spheres[..., pi, :] - spheres[..., pj, :]).norm(dim=-1) - rsum

    def reference(self, spheres: torch.Tensor, chunk: int = 2048) -> torch.Tensor:
        """Exact minimum over every checked pair ``(...)``, metres (chunked to bound memory).

        Args:
            spheres: sphere centres ``(..., S, 3)`` (e.g. ``(K, H, S, 3)``), metres.
            chunk: configurations per chunk.
        """
        self._check(spheres, batched=False)
        lead = spheres.shape[:-2]
        flat = spheres.reshape(-1, *spheres.shape[-2:])
        out = [
            self.pairwise(flat[i : i + chunk].contiguous()).amin(dim=-1) for i in range(0, len(flat), chunk)
        ]
        return torch.cat(out).reshape(lead)

    def __call__(self, spheres: torch.Tensor) -> torch.Tensor:
        """Fast minimum signed distance ``(K, H)``, metres; see the class guarantee.

        Args:
            spheres: sphere centres ``(K, H, S, 3)``, metres (particles x steps; a plain batch
                can be passed as ``(N, 1, S, 3)``).
        """
        self._check(spheres, batched=True)
        k, h = spheres.shape[0], spheres.shape[1]
        pi, pj, rsum = self._constants(spheres.device, spheres.dtype)
        backend = resolve_backend(self.backend, spheres.device, "SelfCollisionDistance")
        if backend == "dense":  # every pair, no host synchronisation (the GPU path)
            return self.pairwise(spheres).amin(dim=-1)
        if backend == "numba":
            out = torch.empty(h, k, dtype=spheres.dtype)
            _kernels.pair_min_distance(
                _kernels.as_numpy(spheres.permute(2, 3, 1, 0)),  # (S, 3, H, K)
                _kernels.as_numpy(pi),
                _kernels.as_numpy(pj),
                _kernels.as_numpy(rsum),
                self.margin,
                out.numpy(),
            )
            return out.t()
        soa = spheres.permute(2, 3, 0, 1)  # (S, 3, K, H)
        lo, hi = torch.aminmax(soa, dim=2)  # (S, 3, H)
        centre = (lo + hi) * 0.5
        spread = (hi - lo).norm(dim=1) * 0.5  # (S, H)
        bound = (centre[pi] - centre[pj]).norm(dim=1) - spread[pi] - spread[pj]
        bound = bound - rsum.unsqueeze(1)  # (P, H)
        near = bound < self.margin + CULL_SLACK
        floor = torch.where(near, torch.full_like(bound, math.inf), bound).amin(dim=0)  # (H,)
        out = floor.unsqueeze(1).repeat(1, k)  # (H, K)
        p_idx, h_idx = torch.nonzero(near, as_tuple=True)
        if p_idx.numel():
            d = (soa[pi[p_idx], :, :, h_idx] - soa[pj[p_idx], :, :, h_idx]).norm(dim=1)
            d = d - rsum[p_idx].unsqueeze(1)  # (M, K)
            out.scatter_reduce_(0, h_idx.unsqueeze(1).expand_as(d), d, reduce="amin")
        return out.t()
