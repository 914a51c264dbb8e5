"""Benchmark: split-conformal coverage on held-out episodes exchangeable with the calibration set.

Usage::

    python benchmarks/bench_conformal_exchangeable.py --scale 20 --stride 4 --cache /tmp/conf_scores.npz
    python benchmarks/bench_conformal_exchangeable.py --cache /tmp/conf_scores.npz --draw 0 --json

Exchangeable by construction: every episode is generated with the *same* two participants (those of
dataset seed ``--data-seed``; a dataset seed fixes the participants' bodies and styles, so episodes of
two seeds are not exchangeable) and its own random stream ``(data seed, task, index)``, exactly as
``manicast data generate`` makes its 61 episodes, but with ``--scale`` times as many episodes per task
(19, 27 and 15 at scale 1; episodes are kept in memory, not written and re-read). Each episode's CUR and
CVM scores (joints and the two hand tips, :func:`manicast.forecast.conformal.nonconformity` with the
robot's default hand length) are cached in ``--cache``.

One random episode-level halving (``--draw`` seeds the permutation of the episodes): the first half
calibrates (marginal radii per step and point, :func:`conformal_quantile`), the second half is the
test set. Printed per forecaster and level: the coverage of the test half per horizon step (share of
(window, point) pairs inside, joints and hand tips separately), the worst step's deviation from
nominal, and the windows, non-overlapping windows and episodes behind each half. ``--draws N`` also
repeats the halving N times and reports the SD of one draw's per-step coverage (the precision of a
single draw).

``--score normalized`` checks the normalised (locally weighted) construction instead: the calibration
half is halved again by episode (alternate episodes), ``sigma(history)`` is fitted on the first
quarter (:func:`fit_sigma` on :func:`history_features`, which the cache keeps per window) and the
quantiles of ``e / sigma`` on the second; test radii are ``q * sigma(history)``. It also reports the
mean radius at 0.6 s and 1 s of the joints and of the hand tips over the test windows whose partner is
still (both wrists' recent speed below 0.05 m/s) and over the reaching (transition) windows, for both
constructions.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from manicast.conventions import TASK_NAMES
from manicast.data.synth.generate import RELEASE_SPLITS, generate_episode, participants
from manicast.data.windows import WindowConfig, make_window_set, reaching_person_mask
from manicast.forecast.conformal import (
    conformal_quantile,
    fit_sigma,
    history_features,
    independent_windows,
    nonconformity,
    sigma_of,
)
from manicast.forecast.evaluate import predict
from manicast.forecast.registry import make_forecaster
from manicast.robot.human_model import HumanBodyConfig

FORECASTERS = ("cur", "cvm")
LEVELS = (0.05, 0.1, 0.2)


def episode_counts(scale: int) -> dict[str, int]:
    """Episodes per task at ``scale`` (scale 1: the release's 19, 27 and 15)."""
    return {task: scale * sum(len(v) for v in RELEASE_SPLITS[task].values()) for task in TASK_NAMES}


def score_episodes(scale: int, stride: int, data_seed: int) -> dict[str, np.ndarray]:
    """Generate the episodes one by one and keep their scores, ``(N, T_fut, 9)`` float32 per forecaster."""
    people = participants(data_seed)
    hand = HumanBodyConfig().hand_length
    models = {name: make_forecaster(name) for name in FORECASTERS}
    parts: dict[str, list[np.ndarray]] = {name: [] for name in FORECASTERS}
    episode, independent, transition, features = [], [], [], []
    t0, done = time.perf_counter(), 0
    jobs = [(task, i) for task, n in episode_counts(scale).items() for i in range(n)]
    for k, (task, index) in enumerate(jobs):
        ep = generate_episode(task, index, people, data_seed).episode
        windows = make_window_set([ep], WindowConfig(stride=stride))
        windows.is_transition &= reaching_person_mask(windows, [ep])
        for name, model in models.items():
            parts[name].append(
                nonconformity(predict(model, windows), windows.future, hand).astype(np.float32)
            )
        features.append(history_features(windows.history, hand).astype(np.float32))
        episode.append(np.full(len(windows), k, np.int32))
        transition.append(windows.is_transition)
        independent.append(independent_windows(windows))
        done += 1
        if done % 50 == 0:
            print(f"{done}/{len(jobs)} episodes, {time.perf_counter() - t0:.0f} s", flush=True)
    out = {f"scores/{n}": np.concatenate(p) for n, p in parts.items()}
    out.update(
        episode=np.concatenate(episode),
        transition=np.concatenate(transition),
        independent=np.asarray(independent),
        features=np.concatenate(features),
        tasks=np.asarray([t for t, _ in jobs]),
    )
    return out


#: Recent wrist speed (m/s) below which a window's partner counts as still.
STILL_M_PER_S = 0.05


def _radii(
    data: dict[str, np.ndarray], scores: np.ndarray, cal_eps: np.ndarray, alpha: float, score: str
) -> np.ndarray:
    """Radii ``(T_fut, P)`` (absolute) or ``(N, T_fut, P)`` per window (normalised), metres."""
    cal = np.isin(data["episode"], cal_eps)
    if score == "absolute":
        return conformal_quantile(scores[cal], alpha)
    fit, quant = np.isin(data["episode"], cal_eps[::2]), np.isin(data["episode"], cal_eps[1::2])
    features = data["features"].astype(np.float64)
    coef = fit_sigma(scores[fit].astype(np.float64), features[fit])
    q = conformal_quantile(scores[quant] / sigma_of(coef, features[quant]), alpha)
    return q[None] * sigma_of(coef, features)


def mean_radii(data: dict[str, np.ndarray], radii: np.ndarray, test: np.ndarray) -> dict[str, float]:
    """Mean radius (cm) at 0.6 s and 1 s, joints and hand tips, over still and reaching test windows."""
    wrists = data["features"][:, 5:7, 1].max(axis=1)
    groups = {"still": test & (wrists < STILL_M_PER_S), "reaching": test & data["transition"]}
    out = {}
    for group, mask in groups.items():
        r = radii[mask] if radii.ndim == 3 else radii[None]
        for step, label in ((14, "0.6s"), (24, "1s")):
            out[f"{group}_{label}_joints_cm"] = float(100 * r[:, step, :7].mean())
            out[f"{group}_{label}_tips_cm"] = float(100 * r[:, step, 7:].mean())
        out[f"{group}_windows"] = int(mask.sum())
    return out


def one_draw(data: dict[str, np.ndarray], draw: int, score: str = "absolute") -> dict[str, object]:
    """Coverage of one random episode-level halving (see the module docstring)."""
    episodes = len(data["independent"])
    order = np.random.default_rng(draw).permutation(episodes)
    cal_eps = np.sort(order[: episodes // 2])
    cal = np.isin(data["episode"], cal_eps)
    test_eps = np.setdiff1d(np.arange(episodes), cal_eps)
    out: dict[str, object] = {
        "draw": draw,
        "calibration": _counts(data, cal, cal_eps),
        "test": _counts(data, ~cal, test_eps),
        "levels": {},
    }
    for name in FORECASTERS:
        scores = data[f"scores/{name}"]
        for alpha in LEVELS:
            radii = _radii(data, scores, cal_eps, alpha, score)
            inside = scores[~cal] <= (radii[~cal] if radii.ndim == 3 else radii[None])
            joints = inside[..., :7].mean(axis=(0, 2))
            tips = inside[..., 7:].mean(axis=(0, 2))
            out["levels"][f"{name}/{alpha:g}"] = {
                "nominal": 1 - alpha,
                "joints_per_step": joints.tolist(),
                "tips_per_step": tips.tolist(),
                "worst_dev_joints": float(np.abs(joints - (1 - alpha)).max()),
                "worst_dev_tips": float(np.abs(tips - (1 - alpha)).max()),
                "mean_radii": mean_radii(data, radii, ~cal) if "features" in data else {},
            }
    return out


def _counts(data: dict[str, np.ndarray], mask: np.ndarray, eps: np.ndarray) -> dict[str, int]:
    tasks = data["tasks"][eps]
    return {
        "windows": int(mask.sum()),
        "independent_windows": int(data["independent"][eps].sum()),
        "episodes": int(len(eps)),
        "transition_windows": int((mask & data["transition"]).sum()),
        **{f"episodes_{t}": int((tasks == t).sum()) for t in TASK_NAMES},
    }


def spread(data: dict[str, np.ndarray], draws: int, score: str = "absolute") -> dict[str, dict[str, float]]:
    """SD over ``draws`` halvings of one draw's per-step coverage (worst step, mean over steps)."""
    runs = [one_draw(data, d, score)["levels"] for d in range(draws)]
    out = {}
    for key in runs[0]:
        joints = np.array([r[key]["joints_per_step"] for r in runs])
        out[key] = {
            "sd_per_step_max": float(joints.std(axis=0, ddof=1).max()),
            "sd_per_step_mean": float(joints.std(axis=0, ddof=1).mean()),
            "mean_over_draws_worst_dev": float(np.abs(joints.mean(axis=0) - runs[0][key]["nominal"]).max()),
            "draws_within_2_points": int(
                (np.abs(joints - runs[0][key]["nominal"]).max(axis=1) <= 0.02).sum()
            ),
        }
    return out


def main() -> None:
    """Score (or read the cache), then report one draw and the spread."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scale", type=int, default=20, help="episodes per task, times the release's (20)")
    p.add_argument("--stride", type=int, default=4, help="model frames between window starts (4)")
    p.add_argument("--data-seed", type=int, default=0, help="dataset seed: the participants (0)")
    p.add_argument("--cache", type=Path, required=True, help="npz of the scores (written when absent)")
    p.add_argument("--draw", type=int, default=0, help="seed of the reported halving (0)")
    p.add_argument("--draws", type=int, default=20, help="halvings for the spread (20; 0 skips)")
    p.add_argument("--json", type=Path, default=None, help="write the result here")
    p.add_argument("--score", choices=("absolute", "normalized"), default="absolute", help="construction")
    args = p.parse_args()
    if args.cache.is_file():
        with np.load(args.cache) as f:
            data = {k: f[k] for k in f.files}
    else:
        data = score_episodes(args.scale, args.stride, args.data_seed)
        np.savez(args.cache, **data)
    if args.score == "normalized" and "features" not in data:
        raise SystemExit(f"{args.cache}: no history features (a cache of an older version): score again")
    result = {
        "scale": args.scale,
        "stride": args.stride,
        "data_seed": args.data_seed,
        "score": args.score,
        **one_draw(data, args.draw, args.score),
    }
    if args.draws > 1:
        result["spread"] = spread(data, args.draws, args.score)
    print(json.dumps({k: v for k, v in result.items() if k != "levels"}, indent=1))
    for key, e in result["levels"].items():
        j = 100 * np.asarray(e["joints_per_step"])
        t = 100 * np.asarray(e["tips_per_step"])
        print(
            f"{key:>10}: nominal {100 * e['nominal']:.0f}  joints mean {j.mean():.2f} "
            f"[{j.min():.2f}, {j.max():.2f}]  tips mean {t.mean():.2f} [{t.min():.2f}, {t.max():.2f}]"
        )
        if e["mean_radii"]:
            print("            radii (cm): " + ", ".join(f"{k} {v:.1f}" for k, v in e["mean_radii"].items()))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
