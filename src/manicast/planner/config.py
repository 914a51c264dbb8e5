"""Configs of the sampling MPC: controller, sampling and time steps (frozen, paper defaults).

The defaults follow the paper's appendix and STORM's ``franka_reacher.yml`` (the code the paper
ran): 500 particles, horizon 30 at dt 0.02 s (50 Hz), one MPPI iteration per control step,
temperature 1, discount 0.98, mean step size 0.98, diagonal covariance updated with step 0.7 and
grown by ``kappa`` at every shift, 1 % zero-action particles, Halton B-spline knots (degree 2,
``horizon // 4`` knots). Noise is expressed as a fraction of each action dimension's half range
so one number fits joints with different limits.

Where STORM's numbers only make sense in its own units they are re-tuned, and said so: STORM
samples accelerations in a tiny range (``max_acc`` 0.1 rad/s^2) with a standard deviation equal
to that range. Our arm MPC samples within a fifth of the FR3 acceleration limits (2 rad/s^2,
:class:`~manicast.planner.mpc.ArmMPCConfig`) with ``init_std`` 0.15 of it; wider noise or ranges
made the end effector jitter around the goal (measured on 5 random reaches, 100-500 particles).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _check(ok: bool, owner: str, field: str, value: object, problem: str) -> None:
    if not ok:
        raise ValueError(f"{owner}.{field}={value!r}: {problem}")


@dataclass(frozen=True)
class SamplingConfig:
    """How the particles' perturbations are drawn (see :mod:`manicast.planner.sampling`).

    Attributes:
        sequence: low-discrepancy sequence of the spline knots, ``"halton"`` or ``"sobol"``.
        n_knots: control points per action dimension (STORM: horizon // 4 = 7).
        degree: B-spline degree (STORM: 2).
        random_fraction: share of the noisy particles carrying white Gaussian noise redrawn every
            step instead of the fixed quasi-random splines.
        wide_fraction: share of the noisy particles whose noise is ``wide_scale`` times wider:
            they explore detours (around a person) that narrow noise cannot see within the
            horizon, and get no weight when precision matters (near the goal).
        wide_scale: noise multiplier of the wide particles.
    """

    sequence: str = "halton"
    n_knots: int = 7
    degree: int = 2
    random_fraction: float = 0.1
    wide_fraction: float = 0.25
    wide_scale: float = 4.0

    def __post_init__(self) -> None:
        name = "SamplingConfig"
        _check(
            self.sequence in ("halton", "sobol"),
            name,
            "sequence",
            self.sequence,
            "expected 'halton' or 'sobol'",
        )
        _check(self.degree >= 1, name, "degree", self.degree, "must be >= 1")
        _check(self.n_knots > self.degree, name, "n_knots", self.n_knots, "must exceed degree")
        _check(
            0.0 <= self.random_fraction <= 1.0,
            name,
            "random_fraction",
            self.random_fraction,
            "must lie in [0, 1]",
        )
        _check(
            0.0 <= self.wide_fraction <= 1.0,
            name,
            "wide_fraction",
            self.wide_fraction,
            "must lie in [0, 1]",
        )
        _check(self.wide_scale >= 1.0, name, "wide_scale", self.wide_scale, "must be >= 1")


@dataclass(frozen=True)
class MPPIConfig:
    """The MPPI controller (robot-agnostic; STORM's ``mppi`` block).

    Attributes:
        num_particles: K, sampled action sequences per iteration (all kinds included).
        horizon: H, steps per action sequence.
        n_iters: MPPI iterations per control step.
        beta: softmax temperature on the trajectory costs (cost units).
        gamma: discount of the per-step costs along the horizon.
        step_size_mean: step of the mean towards the weighted average of the particles.
        step_size_cov: step of the variance towards the weighted particle variance.
        update_cov: whether the diagonal covariance is updated at all.
        init_std: initial per-dimension standard deviation, as a fraction of the half range of
            the action bounds.
        min_std: floor of the standard deviation (same unit), so sampling never collapses.
        kappa: variance added at every shift (same unit, squared), so exploration recovers.
        null_fraction: share of particles with an all-zero action sequence.
        base_action: what fills the last step after a shift: ``"repeat"`` (the last action) or
            ``"null"`` (zero).
        seed: seed of all sampling; same seed and inputs give the same commands.
    """

    num_particles: int = 500
    horizon: int = 30
    n_iters: int = 1
    beta: float = 1.0
    gamma: float = 0.98
    step_size_mean: float = 0.98
    step_size_cov: float = 0.7
    update_cov: bool = True
    init_std: float = 0.15
    min_std: float = 0.03
    kappa: float = 0.005
    null_fraction: float = 0.01
    base_action: str = "repeat"
    seed: int = 0

    def __post_init__(self) -> None:
        name = "MPPIConfig"
        _check(self.horizon >= 1, name, "horizon", self.horizon, "must be >= 1")
        _check(self.n_iters >= 1, name, "n_iters", self.n_iters, "must be >= 1")
        _check(self.beta > 0.0, name, "beta", self.beta, "must be > 0")
        _check(0.0 < self.gamma <= 1.0, name, "gamma", self.gamma, "must lie in (0, 1]")
        _check(
            0.0 < self.step_size_mean <= 1.0,
            name,
            "step_size_mean",
            self.step_size_mean,
            "must lie in (0, 1]",
        )
        _check(
            0.0 <= self.step_size_cov <= 1.0, name, "step_size_cov", self.step_size_cov, "must lie in [0, 1]"
        )
        _check(self.init_std > 0.0, name, "init_std", self.init_std, "must be > 0")
        _check(
            0.0 < self.min_std <= self.init_std, name, "min_std", self.min_std, "must lie in (0, init_std]"
        )
        _check(self.kappa >= 0.0, name, "kappa", self.kappa, "must be >= 0")
        _check(
            0.0 <= self.null_fraction < 1.0, name, "null_fraction", self.null_fraction, "must lie in [0, 1)"
        )
        _check(
            self.base_action in ("repeat", "null"),
            name,
            "base_action",
            self.base_action,
            "expected 'repeat' or 'null'",
        )
        _check(
            self.num_particles >= self.num_special + 1,
            name,
            "num_particles",
            self.num_particles,
            f"need at least {self.num_special + 1} (special particles "
            "are the mean, the previous best and the zero-action ones)",
        )

    @property
    def num_null(self) -> int:
        """Number of zero-action particles."""
        return int(round(self.null_fraction * self.num_particles))

    @property
    def num_special(self) -> int:
        """Particles that are not noise: the mean, the previous best and the zero-action ones."""
        return 2 + self.num_null

    @property
    def num_noisy(self) -> int:
        """Particles perturbed by sampled noise."""
        return self.num_particles - self.num_special


@dataclass(frozen=True)
class TimeStepConfig:
    """Durations of the horizon steps.

    Attributes:
        dt: control period and base step, seconds (50 Hz).
        growing: STORM's growing step: the first ``base_ratio`` of the horizon at ``dt``, then
            steps growing linearly up to ``max_dt`` (a longer look-ahead at the same cost).
        base_ratio: share of the horizon at the base step when ``growing``.
        max_dt: last step duration when ``growing``, seconds.
    """

    dt: float = 0.02
    growing: bool = False
    base_ratio: float = 0.5
    max_dt: float = 0.2

    def __post_init__(self) -> None:
        name = "TimeStepConfig"
        _check(self.dt > 0.0, name, "dt", self.dt, "must be > 0 s")
        _check(0.0 < self.base_ratio <= 1.0, name, "base_ratio", self.base_ratio, "must lie in (0, 1]")
        _check(self.max_dt >= self.dt, name, "max_dt", self.max_dt, "must be >= dt")

    def durations(self, horizon: int) -> np.ndarray:
        """Step durations ``(H,)`` in seconds."""
        if not self.growing:
            return np.full(horizon, self.dt)
        n_base = int(self.base_ratio * horizon)
        ramp = np.linspace(self.dt, self.max_dt, horizon - n_base)
        return np.concatenate([np.full(n_base, self.dt), ramp])

    def times(self, horizon: int) -> np.ndarray:
        """Time of the state after each step, ``(H,)`` seconds from now."""
        return np.cumsum(self.durations(horizon))
