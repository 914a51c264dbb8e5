"""Persistence of motion on real recordings, on the generated corpus, and in a Base's forecasts (issue 21).

Usage::

    OMP_NUM_THREADS=1 python benchmarks/corpus_persistence.py \\
        [--bandai BANDAI/Bandai-Namco-Research-Motiondataset-{1,2}/data] \\
        [--cmu ../shared/data/cmu_mocap/asfamc] [--kth ../shared/data/kth_handover_sample] \\
        [--corpus-hours 0.2] [--tasks] [--checkpoints A.pt B.pt ...] [--cache DIR] [--json]

Part 1 prints :func:`manicast.data.synth.forecastability.persistence_statistics` (stride 1) for every
source given: Bandai Namco 1 and 2 (read as ``transfer_data.py`` reads them; all files, then each
in-place content: every content that is not a walk, run or dash), CMU subjects 01 and 03, the KTH
handover, ``--corpus-hours`` of generated corpus (seed 0, in memory), and with ``--tasks`` the episode
generator's three tasks (``generate_episodes(0, quick=True)``); the corpus's in-place persistence is
also printed per activity (``metadata["activities"]``: the activity the window's last observed frame
lies in).

Part 2 (``--checkpoints``): each Base on the stride-1 windows of CMU 01 + 03 and of KTH (heading
canonical), split by :func:`manicast.data.regimes.window_waist_speed` (0.30 m/s): the all-joints error
in mm at 40 / 120 / 280 / 520 ms / 1 s beside CUR's, the 1 s error vs CUR, and the persistence of the
forecast (:func:`~manicast.data.synth.forecastability.persistence_ratio` of the forecast future) beside
the truth's, over the same joint-windows moving faster than 0.3 m/s: a forecast more persistent than
the truth extrapolates the last motion further than the person carries it on. With
``--corpus-hours``, the Bases are also scored on six one-minute corpus episodes of seed 1 (people that
a corpus Base of seed 0 never saw).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from manicast.data.episode import Episode
from manicast.data.io import read_episodes
from manicast.data.regimes import LOCOMOTION_MIN_SPEED_M_S, window_waist_speed
from manicast.data.synth.forecastability import (
    PERSISTENCE_FRAMES,
    PERSISTENCE_MIN_SPEED,
    persistence_ratio,
    persistence_statistics,
)
from manicast.data.windows import WindowConfig, make_window_set
from manicast.forecast.checkpoint import load_checkpoint

sys.path.insert(0, str(Path(__file__).resolve().parent))
from transfer_data import HORIZON_FRAMES, content_of, horizon_errors_mm, read_bandai  # noqa: E402

KEYS = (
    "persistence_in_place_120ms",
    "persistence_in_place_280ms",
    "persistence_in_place_520ms",
    "persistence_in_place_1000ms",
    "persistence_in_place_samples",
    "persistence_in_place_body_1000ms",
    "persistence_locomotion_120ms",
    "persistence_locomotion_1000ms",
    "in_place_wrist_speed_p50",
    "in_place_wrist_speed_p90",
    "in_place_wrist_moving_share",
    "in_place_stroke_s_p50",
    "in_place_reversal_share",
    "in_place_strokes",
)


def data_part(sources: dict[str, list[Episode]]) -> dict[str, dict[str, float]]:
    """Persistence statistics of each named source (printed as they come)."""
    out: dict[str, dict[str, float]] = {}
    print("source".ljust(34) + " ".join(k.replace("persistence_", "p_")[:16].rjust(16) for k in KEYS))
    for name, episodes in sources.items():
        try:
            values = persistence_statistics(episodes).values
        except ValueError as err:
            print(f"{name}: {err}")
            continue
        out[name] = values
        print(name.ljust(34) + " ".join(f"{values[k]:16.3g}" for k in KEYS), flush=True)
    return out


def _per_trial(
    ws: Any,
    mask: np.ndarray,
    moving: np.ndarray,
    err: np.ndarray,
    cur: np.ndarray,
    truth_r: np.ndarray,
    pred_r: np.ndarray,
) -> dict[str, dict[str, float]]:
    """In-place rows per recording: windows, 1 s vs CUR, 1 s persistence of truth and forecast."""
    rows: dict[str, dict[str, float]] = {}
    for e, trial in enumerate(ws.episode_names):
        sel = mask & (ws.episode == e)
        if sel.sum() < 25:
            continue
        m = moving & sel[:, None]
        rows[trial] = {
            "windows": int(sel.sum()),
            "fde_vs_cur_pct": round(100.0 * (err[sel, -1].mean() / cur[sel, -1].mean() - 1.0), 1),
            "persistence_truth_1s": round(float(truth_r[m][:, -1].mean()), 3) if m.any() else math.nan,
            "persistence_forecast_1s": round(float(pred_r[m][:, -1].mean()), 3) if m.any() else math.nan,
        }
        r = rows[trial]
        print(
            f"      {trial:8s} in place n={r['windows']:5d} 1 s vs CUR {r['fde_vs_cur_pct']:+6.1f} %  "
            f"persistence at 1 s truth {r['persistence_truth_1s']:.2f} "
            f"forecast {r['persistence_forecast_1s']:.2f}"
        )
    return rows


def model_part(checkpoint: Path, sets: dict[str, list[Episode]]) -> dict[str, Any]:
    """Per-regime, per-horizon errors and forecast persistence of one checkpoint on each set."""
    model, _ = load_checkpoint(checkpoint)
    model.eval()
    config = WindowConfig(heading="canonical")
    out: dict[str, Any] = {}
    for name, episodes in sets.items():
        ws = make_window_set(episodes, config)
        speed = window_waist_speed(ws, episodes)
        with torch.no_grad():
            pred = np.concatenate(
                [model(torch.from_numpy(ws.history[i : i + 4096])).numpy() for i in range(0, len(ws), 4096)]
            )
        err = horizon_errors_mm(pred, ws.future)
        cur = horizon_errors_mm(np.repeat(ws.history[:, -1:], ws.future.shape[1], axis=1), ws.future)
        truth_r, sp = persistence_ratio(ws.history, ws.future, PERSISTENCE_FRAMES)
        pred_r, _ = persistence_ratio(ws.history, pred, PERSISTENCE_FRAMES)
        moving = sp * config.model_rate_hz > PERSISTENCE_MIN_SPEED
        for regime, mask in (
            ("in_place", speed < LOCOMOTION_MIN_SPEED_M_S),
            ("locomotion", speed >= LOCOMOTION_MIN_SPEED_M_S),
        ):
            if not mask.any():
                continue
            m = moving & mask[:, None]
            model_h = [float(err[mask, k - 1].mean()) for k in HORIZON_FRAMES]
            cur_h = [float(cur[mask, k - 1].mean()) for k in HORIZON_FRAMES]
            out[f"{name}:{regime}"] = {
                "windows": int(mask.sum()),
                "model_mm": [round(x, 1) for x in model_h],
                "cur_mm": [round(x, 1) for x in cur_h],
                "fde_vs_cur_pct": round(100.0 * (model_h[-1] / cur_h[-1] - 1.0), 1),
                "persistence_truth": [round(float(x), 3) for x in truth_r[m].mean(axis=0)],
                "persistence_forecast": [round(float(x), 3) for x in pred_r[m].mean(axis=0)],
                "moving_joint_windows": int(m.sum()),
            }
            row = out[f"{name}:{regime}"]
            if regime == "in_place" and name == "cmu":
                row["per_trial"] = _per_trial(ws, mask, moving, err, cur, truth_r, pred_r)
            print(
                f"{checkpoint.parent.name:>12s} {name:12s} {regime:10s} n={row['windows']:6d} "
                f"model {'/'.join(f'{x:.0f}' for x in model_h)} cur {'/'.join(f'{x:.0f}' for x in cur_h)} "
                f"1 s vs CUR {row['fde_vs_cur_pct']:+.1f} %  persistence truth "
                f"{'/'.join(f'{x:.2f}' for x in row['persistence_truth'])} forecast "
                f"{'/'.join(f'{x:.2f}' for x in row['persistence_forecast'])}",
                flush=True,
            )
    return out


def corpus_by_activity(episodes: Sequence[Episode]) -> dict[str, list[float]]:
    """In-place persistence of corpus windows per activity (the one the last observed frame lies in).

    Returns activity -> ``[persistence at 120, 280, 520, 1000 ms, moving joint-windows]``.
    """
    acc: dict[str, list[np.ndarray]] = {}
    for ep in episodes:
        ws = make_window_set([ep], WindowConfig())
        still = window_waist_speed(ws, [ep]) < LOCOMOTION_MIN_SPEED_M_S
        ratios, speed = persistence_ratio(ws.history, ws.future, PERSISTENCE_FRAMES)
        moving = speed * WindowConfig().model_rate_hz > PERSISTENCE_MIN_SPEED
        spans = ep.metadata["activities"]
        for i in np.flatnonzero(still):
            kind = next((k for k, a, b in spans if a <= ws.time_s[i] < b), "none")
            acc.setdefault(kind, []).append(ratios[i][moving[i]])
    out: dict[str, list[float]] = {}
    for kind, parts in sorted(acc.items()):
        arr = np.concatenate(parts)
        if arr.shape[0]:
            out[kind] = [round(float(x), 3) for x in arr.mean(axis=0)] + [float(arr.shape[0])]
            print(f"  corpus in place, {kind:12s} {out[kind]}", flush=True)
    return out


def bandai_sources(directories: Sequence[Path], cache: Path | None) -> dict[str, list[Episode]]:
    """Each Bandai release, then each of its in-place contents (not a walk, run or dash)."""
    sources: dict[str, list[Episode]] = {}
    for directory in directories:
        episodes = read_bandai(directory, cache)
        tag = "bandai" + str(episodes[0].metadata.get("corpus", directory))[-1]
        sources[tag] = episodes
        by: dict[str, list[Episode]] = {}
        for ep in episodes:
            by.setdefault(content_of(ep), []).append(ep)
        for content, eps in sorted(by.items()):
            if not any(w in content for w in ("walk", "run", "dash")):
                sources[f"{tag}:{content}"] = eps
    return sources


def main(argv: Sequence[str] | None = None) -> None:
    """Parse arguments, measure, print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bandai", type=Path, nargs="*", default=[], help="Bandai data dirs")
    parser.add_argument("--cmu", type=Path, default=None, help="CMU ASF/AMC directory (subjects 01, 03)")
    parser.add_argument("--kth", type=Path, default=None, help="KTH handover sample directory")
    parser.add_argument("--corpus-hours", type=float, default=0.0, help="hours of generated corpus (seed 0)")
    parser.add_argument("--tasks", action="store_true", help="also the episode generator's three tasks")
    parser.add_argument("--checkpoints", type=Path, nargs="*", default=[], help="Base checkpoints")
    parser.add_argument("--cache", type=Path, default=None, help="cache the parsed Bandai BVH here")
    parser.add_argument("--json", action="store_true", help="print JSON at the end")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    sources = bandai_sources(args.bandai, args.cache)
    sets: dict[str, list[Episode]] = {}
    if args.cmu is not None:
        cmu = list(read_episodes(args.cmu))
        for subject in ("01", "03"):
            sources[f"cmu{subject}"] = [ep for ep in cmu if ep.metadata.get("subject") == subject]
        sets["cmu"] = cmu
    if args.kth is not None:
        sources["kth"] = sets["kth"] = list(read_episodes(args.kth))
    if args.corpus_hours > 0:
        from manicast.data.synth.corpus import EPISODE_S, corpus_episode

        n = math.ceil(args.corpus_hours * 3600 / EPISODE_S)
        sources[f"corpus {args.corpus_hours} h"] = [corpus_episode(i, 0, EPISODE_S) for i in range(n)]
    if args.checkpoints and args.corpus_hours > 0:
        from manicast.data.synth.corpus import corpus_episode

        # six one-minute episodes of seed 1: people no corpus Base of seed 0 trained on
        sets["corpus_seed1"] = [corpus_episode(i, 1) for i in range(6)]
    if args.tasks:
        from manicast.data.synth.generate import generate_episodes

        generated = [g.episode for g in generate_episodes(0, quick=True)]
        for task in sorted({ep.task for ep in generated if ep.task}):
            sources[f"generated {task}"] = [ep for ep in generated if ep.task == task]
    res: dict[str, Any] = {"data": data_part(sources), "models": {}}
    corpus = [eps for name, eps in sources.items() if name.startswith("corpus")]
    if corpus:
        res["corpus_by_activity"] = corpus_by_activity(corpus[0])
    for checkpoint in args.checkpoints:
        res["models"][str(checkpoint)] = model_part(checkpoint, sets)
    if args.json:
        print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
