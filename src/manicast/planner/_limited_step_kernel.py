"""The command's limited step (:func:`manicast.planner.rollout.limited_step`) as one numba kernel.

Why: the step is about 25 tensor operations on 7-vectors. Each PyTorch operation releases and
retakes Python's interpreter lock, and in the live run (stream, forecaster and watchdog threads
beside the control tick) every such handoff is a chance to wait for another thread: the step
weighed 12.7 % of the run's tick against 2.4 % of the same step alone (docs/live.md, session 5).
One compiled call takes the lock once.

The torch reference (:func:`~manicast.planner.rollout.limited_step_torch`) to rounding: the kernel
is compiled *without* fast-math, does the reference's IEEE operations in its order and precision
(a Python scalar of the reference is rounded once to the tensor's dtype, as PyTorch does) and takes
``minimum``/``maximum``/``clamp`` with PyTorch's NaN propagation. The one difference: its ``sqrt``
is correctly rounded and PyTorch's CPU ``sqrt`` is not always (torch 2.13 on an AMD EPYC: 17 % of
float32 values an ulp off), so where the braking bound binds the two differ by an ulp of it.
``tests/planner/test_limited_step_kernel.py`` compares them on random and limit-hugging states,
float32 and float64.
"""

from __future__ import annotations

import numpy as np

from manicast.optional_numba import numba

#: Whether :func:`limited_step_into` can be used.
AVAILABLE: bool = numba is not None

if numba is not None:
    # No fast-math: every operation rounds as the reference's does (no contraction into FMA).
    _exact = numba.njit(cache=True, nogil=True, error_model="numpy")

    @_exact
    def _maximum(a, b):  # torch.maximum on scalars: NaN if either is NaN
        if a != a or b != b:
            return a + b
        return b if a < b else a

    @_exact
    def _minimum(a, b):  # torch.minimum on scalars: NaN if either is NaN
        if a != a or b != b:
            return a + b
        return b if b < a else a

    @_exact
    def _clamp(x, lo, hi):  # torch.clamp(x, lo, hi): NaN stays NaN
        if x != x:
            return x
        return _minimum(_maximum(x, lo), hi)

    @_exact
    def limited_step_into(q, qd, qdd, scalars, q_min, q_max, v_max, a_max, q_out, v_out, a_out):  # noqa: D103
        # q, qd, qdd, limits, outputs: (D,) arrays of one dtype; scalars (4,) of that dtype:
        # dt, dt * dt (rounded once from the double product), 2, 0. As limited_step_torch.
        dt = scalars[0]
        dt_sq = scalars[1]
        two = scalars[2]
        zero = scalars[3]
        for j in range(q.shape[0]):
            am = a_max[j]
            vm = v_max[j]
            room_up = _maximum(q_max[j] - q[j], zero)
            room_down = _maximum(q[j] - q_min[j], zero)
            brake_up = am * (np.sqrt(dt_sq + two * room_up / am) - dt)
            brake_down = am * (np.sqrt(dt_sq + two * room_down / am) - dt)
            v_high = _minimum(brake_up, vm)
            v_low = _maximum(-brake_down, -vm)
            v = qd[j] + _clamp(qdd[j], -am, am) * dt
            v = _minimum(_maximum(v, v_low), v_high)
            reach = am * dt
            v = _minimum(_maximum(v, qd[j] - reach), qd[j] + reach)
            v = _minimum(_maximum(v, -vm), vm)
            a_out[j] = _clamp((v - qd[j]) / dt, -am, am)
            v_out[j] = v
            q_out[j] = _minimum(_maximum(q[j] + v * dt, q_min[j]), q_max[j])

else:  # pragma: no cover - depends on the environment
    limited_step_into = None


def step_scalars(dt: float, dtype: np.dtype) -> np.ndarray:
    """The kernel's scalars ``(4,)`` for step ``dt`` seconds: ``dt``, ``dt * dt``, 2 and 0 in ``dtype``."""
    return np.array([dt, dt * dt, 2.0, 0.0], dtype=dtype)
