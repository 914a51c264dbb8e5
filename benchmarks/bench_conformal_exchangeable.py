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
from manicast.forecast.conformal import conformal_quantile, independent_windows, nonconformity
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
    episode, independent, transition = [], [], []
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
        tasks=np.asarray([t for t, _ in jobs]),
    )
    return out


def one_draw(data: dict[str, np.ndarray], draw: int) -> dict[str, object]:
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
            radii = conformal_quantile(scores[cal], alpha)
            inside = scores[~cal] <= radii[None]
            joints = inside[..., :7].mean(axis=(0, 2))
            tips = inside[..., 7:].mean(axis=(0, 2))
            out["levels"][f"{name}/{alpha:g}"] = {
                "nominal": 1 - alpha,
                "joints_per_step": joints.tolist(),
                "tips_per_step": tips.tolist(),
                "worst_dev_joints": float(np.abs(joints - (1 - alpha)).max()),
                "worst_dev_tips": float(np.abs(tips - (1 - alpha)).max()),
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


def spread(data: dict[str, np.ndarray], draws: int) -> dict[str, dict[str, float]]:
    """SD over ``draws`` halvings of one draw's per-step coverage (worst step, mean over steps)."""
    runs = [one_draw(data, d)["levels"] for d in range(draws)]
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
    args = p.parse_args()
    if args.cache.is_file():
        with np.load(args.cache) as f:
            data = {k: f[k] for k in f.files}
    else:
        data = score_episodes(args.scale, args.stride, args.data_seed)
        np.savez(args.cache, **data)
    result = {
        "scale": args.scale,
        "stride": args.stride,
        "data_seed": args.data_seed,
        **one_draw(data, args.draw),
    }
    if args.draws > 1:
        result["spread"] = spread(data, args.draws)
    print(json.dumps({k: v for k, v in result.items() if k != "levels"}, indent=1))
    for key, e in result["levels"].items():
        j = 100 * np.asarray(e["joints_per_step"])
        t = 100 * np.asarray(e["tips_per_step"])
        print(
            f"{key:>10}: nominal {100 * e['nominal']:.0f}  joints mean {j.mean():.2f} "
            f"[{j.min():.2f}, {j.max():.2f}]  tips mean {t.mean():.2f} [{t.min():.2f}, {t.max():.2f}]"
        )
    if args.json:
        args.json.write_text(json.dumps(result, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
