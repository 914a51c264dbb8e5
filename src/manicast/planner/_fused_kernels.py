"""Fused numba kernels of the arm rollout: integration, then kinematics and cost terms per step.

Used by :class:`~manicast.planner.fused.FusedArmRollout` on the CPU; the torch rollout
(:class:`~manicast.planner.rollout.ArmRollout`) is the reference and the path on CUDA.

Layout: every per-particle quantity is batch-last, ``(H, D, K)`` or ``(F, 12, K)``, so each inner
loop runs over the particles ``K`` with unit stride and the compiler vectorises it. One call of
:func:`step_costs` does, for every horizon step ``h``: the forward kinematics of the ``K``
configurations (frames kept in a small scratch block), the end-effector pose, the goal-pose,
stop, joint-bound, joint-velocity and manipulability terms, and the self- and human-collision
hinges. Collision pairs are culled per step with a conservative bound: the origins of one link's
frame over all ``K`` particles lie in a ball (box centre, half diagonal), and every sphere of that
link lies within ``rho`` (centre distance plus radius) of its origin, so
``|m_a - m_b| - spread_a - spread_b - rho_a - rho_b`` lower-bounds every sphere-pair distance of
the two links at that step (a point-to-segment distance likewise for a capsule). A group whose
bound is at least the hinge's threshold (plus :data:`SLACK`) contributes exactly zero cost and is
skipped; the others are computed exactly. The hinge values are therefore the reference's.

Float32 throughout, except the running sums of the integration, which are accumulated in float64
and rounded at each step as torch's CPU ``cumsum`` does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

numba: Any
try:  # numba is optional: the torch rollout works without it
    import numba
except ImportError:  # pragma: no cover - depends on the environment
    numba = None

#: Whether the fused kernels can be used.
AVAILABLE: bool = numba is not None

#: Metres added to every culling threshold so float32 rounding (of the frames' rotation, of the
#: box) never culls a group that is closer than the threshold.
SLACK: float = 1e-4

#: Slots of the fused terms in the ``costs`` output of :func:`step_costs`.
STOP, JOINT_BOUNDS, MANIPULABILITY, SELF_COLLISION, HUMAN_COLLISION, GOAL_POSE, JOINT_VELOCITY = range(7)
NUM_SLOTS: int = 7
#: Number of frames of :data:`~manicast.robot.config.LINK_NAMES` (base, 7 joints, flange, hand, TCP).
NUM_FRAMES: int = 11

if numba is not None:
    _jit = numba.njit(cache=True, nogil=True, fastmath=True, error_model="numpy")

    @_jit
    def integrate(actions, q0, qd0, dt, q_min, q_max, v_max, a_max, q, qd, qdd):  # noqa: D103
        # actions (H, D, K) commanded accelerations; q0, qd0 (D,); dt (H,); limits (D,);
        # outputs q, qd, qdd (H, D, K). Same arithmetic as ArmRollout.integrate.
        n_h, n_d, n_k = actions.shape
        sv = np.empty(n_k, np.float64)
        sq = np.empty(n_k, np.float64)
        prev = np.empty(n_k, np.float32)
        for d in range(n_d):
            amax = a_max[d]
            vmax = v_max[d]
            lo = q_min[d]
            hi = q_max[d]
            v0 = qd0[d]
            p0 = q0[d]
            for k in range(n_k):
                sv[k] = 0.0
                sq[k] = 0.0
                prev[k] = v0
            for h in range(n_h):
                t = dt[h]
                a_row = actions[h, d]
                q_row = q[h, d]
                v_row = qd[h, d]
                acc_row = qdd[h, d]
                for k in range(n_k):
                    acc = max(min(a_row[k], amax), -amax)
                    sv[k] += acc * t
                    v = v0 + np.float32(sv[k])
                    v = max(min(v, vmax), -vmax)
                    sq[k] += v * t
                    p = p0 + np.float32(sq[k])
                    q_row[k] = max(min(p, hi), lo)
                    v_row[k] = v
                    acc_row[k] = (v - prev[k]) / t
                    prev[k] = v

    @_jit
    def _bundle(fr, f, centre, out_spread, n_k):
        # Ball (box centre, half diagonal) around the origins of frame f over the K particles.
        total = np.float32(0.0)
        for x in range(3):
            row = fr[f, 9 + x]
            lo = row[0]
            hi = row[0]
            for k in range(n_k):
                lo = min(lo, row[k])
                hi = max(hi, row[k])
            centre[x] = np.float32(0.5) * (lo + hi)
            total += (hi - lo) * (hi - lo)
        out_spread[f] = np.float32(0.5) * np.sqrt(total)

    @_jit
    def _sphere_centres(fr, frames, centres, first, stop, out, n_k):
        # Centres (S, 3, K) of spheres first..stop-1: p + cx x + cy y + cz z of their frames.
        for s in range(first, stop):
            f = frames[s]
            cx = centres[s, 0]
            cy = centres[s, 1]
            cz = centres[s, 2]
            for c in range(3):
                xr = fr[f, c]
                yr = fr[f, 3 + c]
                zr = fr[f, 6 + c]
                pr = fr[f, 9 + c]
                o = out[s, c]
                for k in range(n_k):
                    o[k] = cx * xr[k] + cy * yr[k] + cz * zr[k] + pr[k]

    @_jit
    def step_costs(  # noqa: D103, PLR0913
        q,
        qd,
        sin_q,
        cos_q,
        base,
        dh_a,
        dh_d,
        swap,
        hand,
        weights,
        params,
        allowed,
        q_low,
        q_high,
        v_high,
        goal,
        sc_frames,
        sc_centres,
        sc_group,
        sc_pair_i,
        sc_pair_j,
        sc_rsum,
        sc_rho,
        sc_span,
        hc_frames,
        hc_centres,
        hc_radii,
        hc_group,
        hc_rho,
        caps_a,
        caps_u,
        caps_inv,
        caps_r,
        costs,
        ee,
        spheres_out,
        fr,
        scratch,
        sc_buf,
        hc_buf,
    ):
        # q, qd, sin_q, cos_q (H, D, K); base (12,) base frame (x, y, z axes, origin);
        # dh_a, dh_d (8,); swap (8, 4) the RotX(alpha) map of (y, z); hand (3,) cos, sin of the
        # hand yaw and the TCP offset; weights (7,) per slot (0: skip); params (8,): goal
        # position and orientation weights, has-goal, has-rotation, manipulability threshold,
        # self-collision threshold, human margin, write-spheres flag; allowed (H,) stop speeds;
        # q_low, q_high, v_high (D,); goal (12,) position then rotation (row-major).
        # sc_*: self-collision sphere model (frames (S,), centres (S, 3)), link-pair groups
        # (G, 4: frame a, frame b, first pair, stop pair), pairs (P,) and radius sums, rho (F,),
        # span (F, 2) the model's sphere index range of each frame.
        # hc_*: the rollout's sphere model (frames, centres, radii (S,)), link groups (L, 3:
        # frame, first sphere, stop sphere) of the spheres the human term uses, rho (F,).
        # caps_a, caps_u (H, C, 3) capsule starts and b - a; caps_inv (H, C); caps_r (C,).
        # Outputs: costs (7, H, K) weighted per-step costs; ee (H, 12, K) TCP position then
        # rotation (row-major, columns the TCP axes); spheres_out (S, 3, H, K) the rollout
        # model's centres when params[7] != 0. Scratch: fr (11, 12, K), scratch (6 D + 26, K):
        # Jacobian rows, Gram/Cholesky rows, value, singular flag, gap, clearance, velocity excess;
        # sc_buf (S_sc, 3, K), hc_buf (S_hc, 3, K).
        n_h, n_d, n_k = q.shape
        zero = np.float32(0.0)
        one = np.float32(1.0)
        two = np.float32(2.0)
        inf = np.float32(np.inf)
        slack = np.float32(SLACK)
        w_stop = weights[0]
        w_bounds = weights[1]
        w_manip = weights[2]
        w_self = weights[3]
        w_human = weights[4]
        w_goal = weights[5]
        w_vel = weights[6]
        pos_w = params[0]
        rot_w = params[1]
        has_goal = params[2] != 0.0
        has_rot = params[3] != 0.0
        m_thr = params[4]
        sc_thr = params[5]
        h_margin = params[6]
        write_spheres = params[7] != 0.0
        n_frames = fr.shape[0]
        n_c = caps_a.shape[1]
        centre = np.empty((n_frames, 3), np.float32)
        spread = np.zeros(n_frames, np.float32)
        sc_done = np.zeros(n_frames, np.bool_)
        hc_done = np.zeros(n_frames, np.bool_)
        for r in range(12):
            for k in range(n_k):
                fr[0, r, k] = base[r]
        for x in range(3):
            centre[0, x] = base[9 + x]
        for h in range(n_h):
            # ---- forward kinematics: seven joints, then the flange
            for i in range(8):
                src = fr[i]
                dst = fr[i + 1]
                a = dh_a[i]
                d = dh_d[i]
                yy = swap[i, 0]
                yz = swap[i, 1]
                zy = swap[i, 2]
                zz = swap[i, 3]
                rot = i < n_d
                s_row = sin_q[h, min(i, n_d - 1)]
                c_row = cos_q[h, min(i, n_d - 1)]
                for k in range(n_k):
                    for c in range(3):
                        x = src[c, k]
                        y = src[3 + c, k]
                        z = src[6 + c, k]
                        p = src[9 + c, k] + a * x
                        ny = yy * y + yz * z
                        nz = zy * y + zz * z
                        if rot:
                            cq = c_row[k]
                            sq = s_row[k]
                            dst[c, k] = cq * x + sq * ny
                            dst[3 + c, k] = cq * ny - sq * x
                        else:
                            dst[c, k] = x
                            dst[3 + c, k] = ny
                        dst[6 + c, k] = nz
                        dst[9 + c, k] = p + d * nz
            # hand (fixed yaw of the flange) and TCP (along the hand's z axis)
            ch = hand[0]
            sh = hand[1]
            tcp = hand[2]
            fl = fr[8]
            hd = fr[9]
            tp = fr[10]
            for k in range(n_k):
                for c in range(3):
                    x = fl[c, k]
                    y = fl[3 + c, k]
                    z = fl[6 + c, k]
                    p = fl[9 + c, k]
                    xh = x * ch + sh * y
                    yh = y * ch - sh * x
                    hd[c, k] = xh
                    hd[3 + c, k] = yh
                    hd[6 + c, k] = z
                    hd[9 + c, k] = p
                    tp[c, k] = xh
                    tp[3 + c, k] = yh
                    tp[6 + c, k] = z
                    tp[9 + c, k] = p + tcp * z
            e = ee[h]
            for k in range(n_k):
                for c in range(3):
                    e[c, k] = tp[9 + c, k]
                    e[3 + 3 * c, k] = tp[c, k]
                    e[4 + 3 * c, k] = tp[3 + c, k]
                    e[5 + 3 * c, k] = tp[6 + c, k]
            # ---- goal pose: position distance and orientation error
            if w_goal != 0.0 and has_goal:
                out = costs[5, h]
                gx = goal[0]
                gy = goal[1]
                gz = goal[2]
                for k in range(n_k):
                    dx = tp[9, k] - gx
                    dy = tp[10, k] - gy
                    dz = tp[11, k] - gz
                    cost = pos_w * np.sqrt(dx * dx + dy * dy + dz * dz)
                    if has_rot:
                        err = zero
                        for ax in range(3):
                            cosine = zero
                            for c in range(3):
                                cosine += tp[3 * ax + c, k] * goal[3 + 3 * c + ax]
                            err += np.sqrt(max(two - two * cosine, zero))
                        cost = cost + rot_w * err
                    out[k] = w_goal * cost
            # ---- joint-state terms: stop, joint bounds, joint velocity (sums over joints in order)
            lim = allowed[h]
            st_row = costs[0, h]
            jb_row = costs[1, h]
            jv_row = costs[6, h]
            over_v = scratch[6 * n_d + 24]
            for k in range(n_k):
                st_row[k] = zero
                jb_row[k] = zero
                jv_row[k] = zero
                over_v[k] = zero
            for d in range(n_d):
                v_row = qd[h, d]
                p_row = q[h, d]
                qh = q_high[d]
                ql = q_low[d]
                vh = v_high[d]
                for k in range(n_k):
                    v = v_row[k]
                    speed = abs(v)
                    ex = max(speed - lim, zero)
                    st_row[k] += ex * ex
                    jv_row[k] += v * v
                for k in range(n_k):
                    p = p_row[k]
                    oq = max(p - qh, zero) + max(ql - p, zero)
                    jb_row[k] += oq * oq
                for k in range(n_k):
                    ov = max(abs(v_row[k]) - vh, zero)
                    over_v[k] += ov * ov
            for k in range(n_k):
                st_row[k] = w_stop * st_row[k]
                jb_row[k] = w_bounds * np.sqrt(jb_row[k] + over_v[k])
                jv_row[k] = w_vel * jv_row[k]
            # ---- manipulability sqrt(det(J J^T)) by an element-wise Cholesky
            if w_manip != 0.0:
                # Jacobian rows 0-41 (row r, joint j at 7 r + j): z_j x (p_tcp - p_j), then z_j
                for j in range(n_d):
                    zf = fr[j + 1]
                    for c in range(3):
                        c1 = (c + 1) % 3
                        c2 = (c + 2) % 3
                        lin = scratch[c * n_d + j]
                        ang = scratch[(3 + c) * n_d + j]
                        for k in range(n_k):
                            lin[k] = zf[6 + c1, k] * (tp[9 + c2, k] - zf[9 + c2, k]) - zf[6 + c2, k] * (
                                tp[9 + c1, k] - zf[9 + c1, k]
                            )
                            ang[k] = zf[6 + c, k]
                # Gram matrix J J^T, lower triangle row-major in rows 42-62
                g0 = 6 * n_d
                idx = g0
                for r in range(6):
                    for c in range(r + 1):
                        g = scratch[idx]
                        for k in range(n_k):
                            g[k] = zero
                        for j in range(n_d):
                            jr = scratch[r * n_d + j]
                            jc = scratch[c * n_d + j]
                            for k in range(n_k):
                                g[k] += jr[k] * jc[k]
                        idx += 1
                tiny = np.float32(np.finfo(np.float32).tiny)
                value = scratch[g0 + 21]
                singular = scratch[g0 + 25]
                for k in range(n_k):
                    value[k] = one
                    singular[k] = zero
                # the Gram rows are overwritten in place by the Cholesky factor
                for j in range(6):
                    jj = g0 + j * (j + 1) // 2 + j
                    piv = scratch[jj]
                    for m in range(j):
                        ljm = scratch[g0 + j * (j + 1) // 2 + m]
                        for k in range(n_k):
                            piv[k] -= ljm[k] * ljm[k]
                    for k in range(n_k):
                        acc = piv[k]
                        singular[k] = singular[k] + (one if acc <= zero else zero)  # no masked store
                        diag = np.sqrt(max(acc, tiny))
                        value[k] = value[k] * diag
                        piv[k] = diag
                    for i in range(j + 1, 6):
                        row = scratch[g0 + i * (i + 1) // 2 + j]
                        for m in range(j):
                            lim_ = scratch[g0 + i * (i + 1) // 2 + m]
                            ljm = scratch[g0 + j * (j + 1) // 2 + m]
                            for k in range(n_k):
                                row[k] -= lim_[k] * ljm[k]
                        for k in range(n_k):
                            row[k] = row[k] * (one / piv[k])
                out = costs[2, h]
                for k in range(n_k):
                    m = zero if singular[k] != zero else value[k]
                    out[k] = w_manip * ((m_thr - min(m, m_thr)) / m_thr)
            # ---- culling balls around the frame origins (frames that carry spheres)
            for f in range(1, n_frames):
                sc_done[f] = False
                hc_done[f] = False
                _bundle(fr, f, centre[f], spread, n_k)
            # ---- self-collision hinge
            if w_self != 0.0:
                # running minimum over pairs, ping-ponged between two rows: an in-place
                # ``min`` becomes a masked store, which is slow on some CPUs (AMD Zen)
                cur = 6 * n_d + 22
                gap = scratch[cur]
                for k in range(n_k):
                    gap[k] = inf
                for g in range(sc_group.shape[0]):
                    fa = sc_group[g, 0]
                    fb = sc_group[g, 1]
                    bx = centre[fa, 0] - centre[fb, 0]
                    by = centre[fa, 1] - centre[fb, 1]
                    bz = centre[fa, 2] - centre[fb, 2]
                    bound = np.sqrt(bx * bx + by * by + bz * bz) - spread[fa] - spread[fb]
                    if bound - sc_rho[fa] - sc_rho[fb] >= sc_thr + slack:
                        continue
                    for f in (fa, fb):
                        if not sc_done[f]:
                            _sphere_centres(fr, sc_frames, sc_centres, sc_span[f, 0], sc_span[f, 1], sc_buf, n_k)
                            sc_done[f] = True
                    for pidx in range(sc_group[g, 2], sc_group[g, 3]):
                        i = sc_pair_i[pidx]
                        j = sc_pair_j[pidx]
                        rs = sc_rsum[pidx]
                        xi = sc_buf[i, 0]
                        yi = sc_buf[i, 1]
                        zi = sc_buf[i, 2]
                        xj = sc_buf[j, 0]
                        yj = sc_buf[j, 1]
                        zj = sc_buf[j, 2]
                        src = scratch[cur]
                        cur = (6 * n_d + 45) - cur
                        dst = scratch[cur]
                        for k in range(n_k):
                            dx = xi[k] - xj[k]
                            dy = yi[k] - yj[k]
                            dz = zi[k] - zj[k]
                            dst[k] = min(src[k], np.sqrt(dx * dx + dy * dy + dz * dz) - rs)
                gap = scratch[cur]
                out = costs[3, h]
                for k in range(n_k):
                    out[k] = w_self * max(sc_thr - gap[k], zero)
            # ---- human-collision hinge
            if write_spheres:
                for f in range(n_frames):
                    hc_done[f] = False
                _sphere_centres(fr, hc_frames, hc_centres, 0, hc_frames.shape[0], hc_buf, n_k)
                for s in range(hc_frames.shape[0]):
                    hc_done[hc_frames[s]] = True
                    for c in range(3):
                        for k in range(n_k):
                            spheres_out[s, c, h, k] = hc_buf[s, c, k]
            if w_human != 0.0 and n_c > 0:
                cur = 6 * n_d + 22
                clr = scratch[cur]
                for k in range(n_k):
                    clr[k] = inf
                for g in range(hc_group.shape[0]):
                    f = hc_group[g, 0]
                    for cap in range(n_c):
                        ax = caps_a[h, cap, 0]
                        ay = caps_a[h, cap, 1]
                        az = caps_a[h, cap, 2]
                        ux = caps_u[h, cap, 0]
                        uy = caps_u[h, cap, 1]
                        uz = caps_u[h, cap, 2]
                        iu = caps_inv[h, cap]
                        rc = caps_r[cap]
                        bx = centre[f, 0] - ax
                        by = centre[f, 1] - ay
                        bz = centre[f, 2] - az
                        t = min(max((bx * ux + by * uy + bz * uz) * iu, zero), one)
                        gx = bx - t * ux
                        gy = by - t * uy
                        gz = bz - t * uz
                        bound = np.sqrt(gx * gx + gy * gy + gz * gz) - spread[f] - hc_rho[f] - rc
                        if bound >= h_margin + slack:
                            continue
                        if not hc_done[f]:
                            _sphere_centres(fr, hc_frames, hc_centres, hc_group[g, 1], hc_group[g, 2], hc_buf, n_k)
                            hc_done[f] = True
                        for s in range(hc_group[g, 1], hc_group[g, 2]):
                            rs = hc_radii[s]
                            px = hc_buf[s, 0]
                            py = hc_buf[s, 1]
                            pz = hc_buf[s, 2]
                            src = scratch[cur]
                            cur = (6 * n_d + 45) - cur
                            dst = scratch[cur]
                            for k in range(n_k):
                                dx = px[k] - ax
                                dy = py[k] - ay
                                dz = pz[k] - az
                                tk = min(max((dx * ux + dy * uy + dz * uz) * iu, zero), one)
                                ex = dx - tk * ux
                                ey = dy - tk * uy
                                ez = dz - tk * uz
                                dst[k] = min(src[k], np.sqrt(ex * ex + ey * ey + ez * ez) - rs - rc)
                clr = scratch[cur]
                out = costs[4, h]
                for k in range(n_k):
                    out[k] = w_human * max(h_margin - clr[k], zero)
