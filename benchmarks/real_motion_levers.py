"""Two general levers against the in-place overshoot (issue 21): a 1 s history, and a deep ensemble.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/real_motion_levers.py \\
        --bandai BANDAI/Bandai-Namco-Research-Motiondataset-{1,2}/data \\
        --cmu ../shared/data/cmu_mocap/asfamc --stage val|test --variants before,hist25,... \\
        --cache DIR --out DIR
    python benchmarks/real_motion_levers.py --combine OUT/val-before,OUT/val-before_seed1,... --out DIR

The protocol, data, splits, regimes and metric are those of ``real_motion_transfer.py`` (its driver
trains; this file adds variants and scores them on **common windows**): a model with a 25-frame (1 s)
history needs 15 more observed frames than the paper's 10, so every variant here, whatever its history,
is scored on the windows that have 25 observed frames (the last 10 of them are the 10-frame models'
windows, bit for bit: windows are relative to the last observed frame), and the regime of a window is
the driver's (waist travel from the 10th-last observed frame to the last future frame over 1.36 s).
The 10-frame models are also scored on the driver's full window set (``full`` rows), which reproduces
the driver's numbers.

Each trained variant keeps its checkpoint (``last.pt``) and its forecasts on each eval set
(``pred-<set>.npy``, ``(N, 25, 7, 3)`` float32 metres, common windows) under ``--out``; ``--combine``
scores the mean forecast of several such runs (the deep ensemble) without training.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from manicast.data.episode import Episode
from manicast.data.io import read_episodes
from manicast.data.windows import WindowConfig, make_window_set
from manicast.forecast.checkpoint import network_shape
from manicast.forecast.training import recipe_config, train
from manicast.skeleton import FORECAST_JOINTS, WAIST_JOINT
from real_motion_transfer import _MS, HEADING, LOCOMOTION_MPS, VARIANTS, Variant, _mlp, score, split_tag
from transfer_data import HORIZON_FRAMES, EvalWindows, eval_windows, horizon_errors_mm, read_bandai

#: The longest history of any variant here (frames at 25 Hz): the common windows have this many.
LONG_HISTORY = 25
#: The driver's regime span: the paper's 10 observed frames plus 25 future ones.
REGIME_HISTORY = 10


def _hist(overrides: dict[str, Any], frames: int) -> dict[str, Any]:
    """``overrides`` with the MLP's history set to ``frames``."""
    return {**overrides, "model": {**overrides["model"], "history": frames}}


_BASES: dict[str, dict[str, Any]] = {
    "before": _mlp(),
    "dropout05_ms_pose": _mlp(0.5, True, _MS),
    "hist25": _hist(_mlp(), 25),
    "dropout05_ms_pose_hist25": _hist(_mlp(0.5, True, _MS), 25),
}
#: Variants: the four above at seed 0 and seeds 1-4 (``NAME_seedS``), the ensemble's members.
LEVERS: dict[str, Variant] = {
    **{name: Variant(o) for name, o in _BASES.items()},
    **{f"{name}_seed{s}": Variant({**o, "seed": s}) for name, o in _BASES.items() for s in range(1, 5)},
}
assert VARIANTS["before"] == LEVERS["before"] and VARIANTS["dropout05_ms_pose"] == LEVERS["dropout05_ms_pose"]


@dataclasses.dataclass(frozen=True)
class LongWindows:
    """Eval windows with :data:`LONG_HISTORY` observed frames and the driver's regimes.

    Attributes:
        history: ``(N, 25, 7, 3)`` float32 metres, local frame of the last observed frame.
        future: ``(N, 25, 7, 3)`` float32 metres, same frame.
        waist_speed_mps: ``(N,)`` the driver's regime speed (10 observed + 25 future frames).
    """

    history: np.ndarray
    future: np.ndarray
    waist_speed_mps: np.ndarray


def long_windows(episodes: Sequence[Episode]) -> LongWindows:
    """Stride-1 windows of ``episodes`` with 25 observed frames (``HEADING``), regimes as the driver's."""
    config = WindowConfig(heading=HEADING, history=LONG_HISTORY, joints=(*FORECAST_JOINTS, WAIST_JOINT))
    both = make_window_set(episodes, config)
    waist = np.stack([both.history[:, -REGIME_HISTORY, -1], both.future[:, -1, -1]], axis=1)
    span_s = (REGIME_HISTORY + config.horizon - 1) / config.model_rate_hz
    speed = np.linalg.norm(waist[:, 1, :2] - waist[:, 0, :2], axis=-1) / span_s
    return LongWindows(
        history=np.ascontiguousarray(both.history[:, :, :-1]),
        future=np.ascontiguousarray(both.future[:, :, :-1]),
        waist_speed_mps=speed,
    )


def predict(model: torch.nn.Module, lw: LongWindows) -> np.ndarray:
    """``(N, 25, 7, 3)`` forecasts of ``model`` from the last ``model.config.history`` frames of a window."""
    frames = network_shape(model).history
    history = np.ascontiguousarray(lw.history[:, -frames:])
    with torch.no_grad():
        model.eval()
        parts = [model(torch.from_numpy(history[i : i + 4096])).numpy() for i in range(0, len(history), 4096)]
    return np.concatenate(parts).astype(np.float32)


def score_pred(pred: np.ndarray, lw: LongWindows) -> dict[str, Any]:
    """Per-regime, per-horizon all-joints errors (mm) of ``pred`` and CUR, and the 1 s ratio (driver's)."""
    err = horizon_errors_mm(pred, lw.future)
    cur = horizon_errors_mm(np.repeat(lw.history[:, -1:], pred.shape[1], axis=1), lw.future)
    out: dict[str, Any] = {}
    for regime, mask in (
        ("in_place", lw.waist_speed_mps < LOCOMOTION_MPS),
        ("locomotion", lw.waist_speed_mps >= LOCOMOTION_MPS),
    ):
        if not mask.any():
            continue
        model_h = [float(err[mask, k - 1].mean()) for k in HORIZON_FRAMES]
        cur_h = [float(cur[mask, k - 1].mean()) for k in HORIZON_FRAMES]
        out[regime] = {
            "windows": int(mask.sum()),
            "model_mm": [round(x, 1) for x in model_h],
            "cur_mm": [round(x, 1) for x in cur_h],
            "fde_vs_cur_pct": round(100.0 * (model_h[-1] / cur_h[-1] - 1.0), 1),
        }
    return out


def _print(plan: str, name: str, scores: dict[str, Any], seconds: float | None = None) -> None:
    for set_name, per_regime in scores.items():
        for regime, s in per_regime.items():
            tail = "" if seconds is None else f" ({seconds:.0f} s)"
            print(
                f"{plan:14s} {name:34s} {set_name:13s} {regime:10s} n={s['windows']:6d} "
                f"model {'/'.join(f'{x:.0f}' for x in s['model_mm'])} "
                f"cur {'/'.join(f'{x:.0f}' for x in s['cur_mm'])} "
                f"1 s vs CUR {s['fde_vs_cur_pct']:+.1f} %{tail}",
                flush=True,
            )


def run(
    bandai: Sequence[Path], cmu: Path, stage: str, variants: Sequence[str], out: Path, cache: Path | None
) -> None:
    """Train each variant on the stage's plans; score on common (and, for 10 frames, full) windows."""
    b1, b2 = (read_bandai(d, cache) for d in bandai)
    subjects: dict[str, list[Episode]] = {}
    for ep in read_episodes(cmu):
        subjects.setdefault(ep.name.split("_")[0], []).append(ep)
    plans: dict[str, tuple[list[Episode], dict[str, list[Episode]]]] = {}
    if stage == "val":
        plans["val"] = (b2, {"bandai1": b1})
    else:
        for held in sorted(subjects):
            others = [ep for s, eps in sorted(subjects.items()) if s != held for ep in eps]
            plans[f"test_cmu{held}"] = (b1 + b2 + others, {f"cmu{held}": subjects[held]})
    for plan, (train_eps, eval_eps) in plans.items():
        longs = {k: long_windows(v) for k, v in eval_eps.items()}
        fulls: dict[str, EvalWindows] = {k: eval_windows(v, HEADING, stride=1) for k, v in eval_eps.items()}
        for k, lw in longs.items():  # what --combine scores against (temp file, then rename: 2 processes)
            tmp = out / f".{plan}-truth-{k}.{time.time_ns()}.npz"
            np.savez(tmp, history_last=lw.history[:, -1], future=lw.future, speed=lw.waist_speed_mps)
            tmp.replace(out / f"{plan}-truth-{k}.npz")
        for name in variants:
            run_dir = out / f"{plan}-{name}"
            config = recipe_config(
                "base", quick=True, device="cpu", heading=HEADING, **LEVERS[name].overrides
            )
            t0 = time.perf_counter()
            result = train(config, split_tag(train_eps), out=run_dir)
            seconds = time.perf_counter() - t0
            row: dict[str, Any] = {"train_s": round(seconds, 1), "train_windows": result.num_train_windows}
            row["common"] = {}
            for k, lw in longs.items():
                pred = predict(result.model, lw)
                np.save(run_dir / f"pred-{k}.npy", pred)
                row["common"][k] = score_pred(pred, lw)
            _print(plan, name, row["common"], seconds)
            if network_shape(result.model).history == REGIME_HISTORY:
                row["full"] = {f"{k}(full)": score(result.model, ew) for k, ew in fulls.items()}
                _print(plan, name, row["full"])
            (run_dir / "levers.json").write_text(json.dumps(row, indent=2) + "\n", encoding="utf-8")


def combine(runs: Sequence[Path], out: Path) -> dict[str, Any]:
    """Score the mean forecast of ``runs`` (their ``pred-<set>.npy``) on each set; prints the spread too."""
    plan = runs[0].name.split("-", 1)[0]
    res: dict[str, Any] = {}
    for truth in sorted(out.glob(f"{plan}-truth-*.npz")):
        k = truth.stem.split("-truth-", 1)[1]
        data = np.load(truth)
        lw = LongWindows(
            history=data["history_last"][:, None], future=data["future"], waist_speed_mps=data["speed"]
        )
        preds = np.stack([np.load(r / f"pred-{k}.npy") for r in runs])
        mean = preds.mean(axis=0)
        res[k] = score_pred(mean, lw)
        spread_mm = float(np.linalg.norm(preds - mean, axis=-1).mean() * 1000.0)
        res[k]["member_spread_mm"] = round(spread_mm, 1)
    name = f"mean of {len(runs)}: " + ",".join(r.name.split("-", 1)[1] for r in runs)
    _print(
        plan, name[:80], {k: {r: v for r, v in s.items() if r != "member_spread_mm"} for k, s in res.items()}
    )
    for k, s in res.items():
        print(f"{'':14s} member spread on {k}: {s['member_spread_mm']} mm (all windows, all horizons)")
    return res


def main() -> None:
    """Parse arguments, run or combine, print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bandai", type=Path, nargs=2, help="Bandai 1 and 2 data dirs")
    parser.add_argument("--cmu", type=Path, help="CMU ASF/AMC directory (subjects 01, 03)")
    parser.add_argument("--stage", choices=("val", "test"), default="val")
    parser.add_argument("--variants", default="before", help=f"comma-separated, of {list(LEVERS)}")
    parser.add_argument("--cache", type=Path, default=None, help="cache the parsed BVH here")
    parser.add_argument("--out", type=Path, required=True, help="runs, forecasts and truths go here")
    parser.add_argument("--combine", default=None, help="comma-separated run dirs to average (no training)")
    args = parser.parse_args()
    if args.combine:
        runs = [Path(r) for r in args.combine.split(",") if r]
        missing = [str(r) for r in runs if not r.is_dir()]
        if missing:
            parser.error(f"--combine: no such run dir {missing}")
        combine(runs, args.out)
        return
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = sorted(set(variants) - set(LEVERS))
    if unknown or not variants:
        parser.error(f"--variants: unknown {unknown} (expected some of {list(LEVERS)})")
    if args.bandai is None or args.cmu is None:
        parser.error("--bandai and --cmu are needed to train")
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    run(args.bandai, args.cmu, args.stage, variants, args.out, args.cache)


if __name__ == "__main__":
    main()
