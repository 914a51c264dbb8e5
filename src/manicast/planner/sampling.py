"""Smooth exploration noise for sampling MPC: quasi-random B-spline knots plus white noise.

STORM samples its particles' perturbations once, from a low-discrepancy sequence (Halton), as a
few knots per action dimension that a spline turns into a smooth acceleration profile over the
horizon. Quasi-random knots cover the space of profiles more evenly than pseudo-random draws, and
splines keep the commanded accelerations smooth. A share of the particles may instead carry
pseudo-random white noise, redrawn every step, for exploration the fixed knots cannot give, and
a share (spread evenly over both kinds) is made ``wide_scale`` times wider, to find detours.

Every sample here is zero-mean, shaped ``(K, H, D)``, with unit marginal variance (the wide ones
``wide_scale**2``); the controller scales it by its current standard deviation.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import torch
from scipy.interpolate import BSpline
from scipy.special import ndtri
from scipy.stats import qmc

from manicast.planner.config import SamplingConfig

#: Uniform draws are kept this far from 0 and 1 before the inverse normal CDF (finite tails).
_UNIFORM_EPS = 1e-6


def quasi_random_normal(num: int, dims: int, sequence: str, seed: int) -> np.ndarray:
    """Standard-normal points from a scrambled low-discrepancy sequence.

    Args:
        num: number of points.
        dims: dimension of each point.
        sequence: ``"halton"`` or ``"sobol"``.
        seed: scrambling seed (same seed, same points).

    Returns:
        ``(num, dims)`` float64 array, each entry the inverse normal CDF of a uniform draw.
    """
    if num < 0 or dims < 1:
        raise ValueError(f"quasi_random_normal: num={num}, dims={dims}: need num >= 0, dims >= 1")
    if num == 0:
        return np.zeros((0, dims))
    if sequence == "halton":
        uniform = qmc.Halton(d=dims, scramble=True, seed=seed).random(num)
    elif sequence == "sobol":
        with warnings.catch_warnings():
            # Sobol points are balanced in powers of two: draw one and keep the first ``num``.
            warnings.simplefilter("ignore", category=UserWarning)
            engine = qmc.Sobol(d=dims, scramble=True, seed=seed)
            uniform = engine.random_base2(max(0, math.ceil(math.log2(num))))[:num]
    else:
        raise ValueError(f"sampling.sequence={sequence!r}: expected 'halton' or 'sobol'")
    return ndtri(np.clip(uniform, _UNIFORM_EPS, 1.0 - _UNIFORM_EPS))


def bspline_basis(horizon: int, n_knots: int, degree: int) -> np.ndarray:
    """Clamped uniform B-spline basis evaluated at the horizon steps, rows scaled to unit norm.

    A sample ``basis @ knots`` with independent standard-normal knots then has unit variance at
    every step, so the controller's standard deviation keeps its meaning.

    Args:
        horizon: number of steps H the curve is evaluated at (evenly spread on [0, 1]).
        n_knots: number of control points (knots of the noise curve), > ``degree``.
        degree: spline degree (STORM uses 2).

    Returns:
        ``(H, n_knots)`` float64 matrix.
    """
    if degree < 1 or n_knots <= degree or horizon < 1:
        raise ValueError(
            f"bspline_basis: horizon={horizon}, n_knots={n_knots}, degree={degree}: "
            "need horizon >= 1, degree >= 1 and n_knots > degree"
        )
    inner = np.linspace(0.0, 1.0, n_knots - degree + 1)
    knots = np.concatenate([np.zeros(degree), inner, np.ones(degree)])
    where = np.linspace(0.0, 1.0, horizon)
    basis = BSpline.design_matrix(where, knots, degree).toarray()
    return basis / np.linalg.norm(basis, axis=1, keepdims=True)


class NoiseSampler:
    """Draws the ``(K, H, D)`` standard-normal perturbations of the noisy particles.

    The first ``round((1 - random_fraction) * K)`` samples are quasi-random B-spline curves,
    drawn once at construction (STORM's fixed samples); the rest are white Gaussian noise from a
    seeded generator, redrawn each call. Every ``1 / wide_fraction``-th sample is scaled by
    ``wide_scale``. Same seed and same call sequence give the same samples.
    """

    def __init__(
        self,
        config: SamplingConfig,
        num: int,
        horizon: int,
        dof: int,
        seed: int,
        device: torch.device,
        dtype: torch.dtype,
    ):
        """Precompute the quasi-random spline samples.

        Args:
            config: sampling options.
            num: K, number of samples returned by :meth:`sample`.
            horizon: H steps.
            dof: D action dimensions.
            seed: seed of both the scrambling and the white-noise generator.
            device: torch device of the returned samples.
            dtype: torch dtype of the returned samples.
        """
        self.config = config
        self.num, self.horizon, self.dof = num, horizon, dof
        self.seed = seed
        self.device, self.dtype = device, dtype
        self.num_random = int(round(config.random_fraction * num))
        self.num_spline = num - self.num_random
        n_knots = min(config.n_knots, horizon) if horizon > config.degree else 0
        if self.num_spline and n_knots > config.degree:
            basis = bspline_basis(horizon, n_knots, config.degree)
            knots = quasi_random_normal(self.num_spline, n_knots * dof, config.sequence, seed)
            knots = knots.reshape(self.num_spline, n_knots, dof)
            curves = np.einsum("hn,knd->khd", basis, knots)
        else:
            # A horizon too short for a spline: quasi-random values per step.
            curves = quasi_random_normal(self.num_spline, horizon * dof, config.sequence, seed)
            curves = curves.reshape(self.num_spline, horizon, dof)
        if self.num_spline > 1:
            # Fixed samples must average to zero: when the costs barely differ the weights are
            # near uniform and any bias of the fixed set would drift the mean every step.
            curves = curves - curves.mean(axis=0, keepdims=True)
        scale = np.ones(num)
        n_wide = int(round(config.wide_fraction * num))
        if n_wide:
            scale[np.linspace(0, num - 1, n_wide).round().astype(int)] = config.wide_scale
        self._scale = torch.as_tensor(scale, dtype=dtype, device=device).view(-1, 1, 1)
        curves = curves * scale[: self.num_spline, None, None]
        self._spline = torch.as_tensor(curves, dtype=dtype, device=device)
        self._generator = torch.Generator(device=device)
        self.reset()

    def reset(self) -> None:
        """Restart the white-noise stream (the spline samples are fixed)."""
        self._generator.manual_seed(self.seed + 7919)

    def sample(self) -> torch.Tensor:
        """Return ``(K, H, D)`` standard-normal perturbations (spline part first)."""
        if self.num_random == 0:
            return self._spline
        white = torch.randn(
            (self.num_random, self.horizon, self.dof),
            generator=self._generator,
            device=self.device,
            dtype=self.dtype,
        )
        return torch.cat([self._spline, white * self._scale[self.num_spline :]], dim=0)
