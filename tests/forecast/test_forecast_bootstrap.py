"""Episode-level bootstrap and paired comparisons: known answers on toy data."""

from __future__ import annotations

import numpy as np
import pytest

from manicast.forecast.metrics import (
    BootstrapConfig,
    cluster_bootstrap,
    paired_difference,
    summarize,
)


def _episodes(
    rng: np.random.Generator, n_episodes: int, per: int, mean: float, between: float, within: float
):
    """Values with an episode effect (sd ``between``) and window noise (sd ``within``)."""
    effect = rng.normal(0.0, between, n_episodes)
    values = mean + np.repeat(effect, per) + rng.normal(0.0, within, n_episodes * per)
    return values, np.repeat(np.arange(n_episodes), per)


def test_constant_values_give_a_point_interval():
    mean, (lo, hi) = cluster_bootstrap(np.full(12, 3.5), np.repeat(np.arange(4), 3))
    assert mean == lo == hi == pytest.approx(3.5)


def test_one_episode_has_nothing_to_resample():
    values = np.arange(10.0)
    mean, (lo, hi) = cluster_bootstrap(values, np.zeros(10, int))
    assert mean == pytest.approx(4.5) and lo == pytest.approx(4.5) and hi == pytest.approx(4.5)


def test_interval_is_the_range_of_two_episode_means():
    # Two episodes: a resample holds A twice, A and B, or B twice; the 95 % interval spans the two means.
    values = np.array([1.0, 1.0, 1.0, 5.0, 5.0, 5.0])
    mean, (lo, hi) = cluster_bootstrap(values, np.array([0, 0, 0, 1, 1, 1]), BootstrapConfig(resamples=4000))
    assert mean == pytest.approx(3.0) and lo == pytest.approx(1.0) and hi == pytest.approx(5.0)


def test_same_seed_same_interval_and_zero_resamples():
    rng = np.random.default_rng(0)
    values, clusters = _episodes(rng, 8, 20, 10.0, 2.0, 1.0)
    assert cluster_bootstrap(values, clusters) == cluster_bootstrap(values, clusters)
    _, ci = cluster_bootstrap(values, clusters, BootstrapConfig(resamples=0))
    assert np.isnan(ci).all()


def test_interval_covers_the_true_mean_at_about_its_level():
    # 200 simulated data sets with a known mean; the episode bootstrap should cover it ~95 % of the time
    # (percentile intervals with 20 clusters run a little narrow: accept 85-99 %).
    rng = np.random.default_rng(1)
    config = BootstrapConfig(resamples=500)
    covered = 0
    for _ in range(200):
        values, clusters = _episodes(rng, 20, 30, 50.0, 5.0, 2.0)
        _, (lo, hi) = cluster_bootstrap(values, clusters, config)
        covered += lo <= 50.0 <= hi
    assert 0.85 <= covered / 200 <= 0.99


def test_episode_bootstrap_is_wider_than_the_naive_standard_error_for_correlated_windows():
    rng = np.random.default_rng(2)
    values, clusters = _episodes(rng, 10, 100, 0.05, 0.01, 0.001)  # metres; strong episode effect
    m = summarize(np.broadcast_to(values[:, None, None], (values.size, 25, 7)).copy(), None, clusters)
    v = m["all_joints_ade"]
    assert v.episodes == 10 and v.ci95 is not None
    naive = 2 * 1.96 * v.se_mm
    assert (v.ci95[1] - v.ci95[0]) > 5 * naive


def test_paired_difference_sign_and_pairing_reduces_the_interval():
    # b = a + 2 mm everywhere plus small noise; both share a large episode effect.
    rng = np.random.default_rng(3)
    a, clusters = _episodes(rng, 12, 50, 100.0, 20.0, 1.0)
    b = a + 2.0 + rng.normal(0.0, 0.5, a.size)
    d = paired_difference(a, b, clusters, names=("a", "b"), metric="x", scale=1.0)
    assert d.diff_mm == pytest.approx(-2.0, abs=0.2)
    assert d.ci95[1] < 0.0 and d.excludes_zero and d.a_better_episodes == 12
    assert d.to_dict()["ci95"][0] <= d.to_dict()["diff"] <= d.to_dict()["ci95"][1]
    # Unpaired: bootstrap each model on its own (independent resamples) and take the difference.
    config = BootstrapConfig(resamples=2000)
    wa = np.random.default_rng(10).multinomial(12, np.full(12, 1 / 12), size=2000)
    wb = np.random.default_rng(11).multinomial(12, np.full(12, 1 / 12), size=2000)
    sums_a, sums_b = np.bincount(clusters, a), np.bincount(clusters, b)
    n = np.bincount(clusters).astype(float)
    diffs = (wa @ sums_a) / (wa @ n) - (wb @ sums_b) / (wb @ n)
    lo_u, hi_u = np.quantile(diffs, [0.025, 0.975])
    assert lo_u < 0.0 < hi_u  # the shared episode effect hides the difference without pairing
    assert (d.ci95[1] - d.ci95[0]) * 10 < hi_u - lo_u
    assert config.resamples == 2000


def test_paired_difference_of_a_model_with_itself_is_zero_and_shapes_must_match():
    values = np.linspace(0.01, 0.2, 30)
    clusters = np.repeat(np.arange(3), 10)
    d = paired_difference(values, values, clusters)
    assert d.diff_mm == 0.0 and d.ci95 == (0.0, 0.0) and not d.excludes_zero
    with pytest.raises(ValueError, match="values"):
        paired_difference(values, values[:-1], clusters)
    with pytest.raises(ValueError, match="clusters"):
        cluster_bootstrap(values, clusters[:-1])
    with pytest.raises(ValueError, match="non-finite"):
        cluster_bootstrap(np.array([1.0, np.nan]), np.array([0, 1]))
    with pytest.raises(ValueError, match="level"):
        BootstrapConfig(level=1.5)
