"""Would shrinking a Base's forecast towards holding still (CUR) make it beat CUR in place? Validation only.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/real_motion_shrinkage.py CHECKPOINT \\
        --bandai BANDAI/Bandai-Namco-Research-Motiondataset-{1,2}/data [--cache DIR] [--json]

Issue 21 part 3 ("learning that transfers"), a diagnostic of ``docs/real_motion.md``. ``CHECKPOINT`` is a
validation model of ``real_motion_transfer.py`` (trained on Bandai 2 with every 20th file held out,
``--stage val``). Its forecast offsets from the last observed pose are multiplied by a gain per
forecast step and per bin of the waist's horizontal speed over the *history* (observable when
forecasting; bins :data:`SPEED_BINS_MPS`), each gain the least-squares one ``<p, t> / <p, p>`` of the
forecast offsets ``p`` against the true ones ``t`` on a fitting set, clipped to ``[0, 1.5]``. Two
fitting sets: (a) the run's own held-out Bandai 2 files (what a trainer could fit on by itself), (b)
the odd-numbered files of Bandai 1 (an unseen corpus, which a user would have to supply). Both are
scored on the even-numbered files of Bandai 1, per regime (the waist's travel over the whole window,
:data:`~real_motion_transfer.LOCOMOTION_MPS`), against the raw forecast and CUR on the same windows.
Nothing here touches the test subjects.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from manicast.data.episode import Episode  # noqa: E402
from manicast.data.windows import WindowConfig, make_window_set  # noqa: E402
from manicast.forecast.checkpoint import load_checkpoint  # noqa: E402
from manicast.skeleton import FORECAST_JOINTS, WAIST_JOINT  # noqa: E402
from real_motion_transfer import HEADING, LOCOMOTION_MPS  # noqa: E402
from transfer_data import HORIZON_FRAMES, read_bandai  # noqa: E402

#: Edges of the history waist-speed bins, m/s (the last bin is open).
SPEED_BINS_MPS = (0.0, 0.1, 0.2, 0.35, 0.6)
GAIN_RANGE = (0.0, 1.5)


def windows(episodes: Sequence[Episode]) -> dict[str, np.ndarray]:
    """Stride-1 windows: history, future (7 joints, local frame), waist speed over window and history."""
    config = WindowConfig(heading=HEADING, stride=1, joints=(*FORECAST_JOINTS, WAIST_JOINT))
    w = make_window_set(episodes, config)
    waist = w.history[:, :, -1]  # (N, T_hist, 3), the last frame at the origin
    span_s = (config.history + config.horizon - 1) / config.model_rate_hz
    history_s = (config.history - 1) / config.model_rate_hz
    return {
        "history": np.ascontiguousarray(w.history[:, :, :-1]),
        "future": np.ascontiguousarray(w.future[:, :, :-1]),
        "window_mps": np.linalg.norm(w.future[:, -1, -1, :2] - waist[:, 0, :2], axis=-1) / span_s,
        "history_mps": np.linalg.norm(waist[:, -1, :2] - waist[:, 0, :2], axis=-1) / history_s,
    }


def offsets(model: torch.nn.Module, history: np.ndarray) -> np.ndarray:
    """The model's forecast minus the last observed pose, ``(N, T_fut, J, 3)`` metres."""
    with torch.no_grad():
        model.eval()
        pred = np.concatenate(
            [model(torch.from_numpy(history[i : i + 4096])).numpy() for i in range(0, len(history), 4096)]
        )
    return pred - history[:, -1:]


def speed_bin(history_mps: np.ndarray) -> np.ndarray:
    """The bin of each window's history waist speed."""
    return np.clip(np.digitize(history_mps, SPEED_BINS_MPS) - 1, 0, len(SPEED_BINS_MPS) - 1)


def fit_gains(off: np.ndarray, true: np.ndarray, history_mps: np.ndarray, least: int = 50) -> np.ndarray:
    """``(bins, T_fut)`` least-squares gains of ``off`` against ``true`` (1 where a bin has < ``least``)."""
    bins = speed_bin(history_mps)
    gains = np.ones((len(SPEED_BINS_MPS), off.shape[1]))
    for b in range(len(SPEED_BINS_MPS)):
        mask = bins == b
        if mask.sum() >= least:
            p, t = off[mask], true[mask]
            gains[b] = np.clip((p * t).sum(axis=(0, 2, 3)) / (p * p).sum(axis=(0, 2, 3)), *GAIN_RANGE)
    return gains


def score(pred: np.ndarray, s: dict[str, np.ndarray]) -> dict[str, Any]:
    """Per regime: mm at the reported horizons and the 1 s error vs CUR, per cent."""
    err = np.linalg.norm(pred - s["future"], axis=-1).mean(-1) * 1000.0
    cur = np.linalg.norm(s["history"][:, -1:] - s["future"], axis=-1).mean(-1) * 1000.0
    out = {}
    for regime, mask in (
        ("in_place", s["window_mps"] < LOCOMOTION_MPS),
        ("locomotion", s["window_mps"] >= LOCOMOTION_MPS),
    ):
        mm = [float(err[mask, k - 1].mean()) for k in HORIZON_FRAMES]
        out[regime] = {
            "windows": int(mask.sum()),
            "mm": [round(x, 1) for x in mm],
            "vs_cur_pct": round(100.0 * (mm[-1] / float(cur[mask, -1].mean()) - 1.0), 1),
        }
    return out


def run(checkpoint: Path, bandai: Sequence[Path], cache: Path | None) -> dict[str, Any]:
    """Fit the gains on each fitting set and score raw and shrunk forecasts on Bandai 1's even files."""
    model, _ = load_checkpoint(checkpoint)
    b1, b2 = (read_bandai(d, cache) for d in bandai)
    sets = {
        "bandai2_held_out": windows([ep for i, ep in enumerate(b2) if i % 20 == 7]),
        "bandai1_odd": windows(b1[1::2]),
        "bandai1_even": windows(b1[0::2]),
    }
    off = {name: offsets(model, s["history"]) for name, s in sets.items()}
    target = sets["bandai1_even"]
    last = target["history"][:, -1:]
    res: dict[str, Any] = {
        "checkpoint": str(checkpoint),
        "bins_mps": SPEED_BINS_MPS,
        "raw": score(last + off["bandai1_even"], target),
    }
    for fit_on in ("bandai2_held_out", "bandai1_odd"):
        s = sets[fit_on]
        gains = fit_gains(off[fit_on], s["future"] - s["history"][:, -1:], s["history_mps"])
        shrunk = last + off["bandai1_even"] * gains[speed_bin(target["history_mps"])][:, :, None, None]
        res[f"fit_{fit_on}"] = {
            "gains": [[round(float(g[k - 1]), 2) for k in HORIZON_FRAMES] for g in gains],
            "scores": score(shrunk, target),
        }
    return res


def main() -> None:
    """Parse arguments, run, print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", type=Path, help="a --stage val model of real_motion_transfer.py")
    parser.add_argument("--bandai", type=Path, nargs=2, required=True, help="Bandai 1 and 2 data dirs")
    parser.add_argument("--cache", type=Path, default=None, help="cache of the parsed BVH")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args()
    torch.set_num_threads(1)
    res = run(args.checkpoint, args.bandai, args.cache)
    if args.json:
        print(json.dumps(res, indent=2))
        return
    rows = [("raw", res["raw"])] + [(k, v["scores"]) for k, v in res.items() if k.startswith("fit_")]
    for name, scores in rows:
        for regime, s in scores.items():
            mm = "/".join(f"{x:.0f}" for x in s["mm"])
            print(f"{name:22s} {regime:10s} n={s['windows']:6d} {mm} mm, 1 s vs CUR {s['vs_cur_pct']:+.1f} %")
    for k, v in res.items():
        if k.startswith("fit_"):
            print(f"gains {k} (rows: history waist speed bins from {SPEED_BINS_MPS} m/s; 40 ms ... 1 s):")
            for g in v["gains"]:
                print("   ", " ".join(f"{x:.2f}" for x in g))


if __name__ == "__main__":
    main()
