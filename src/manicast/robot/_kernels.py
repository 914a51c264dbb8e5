"""Fused CPU kernels (numba) for the MPC's distance terms; optional.

Plain torch evaluates the sphere-capsule distance as a dozen separate passes over a
``(K, H, S, C)`` block, which is what makes it slow on a CPU. These kernels do the whole reduction
in one pass with the particle axis ``K`` innermost and contiguous, so the compiler vectorises it
(batch-last layout ``(S, 3, H, K)``, the layout :class:`~manicast.robot.FrankaKinematics` produces
for ``(K, H, D)`` input).

Culling, per step ``h``: the centres of sphere ``s`` over all particles lie in a ball (box centre,
half diagonal); when that ball is farther than ``margin`` from a capsule (or from the other
sphere's ball), the whole particle loop is skipped and the ball distance, a lower bound that is at
least ``margin``, stands in. So results are exact below ``margin`` and at least ``margin`` above;
``margin = inf`` computes every pair.

If numba is not installed, :data:`AVAILABLE` is ``False`` and the callers fall back to torch.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

numba: Any
try:  # numba is optional: the torch paths work without it
    import numba
except ImportError:  # pragma: no cover - depends on the environment
    numba = None

#: Whether the numba kernels can be used.
AVAILABLE: bool = numba is not None


def as_numpy(t: torch.Tensor) -> np.ndarray:
    """A C-contiguous NumPy view (or copy, if strided) of a CPU tensor, detached from autograd."""
    return t.detach().contiguous().numpy()


if numba is not None:

    @numba.njit(cache=True, nogil=True)
    def _bundle(spheres, h, centre, spread):
        # Ball around each sphere's centres over all particles at step h: box centre, half diagonal.
        n_s = spheres.shape[0]
        for s in range(n_s):
            total = 0.0
            for x in range(3):
                row = spheres[s, x, h]
                lo = row.min()
                hi = row.max()
                centre[s, x] = 0.5 * (lo + hi)
                total += (hi - lo) * (hi - lo)
            spread[s] = 0.5 * np.sqrt(total)

    @numba.njit(cache=True, nogil=True)
    def capsule_min_distance(spheres, radii, a, u, inv_uu, capsule_radii, margin, out):  # noqa: D103
        # spheres (S, 3, H, K); radii (S,); a, u (H, C, 3); inv_uu (H, C); capsule_radii (C,);
        # out (H, K) <- min over s, c of |p - closest point of segment| - r_s - r_c.
        n_s = spheres.shape[0]
        n_h = spheres.shape[2]
        n_k = spheres.shape[3]
        n_c = a.shape[1]
        zero = out.dtype.type(0.0)
        one = out.dtype.type(1.0)
        centre = np.empty((n_s, 3))
        spread = np.empty(n_s)
        for h in range(n_h):
            o = out[h]
            for k in range(n_k):
                o[k] = np.inf
            _bundle(spheres, h, centre, spread)
            floor = np.inf
            for s in range(n_s):
                px = spheres[s, 0, h]
                py = spheres[s, 1, h]
                pz = spheres[s, 2, h]
                for c in range(n_c):
                    rr = radii[s] + capsule_radii[c]
                    ax = a[h, c, 0]
                    ay = a[h, c, 1]
                    az = a[h, c, 2]
                    ux = u[h, c, 0]
                    uy = u[h, c, 1]
                    uz = u[h, c, 2]
                    iu = inv_uu[h, c]
                    # lower bound over all particles from the ball (float64)
                    bx = centre[s, 0] - ax
                    by = centre[s, 1] - ay
                    bz = centre[s, 2] - az
                    t = min(max((bx * ux + by * uy + bz * uz) * iu, 0.0), 1.0)
                    gx = bx - t * ux
                    gy = by - t * uy
                    gz = bz - t * uz
                    bound = np.sqrt(gx * gx + gy * gy + gz * gz) - rr - spread[s]
                    if bound >= margin + 1e-5:
                        floor = min(floor, bound)
                        continue
                    for k in range(n_k):
                        dx = px[k] - ax
                        dy = py[k] - ay
                        dz = pz[k] - az
                        tk = (dx * ux + dy * uy + dz * uz) * iu
                        tk = min(max(tk, zero), one)
                        ex = dx - tk * ux
                        ey = dy - tk * uy
                        ez = dz - tk * uz
                        d = np.sqrt(ex * ex + ey * ey + ez * ez) - rr
                        o[k] = min(o[k], d)
            for k in range(n_k):
                o[k] = min(o[k], floor)

    @numba.njit(cache=True, nogil=True)
    def pair_min_distance(spheres, pair_i, pair_j, radius_sum, margin, out):  # noqa: D103
        # spheres (S, 3, H, K); pair_i, pair_j (P,); radius_sum (P,); out (H, K)
        # <- min over pairs of |p_i - p_j| - r_i - r_j.
        n_s = spheres.shape[0]
        n_h = spheres.shape[2]
        n_k = spheres.shape[3]
        n_p = pair_i.shape[0]
        centre = np.empty((n_s, 3))
        spread = np.empty(n_s)
        for h in range(n_h):
            o = out[h]
            for k in range(n_k):
                o[k] = np.inf
            _bundle(spheres, h, centre, spread)
            floor = np.inf
            for p in range(n_p):
                i = pair_i[p]
                j = pair_j[p]
                rr = radius_sum[p]
                bx = centre[i, 0] - centre[j, 0]
                by = centre[i, 1] - centre[j, 1]
                bz = centre[i, 2] - centre[j, 2]
                bound = np.sqrt(bx * bx + by * by + bz * bz) - rr - spread[i] - spread[j]
                if bound >= margin + 1e-5:
                    floor = min(floor, bound)
                    continue
                xi = spheres[i, 0, h]
                yi = spheres[i, 1, h]
                zi = spheres[i, 2, h]
                xj = spheres[j, 0, h]
                yj = spheres[j, 1, h]
                zj = spheres[j, 2, h]
                for k in range(n_k):
                    dx = xi[k] - xj[k]
                    dy = yi[k] - yj[k]
                    dz = zi[k] - zj[k]
                    d = np.sqrt(dx * dx + dy * dy + dz * dz) - rr
                    o[k] = min(o[k], d)
            for k in range(n_k):
                o[k] = min(o[k], floor)
