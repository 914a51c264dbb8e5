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

import os
import threading
from typing import Any

import numpy as np

numba: Any
try:  # numba is optional: the torch rollout works without it
    import numba
except ImportError:  # pragma: no cover - depends on the environment
    numba = None

#: Whether the fused kernels can be used.
AVAILABLE: bool = numba is not None

#: Held around every call of a parallel kernel: numba's workqueue threading layer (the one it falls
#: back to without OpenMP or TBB) must not be entered by two threads at once, it aborts the process.
PARALLEL_LOCK = threading.Lock()

#: Whether this process has run a parallel kernel (its threading layer's threads exist), and
#: whether it is a child forked after that: GNU OpenMP, numba's usual layer on Linux, does not
#: survive a fork (numba terminates a child that starts a parallel region), so such a child runs
#: the ranges one after another (:func:`parallel_allowed`).
_state = {"launched": False, "forked_after_launch": False}


def _after_fork_in_child() -> None:
    _state["forked_after_launch"] = _state["launched"]


os.register_at_fork(after_in_child=_after_fork_in_child)


def parallel_allowed() -> bool:
    """Whether a parallel kernel may run here (not in a child forked after one ran); marks it run."""
    if _state["forked_after_launch"]:
        return False
    _state["launched"] = True
    return True


#: Metres added to every culling threshold so float32 rounding (of the frames' rotation, of the
#: box) never culls a group that is closer than the threshold.
SLACK: float = 1e-4

#: Slots of the fused terms in the ``costs`` output of :func:`step_costs` (row 7: their total).
STOP, JOINT_BOUNDS, MANIPULABILITY, SELF_COLLISION, HUMAN_COLLISION, GOAL_POSE, JOINT_VELOCITY = range(7)
NUM_SLOTS: int = 7
TOTAL: int = 7
#: LLVM fast-math flags of the kernels: reassociation, contraction (FMA), no signed zeros,
#: approximate reciprocals and functions; not "nnan"/"ninf", so inf and NaN keep their meaning.
_FASTMATH: set[str] = {"nsz", "arcp", "contract", "afn", "reassoc"}
#: Number of frames of :data:`~manicast.robot.config.LINK_NAMES` (base, 7 joints, flange, hand, TCP).
NUM_FRAMES: int = 11

if numba is not None:
    # fast-math without "nnan"/"ninf": the kernels use inf (empty minima) and must pass NaN on
    _jit = numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, error_model="numpy")

    # A note on style: an in-place running ``min``/``max`` (``a[k] = min(a[k], x)``) compiles to
    # a masked store, which is slow on some CPUs (AMD Zen); running minima below are ping-ponged
    # between two rows instead, and flags are accumulated by addition.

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
    def _ball(xr, yr, zr, centre, n_k):
        # Ball (box centre, half diagonal) around the points (xr[k], yr[k], zr[k]); returns radius.
        total = np.float32(0.0)
        for c in range(3):
            row = xr if c == 0 else (yr if c == 1 else zr)
            lo = row[0]
            hi = row[0]
            for k in range(n_k):
                lo = min(lo, row[k])
                hi = max(hi, row[k])
            centre[c] = np.float32(0.5) * (lo + hi)
            total += (hi - lo) * (hi - lo)
        return np.float32(0.5) * np.sqrt(total)

    @_jit
    def _spheres_of(fr, frames, centres, first, stop, out, ball_c, ball_r, n_k):
        # Centres out (S, 3, K) of spheres first..stop-1 (p + cx x + cy y + cz z of their frame)
        # and the ball around each sphere's centres over the particles.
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
            ball_r[s] = _ball(out[s, 0], out[s, 1], out[s, 2], ball_c[s], n_k)

    @_jit
    def _forward(fr, sin_h, cos_h, dh_a, dh_d, swap, hand, n_k):
        # Frames fr[1..10] (12 rows each: x, y, z axes, origin) from the base fr[0] and the
        # joint angles' sines and cosines (D, K) of one step. As FrankaKinematics._frames.
        n_d = sin_h.shape[0]
        for i in range(n_d + 1):  # joints, then the fixed flange
            src = fr[i]
            dst = fr[i + 1]
            a = dh_a[i]
            d = dh_d[i]
            yy = swap[i, 0]
            yz = swap[i, 1]
            zy = swap[i, 2]
            zz = swap[i, 3]
            j = min(i, n_d - 1)
            s_row = sin_h[j]
            c_row = cos_h[j]
            rotate = i < n_d
            for k in range(n_k):
                cq = c_row[k] if rotate else np.float32(1.0)
                sq = s_row[k] if rotate else np.float32(0.0)
                for c in range(3):
                    x = src[c, k]
                    y = src[3 + c, k]
                    z = src[6 + c, k]
                    ny = yy * y + yz * z
                    nz = zy * y + zz * z
                    dst[c, k] = cq * x + sq * ny
                    dst[3 + c, k] = cq * ny - sq * x
                    dst[6 + c, k] = nz
                    dst[9 + c, k] = (src[9 + c, k] + a * x) + d * nz
        ch = hand[0]
        sh = hand[1]
        tcp = hand[2]
        fl = fr[n_d + 1]
        hd = fr[n_d + 2]
        tp = fr[n_d + 3]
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

    @_jit
    def _pose(tp, e, goal, w_goal, pos_w, rot_w, has_rot, out, n_k):
        # TCP pose into e (12, K): position, then the rotation row-major (columns: the axes);
        # the weighted goal-pose cost into out (K,) when w_goal != 0.
        for k in range(n_k):
            for c in range(3):
                e[c, k] = tp[9 + c, k]
                e[3 + 3 * c, k] = tp[c, k]
                e[4 + 3 * c, k] = tp[3 + c, k]
                e[5 + 3 * c, k] = tp[6 + c, k]
        if w_goal == 0.0:
            return
        zero = np.float32(0.0)
        two = np.float32(2.0)
        for k in range(n_k):
            dx = tp[9, k] - goal[0]
            dy = tp[10, k] - goal[1]
            dz = tp[11, k] - goal[2]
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

    @_jit
    def _joint_terms(q_h, qd_h, lim, q_low, q_high, v_high, weights, st_row, jb_row, jv_row, over_v, n_k):
        # Stop, joint-bound and joint-velocity costs of one step (sums over joints in order).
        zero = np.float32(0.0)
        for k in range(n_k):
            st_row[k] = zero
            jb_row[k] = zero
            jv_row[k] = zero
            over_v[k] = zero
        for d in range(q_h.shape[0]):
            v_row = qd_h[d]
            p_row = q_h[d]
            qh = q_high[d]
            ql = q_low[d]
            vh = v_high[d]
            for k in range(n_k):
                v = v_row[k]
                ex = max(abs(v) - lim, zero)
                st_row[k] += ex * ex
                jv_row[k] += v * v
            for k in range(n_k):
                p = p_row[k]
                oq = max(p - qh, zero) + max(ql - p, zero)
                jb_row[k] += oq * oq
            for k in range(n_k):
                ov = max(abs(v_row[k]) - vh, zero)
                over_v[k] += ov * ov
        w_stop = weights[0]
        w_bounds = weights[1]
        w_vel = weights[6]
        for k in range(n_k):
            st_row[k] = w_stop * st_row[k]
            jb_row[k] = w_bounds * np.sqrt(jb_row[k] + over_v[k])
            jv_row[k] = w_vel * jv_row[k]

    @_jit
    def _jacobian_gram(fr, work, n_d, n_k):
        # Geometric TCP Jacobian of one step into work[0:6D] (row r, joint j at D r + j) and
        # its Gram matrix J J^T (lower triangle, row-major) into work[6D:6D+21].
        zero = np.float32(0.0)
        tp = fr[n_d + 3]
        for j in range(n_d):
            zf = fr[j + 1]
            for c in range(3):
                c1 = (c + 1) % 3
                c2 = (c + 2) % 3
                lin = work[c * n_d + j]
                ang = work[(3 + c) * n_d + j]
                for k in range(n_k):
                    lin[k] = zf[6 + c1, k] * (tp[9 + c2, k] - zf[9 + c2, k]) - zf[6 + c2, k] * (
                        tp[9 + c1, k] - zf[9 + c1, k]
                    )
                    ang[k] = zf[6 + c, k]
        g0 = 6 * n_d
        idx = g0
        for r in range(6):
            for c in range(r + 1):
                g = work[idx]
                for k in range(n_k):
                    g[k] = zero
                for j in range(n_d):
                    jr = work[r * n_d + j]
                    jc = work[c * n_d + j]
                    for k in range(n_k):
                        g[k] += jr[k] * jc[k]
                idx += 1

    @_jit
    def _manipulability(fr, work, n_d, w_manip, threshold, out, n_k):
        # Weighted manipulability shortfall of one step into out (K,), as
        # kinematics._manipulability_soa: the Gram matrix of _jacobian_gram is overwritten in
        # place by its Cholesky factor; work[6D+21] the determinant's root, work[6D+22] the
        # singular flag.
        _jacobian_gram(fr, work, n_d, n_k)
        zero = np.float32(0.0)
        one = np.float32(1.0)
        g0 = 6 * n_d
        tiny = np.float32(np.finfo(np.float32).tiny)
        value = work[g0 + 21]
        singular = work[g0 + 22]
        for k in range(n_k):
            value[k] = one
            singular[k] = zero
        for j in range(6):
            lj = g0 + j * (j + 1) // 2
            piv = work[lj + j]
            for m in range(j):
                ljm = work[lj + m]
                for k in range(n_k):
                    piv[k] -= ljm[k] * ljm[k]
            for k in range(n_k):
                acc = piv[k]
                singular[k] = singular[k] + (one if acc <= zero else zero)
                diag = np.sqrt(max(acc, tiny))
                value[k] = value[k] * diag
                piv[k] = diag
            for i in range(j + 1, 6):
                li = g0 + i * (i + 1) // 2
                row = work[li + j]
                for m in range(j):
                    lim_ = work[li + m]
                    ljm = work[lj + m]
                    for k in range(n_k):
                        row[k] -= lim_[k] * ljm[k]
                for k in range(n_k):
                    row[k] = row[k] * (one / piv[k])
        for k in range(n_k):
            m = zero if singular[k] != zero else value[k]
            out[k] = w_manip * ((threshold - min(m, threshold)) / threshold)

    @_jit
    def _self_collision(
        fr, fball_c, fball_r, model, groups, pairs, rho, thr, w_self, buf, sball_c, sball_r, work, out, n_k
    ):  # noqa: E501
        # Weighted self-collision hinge of one step into out (K,). model = (frames (S,),
        # centres (S, 3), span (F, 2)); groups (G, 4): frame a, frame b, first and stop pair;
        # pairs = (i (P,), j (P,), radius sums (P,)); rho (F,); work: two rows (ping-pong).
        frames, centres, span = model
        pair_i, pair_j, rsum = pairs
        zero = np.float32(0.0)
        limit = thr + np.float32(SLACK)
        done = np.zeros(fr.shape[0], np.bool_)
        cur = 0
        gap = work[cur]
        for k in range(n_k):
            gap[k] = np.float32(np.inf)
        for g in range(groups.shape[0]):
            fa = groups[g, 0]
            fb = groups[g, 1]
            bx = fball_c[fa, 0] - fball_c[fb, 0]
            by = fball_c[fa, 1] - fball_c[fb, 1]
            bz = fball_c[fa, 2] - fball_c[fb, 2]
            bound = np.sqrt(bx * bx + by * by + bz * bz) - fball_r[fa] - fball_r[fb] - rho[fa] - rho[fb]
            if bound >= limit:
                continue
            for f in (fa, fb):
                if not done[f]:
                    _spheres_of(fr, frames, centres, span[f, 0], span[f, 1], buf, sball_c, sball_r, n_k)
                    done[f] = True
            for p in range(groups[g, 2], groups[g, 3]):
                i = pair_i[p]
                j = pair_j[p]
                rs = rsum[p]
                bx = sball_c[i, 0] - sball_c[j, 0]
                by = sball_c[i, 1] - sball_c[j, 1]
                bz = sball_c[i, 2] - sball_c[j, 2]
                if np.sqrt(bx * bx + by * by + bz * bz) - sball_r[i] - sball_r[j] - rs >= limit:
                    continue
                xi = buf[i, 0]
                yi = buf[i, 1]
                zi = buf[i, 2]
                xj = buf[j, 0]
                yj = buf[j, 1]
                zj = buf[j, 2]
                src = work[cur]
                cur = 1 - cur
                dst = work[cur]
                for k in range(n_k):
                    dx = xi[k] - xj[k]
                    dy = yi[k] - yj[k]
                    dz = zi[k] - zj[k]
                    dst[k] = min(src[k], np.sqrt(dx * dx + dy * dy + dz * dz) - rs)
        gap = work[cur]
        for k in range(n_k):
            out[k] = w_self * max(thr - gap[k], zero)

    @_jit
    def _human_collision(
        fr,
        fball_c,
        fball_r,
        model,
        groups,
        rho,
        caps,
        h,
        margin,
        w_human,
        buf,
        sball_c,
        sball_r,
        work,
        out,
        n_k,
    ):  # noqa: E501
        # Weighted human-collision hinge of one step into out (K,). model = (frames (S,),
        # centres (S, 3), radii (S,)); groups (L, 3): frame, first and stop sphere; caps = (a,
        # u = b - a (H, C, 3), 1 / |u|^2 (H, C), radii (C,)); work: two rows (ping-pong).
        frames, centres, radii = model
        caps_a, caps_u, caps_inv, caps_r = caps
        zero = np.float32(0.0)
        one = np.float32(1.0)
        limit = margin + np.float32(SLACK)
        cur = 0
        clr = work[cur]
        for k in range(n_k):
            clr[k] = np.float32(np.inf)
        for g in range(groups.shape[0]):
            f = groups[g, 0]
            first = groups[g, 1]
            stop = groups[g, 2]
            done = False
            for cap in range(caps_a.shape[1]):
                ax = caps_a[h, cap, 0]
                ay = caps_a[h, cap, 1]
                az = caps_a[h, cap, 2]
                ux = caps_u[h, cap, 0]
                uy = caps_u[h, cap, 1]
                uz = caps_u[h, cap, 2]
                iu = caps_inv[h, cap]
                rc = caps_r[cap]
                if (
                    _segment_distance(fball_c[f], ax, ay, az, ux, uy, uz, iu) - fball_r[f] - rho[f] - rc
                    >= limit
                ):
                    continue
                if not done:
                    _spheres_of(fr, frames, centres, first, stop, buf, sball_c, sball_r, n_k)
                    done = True
                for s in range(first, stop):
                    rs = radii[s]
                    if (
                        _segment_distance(sball_c[s], ax, ay, az, ux, uy, uz, iu) - sball_r[s] - rs - rc
                        >= limit
                    ):
                        continue
                    px = buf[s, 0]
                    py = buf[s, 1]
                    pz = buf[s, 2]
                    src = work[cur]
                    cur = 1 - cur
                    dst = work[cur]
                    for k in range(n_k):
                        dx = px[k] - ax
                        dy = py[k] - ay
                        dz = pz[k] - az
                        tk = min(max((dx * ux + dy * uy + dz * uz) * iu, zero), one)
                        ex = dx - tk * ux
                        ey = dy - tk * uy
                        ez = dz - tk * uz
                        dst[k] = min(src[k], np.sqrt(ex * ex + ey * ey + ez * ez) - rs - rc)
        clr = work[cur]
        for k in range(n_k):
            out[k] = w_human * max(margin - clr[k], zero)

    @_jit
    def _segment_distance(point, ax, ay, az, ux, uy, uz, iu):
        # Distance from a point (3,) to the segment a + t u, t in [0, 1].
        bx = point[0] - ax
        by = point[1] - ay
        bz = point[2] - az
        t = min(max((bx * ux + by * uy + bz * uz) * iu, np.float32(0.0)), np.float32(1.0))
        gx = bx - t * ux
        gy = by - t * uy
        gz = bz - t * uz
        return np.sqrt(gx * gx + gy * gy + gz * gz)

    @_jit
    def step_costs(  # noqa: C901, D103
        q, qd, sin_q, cos_q, robot, terms, self_model, human_model, caps, out, scratch, h_start, h_stop
    ):
        # q, qd, sin_q, cos_q (H, D, K); computes horizon steps h_start..h_stop-1 only (each step
        #   reads its own inputs and writes its own outputs, so disjoint ranges can run at once on
        #   their own scratch, with the same results as one call over all steps).
        # robot = (base (12,): base frame x, y, z axes, origin; dh_a, dh_d (D + 1,); swap
        #   (D + 1, 4): RotX(alpha) as (y, z) -> (yy y + yz z, zy y + zz z); hand (3,): cos and
        #   sin of the hand yaw, TCP offset).
        # terms = (weights (7,) per slot, 0 skips; order (T,) the active slots in summation
        #   order; params (5,): goal position weight, orientation weight, has-rotation,
        #   manipulability threshold, write-spheres flag; allowed (H,) stop speeds; q_low,
        #   q_high, v_high (D,); goal (12,): position, rotation row-major).
        # self_model = (frames (S,), centres (S, 3), span (F, 2), groups (G, 4), pair i, pair j,
        #   radius sums (P,), rho (F,), threshold).
        # human_model = (frames (S,), centres (S, 3), radii (S,), groups (L, 3), rho (F,),
        #   margin) of the rollout's sphere model.
        # caps = (a, b - a (H, C, 3), 1 / |b - a|^2 (H, C), radii (C,)).
        # out = (costs (8, H, K): weighted per-step costs by slot, then their total; ee
        #   (H, 12, K): TCP position, rotation row-major; spheres (S, 3, H, K) of the human
        #   model when the write-spheres flag is set).
        # scratch = (frames (11, 12, K), work (6 D + 26, K), self buffer (S_self, 3, K), human
        #   buffer (S_human, 3, K)).
        base, dh_a, dh_d, swap, hand = robot
        weights, order, params, allowed, q_low, q_high, v_high, goal = terms
        sc_frames, sc_centres, sc_span, sc_groups, sc_i, sc_j, sc_rsum, sc_rho, sc_thr = self_model
        hc_frames, hc_centres, hc_radii, hc_groups, hc_rho, h_margin = human_model
        costs, ee, spheres_out = out
        fr, work, sc_buf, hc_buf = scratch
        n_h, n_d, n_k = q.shape
        n_frames = fr.shape[0]
        has_rot = params[2] != 0.0
        write_spheres = params[4] != 0.0
        human = weights[4] != 0.0 and caps[0].shape[1] > 0
        fball_c = np.zeros((n_frames, 3), np.float32)
        fball_r = np.zeros(n_frames, np.float32)
        sc_ball_c = np.zeros((sc_frames.shape[0], 3), np.float32)
        sc_ball_r = np.zeros(sc_frames.shape[0], np.float32)
        hc_ball_c = np.zeros((hc_frames.shape[0], 3), np.float32)
        hc_ball_r = np.zeros(hc_frames.shape[0], np.float32)
        for r in range(12):
            for k in range(n_k):
                fr[0, r, k] = base[r]
        for c in range(3):
            fball_c[0, c] = base[9 + c]
        pp = work[6 * n_d + 23 : 6 * n_d + 25]
        for h in range(max(h_start, 0), min(h_stop, n_h)):
            _forward(fr, sin_q[h], cos_q[h], dh_a, dh_d, swap, hand, n_k)
            _pose(fr[n_d + 3], ee[h], goal, weights[5], params[0], params[1], has_rot, costs[5, h], n_k)
            _joint_terms(
                q[h],
                qd[h],
                allowed[h],
                q_low,
                q_high,
                v_high,
                weights,
                costs[0, h],
                costs[1, h],
                costs[6, h],
                work[6 * n_d + 25],
                n_k,
            )  # noqa: E501
            if weights[2] != 0.0:
                _manipulability(fr, work, n_d, weights[2], params[3], costs[2, h], n_k)
            for f in range(1, n_frames):
                fball_r[f] = _ball(fr[f, 9], fr[f, 10], fr[f, 11], fball_c[f], n_k)
            if weights[3] != 0.0:
                _self_collision(
                    fr,
                    fball_c,
                    fball_r,
                    (sc_frames, sc_centres, sc_span),
                    sc_groups,
                    (sc_i, sc_j, sc_rsum),
                    sc_rho,
                    sc_thr,
                    weights[3],
                    sc_buf,
                    sc_ball_c,
                    sc_ball_r,
                    pp,
                    costs[3, h],
                    n_k,
                )  # noqa: E501
            if human:
                _human_collision(
                    fr,
                    fball_c,
                    fball_r,
                    (hc_frames, hc_centres, hc_radii),
                    hc_groups,
                    hc_rho,
                    caps,
                    h,
                    h_margin,
                    weights[4],
                    hc_buf,
                    hc_ball_c,
                    hc_ball_r,
                    pp,
                    costs[4, h],
                    n_k,
                )  # noqa: E501
            if write_spheres:
                _spheres_of(
                    fr, hc_frames, hc_centres, 0, hc_frames.shape[0], hc_buf, hc_ball_c, hc_ball_r, n_k
                )
                for s in range(hc_frames.shape[0]):
                    for c in range(3):
                        dst = spheres_out[s, c, h]
                        src = hc_buf[s, c]
                        for k in range(n_k):
                            dst[k] = src[k]
            total = costs[7, h]
            for k in range(n_k):
                total[k] = np.float32(0.0)
            for t in range(order.shape[0]):
                row = costs[order[t], h]
                for k in range(n_k):
                    total[k] += row[k]

    # The horizon ranges of one call at once on numba's own threads: one call that releases
    # Python's lock once, where a pool of Python threads took it back for every range (in the live
    # run, beside the stream, forecaster and watchdog threads, the tick waited for its second range
    # longer than that range computed).
    @numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
    def step_costs_ranges(  # noqa: D103
        q, qd, sin_q, cos_q, robot, terms, self_model, human_model, caps, out, scratch, bounds, pose
    ):
        # bounds (R + 1,): range r is steps bounds[r]..bounds[r + 1]-1; scratch: as step_costs's,
        # each array with a leading range axis (R, ...); pose = (flag (1,), position (K, H, 3),
        # rotation (K, H, 9)): split_pose of each range where flag[0] is set. Per range exactly
        # step_costs (then split_pose), so the results are those of any split.
        fr, work, sc_buf, hc_buf = scratch
        flag, position, rotation = pose
        for r in numba.prange(bounds.shape[0] - 1):
            start = bounds[r]
            stop = bounds[r + 1]
            step_costs(
                q, qd, sin_q, cos_q, robot, terms, self_model, human_model, caps, out,
                (fr[r], work[r], sc_buf[r], hc_buf[r]), start, stop,
            )  # fmt: skip
            if flag[0] != 0:
                split_pose(out[1], position, rotation, start, stop)

    @_jit
    def split_pose(ee, position, rotation, h_start, h_stop):  # noqa: D103
        # ee (H, 12, K): TCP position then row-major rotation per step (step_costs' output) ->
        # position (K, H, 3) and rotation (K, H, 9), particle-major, for steps h_start..h_stop-1.
        # A copy: the same numbers as ``ee.permute(2, 0, 1)[..., :3 / 3:]`` made contiguous.
        n_h, _, n_k = ee.shape
        for h in range(max(h_start, 0), min(h_stop, n_h)):
            for k in range(n_k):
                for c in range(3):
                    position[k, h, c] = ee[h, c, k]
                for c in range(9):
                    rotation[k, h, c] = ee[h, 3 + c, k]
