"""The tool centre point of a few host configurations in one numba call (optional).

Why: a control step needs the TCP of the measured joint state (the task's progress, the record).
:meth:`~manicast.robot.kinematics.FrankaKinematics.tcp` does it in about 90 tensor operations on
``(3, 1)`` tensors; each releases and retakes Python's interpreter lock, and in the live run every
handoff is a chance to wait for another thread (the state's kinematics weighed 10.1 % of the run's
tick against 5.1 % of the same step alone: docs/live.md, session 5). One compiled call takes the
lock once and allocates nothing per joint.

The same sweep as ``FrankaKinematics._frames`` (the modified-DH chain, the signed swaps for
``alpha = +-pi/2``, the hand's yaw, the TCP offset) on the chain constants the fused rollout reads
(``FrankaKinematics.host_chain``), in the input's dtype, compiled without fast-math. It agrees
with the torch path to rounding, not bit for bit: the sines and cosines come from a different
library (LLVM's libm against PyTorch's vectorised ones), and PyTorch contracts some multiply-adds
into FMAs depending on the CPU's vector width.
``tests/robot/test_robot_tcp_kernel.py`` compares the two.
"""

from __future__ import annotations

import numpy as np

from manicast.optional_numba import numba

#: Whether :func:`tcp_into` can be used.
AVAILABLE: bool = numba is not None

if numba is not None:
    _exact = numba.njit(cache=True, error_model="numpy")

    @_exact
    def _link(f, t, a, d, swap, rotate, cq, sq):
        # One modified-DH link on the frame f (4, 3) (x, y, z axes, origin): TransX(a), RotX(alpha)
        # as the signed swap (y, z) -> (yy y + yz z, zy y + zz z), RotZ(q), TransZ(d).
        if a != 0.0:
            for c in range(3):
                f[3, c] = f[3, c] + a * f[0, c]
        for c in range(3):
            t[c] = f[1, c]
            f[1, c] = swap[0] * t[c] + swap[1] * f[2, c]
            f[2, c] = swap[2] * t[c] + swap[3] * f[2, c]
        if rotate:
            for c in range(3):
                x = f[0, c]
                y = f[1, c]
                f[0, c] = cq * x + sq * y
                f[1, c] = cq * y - sq * x
        if d != 0.0:
            for c in range(3):
                f[3, c] = f[3, c] + d * f[2, c]

    @_exact
    def tcp_into(q, chain, pos_out, rot_out):  # noqa: D103
        # q (N, D) radians; chain = FrankaKinematics.host_chain: (base (12,), dh_a, dh_d (D + 1,),
        # swap (D + 1, 4), hand (3,)). Outputs pos_out (N, 3), rot_out (N, 3, 3) (columns: the
        # TCP frame's axes). All one float dtype.
        base, dh_a, dh_d, swap, hand = chain
        n_d = q.shape[1]
        f = np.empty((4, 3), dtype=base.dtype)  # x, y, z, p of the current frame
        t = np.empty(3, dtype=base.dtype)
        zero = base[0] - base[0]  # of the dtype, for the flange (no joint)
        for n in range(q.shape[0]):
            for r in range(4):
                for c in range(3):
                    f[r, c] = base[3 * r + c]
            for i in range(n_d):  # seven joints
                _link(f, t, dh_a[i], dh_d[i], swap[i], True, np.cos(q[n, i]), np.sin(q[n, i]))
            _link(f, t, dh_a[n_d], dh_d[n_d], swap[n_d], False, zero, zero)  # the fixed flange
            ch = hand[0]
            sh = hand[1]
            off = hand[2]
            for c in range(3):
                x = f[0, c]
                y = f[1, c]
                rot_out[n, c, 0] = x * ch + sh * y
                rot_out[n, c, 1] = y * ch + (-sh) * x
                rot_out[n, c, 2] = f[2, c]
                pos_out[n, c] = f[3, c] + off * f[2, c]

else:  # pragma: no cover - depends on the environment
    tcp_into = None
