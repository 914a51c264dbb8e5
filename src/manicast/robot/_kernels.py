"""Fused CPU kernels (numba) for the MPC's distance terms; optional.

Plain torch evaluates the sphere-capsule distance as a dozen separate passes over a
``(K, H, S, C)`` block, which is what makes it slow on a CPU. These kernels do the whole reduction
in one pass with the particle axis ``K`` innermost and contiguous, so the compiler vectorises it
(batch-last layout ``(S, 3, H, K)``, the layout :class:`~manicast.robot.FrankaKinematics` produces
for ``(K, H, D)`` input). They compute the exact distance of every pair; no culling is needed.

If numba is not installed, :data:`AVAILABLE` is ``False`` and the callers fall back to torch.
"""

from __future__ import annotations

import logging

import numpy as np

logger = logging.getLogger(__name__)

try:  # numba is optional: the torch paths work without it
    import numba
except ImportError:  # pragma: no cover - depends on the environment
    numba = None

#: Whether the numba kernels can be used.
AVAILABLE: bool = numba is not None

if numba is not None:

    @numba.njit(fastmath=False, cache=True, nogil=True)
    def capsule_min_distance(spheres, radii, a, u, inv_uu, capsule_radii, out):  # noqa: D103
        # spheres (S, 3, H, K); radii (S,); a, u (H, C, 3); inv_uu (H, C); capsule_radii (C,);
        # out (H, K) <- min over s, c of |p - closest point on segment| - r_s - r_c.
        n_s = spheres.shape[0]
        n_h = spheres.shape[2]
        n_k = spheres.shape[3]
        n_c = a.shape[1]
        zero = out.dtype.type(0.0)
        one = out.dtype.type(1.0)
        for h in range(n_h):
            o = out[h]
            for k in range(n_k):
                o[k] = np.inf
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
                    for k in range(n_k):
                        dx = px[k] - ax
                        dy = py[k] - ay
                        dz = pz[k] - az
                        t = (dx * ux + dy * uy + dz * uz) * iu
                        t = min(max(t, zero), one)
                        gx = dx - t * ux
                        gy = dy - t * uy
                        gz = dz - t * uz
                        d = np.sqrt(gx * gx + gy * gy + gz * gz) - rr
                        o[k] = min(o[k], d)

    @numba.njit(fastmath=False, cache=True, nogil=True)
    def pair_min_distance(spheres, pair_i, pair_j, radius_sum, out):  # noqa: D103
        # spheres (S, 3, H, K); pair_i, pair_j (P,); radius_sum (P,); out (H, K)
        # <- min over pairs of |p_i - p_j| - r_i - r_j.
        n_h = spheres.shape[2]
        n_k = spheres.shape[3]
        n_p = pair_i.shape[0]
        for h in range(n_h):
            o = out[h]
            for k in range(n_k):
                o[k] = np.inf
            for p in range(n_p):
                i = pair_i[p]
                j = pair_j[p]
                xi = spheres[i, 0, h]
                yi = spheres[i, 1, h]
                zi = spheres[i, 2, h]
                xj = spheres[j, 0, h]
                yj = spheres[j, 1, h]
                zj = spheres[j, 2, h]
                rr = radius_sum[p]
                for k in range(n_k):
                    dx = xi[k] - xj[k]
                    dy = yi[k] - yj[k]
                    dz = zi[k] - zj[k]
                    d = np.sqrt(dx * dx + dy * dy + dz * dz) - rr
                    o[k] = min(o[k], d)
