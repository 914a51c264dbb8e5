"""Real-motion check of the Base forecaster: trained on real CMU motion, or on the generated corpus.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/real_motion_base.py [--cmu ../shared/data/cmu_mocap/asfamc]
        [--corpus-hours 0.3] [--seed 0] [--epochs N] [--models cmu,corpus] [--corpus-dir DIR]
        [--out DIR] [--json]

The issue's "Done when" (issue 9): Base pre-trained on the shared CMU subjects, and Base pre-trained
on the generated corpus, each beat CUR and CVM at 1 s on CMU trials not used for training.

* **Held-out rule** (fixed before any result was seen): the last trial of each subject (highest trial
  number: ``01_14``, ``03_04``) is the test set; the second-to-last of each subject (``01_13``,
  ``03_03``) validates the CMU-trained Base (picks its best epoch); every other trial trains it.
* **Base (CMU)**: ``recipe_config("base", quick=True)`` on the CMU training trials.
* **Base (corpus)**: the same recipe on ``--corpus-hours`` of generated corpus
  (:func:`manicast.data.synth.corpus.write_corpus`, seed ``--seed``), validated on the corpus's own
  val split; it never sees CMU.
* **Evaluation**: :func:`manicast.forecast.evaluate.evaluate` on every stride-1 window of the held-out
  trials (10 frames in, 25 out, 25 Hz: the horizon is 1 s), with CUR (hold the last pose) and CVM
  (constant velocity). Errors in millimetres: all-joints ADE and FDE (FDE = error at 1 s), wrists
  ADE and FDE.

``--corpus-dir DIR`` pre-trains on an existing corpus (e.g. one written by another version of the
generator) instead of generating one. ``--models corpus`` trains only the corpus Base (e.g. to
re-measure a corpus change; the CMU Base is deterministic for a seed). Prints a table (or ``--json``)
and writes ``results.json`` under ``--out`` (default: a temporary directory, removed afterwards).
Runtime (``OMP_NUM_THREADS=1``, measured under heavy shared load on 2 CPU cores, with the quick
profile of 20 epochs): 4 min for the CMU Base, 12-22 min for the corpus Base.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path

import torch

from manicast.data.episode import Episode
from manicast.data.io import read_episodes
from manicast.data.synth.corpus import write_corpus
from manicast.data.windows import WindowConfig, make_window_set
from manicast.forecast.baselines import ConstantVelocity, CurrentPose
from manicast.forecast.evaluate import ALL, evaluate
from manicast.forecast.inference import ModelForecaster
from manicast.forecast.training import recipe_config, train
from manicast.rundirs import new_run_dir

DEFAULT_CMU = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "cmu_mocap" / "asfamc"
METRICS = ("all_joints_ade", "all_joints_fde", "wrists_ade", "wrists_fde")


def split_cmu(episodes: list[Episode]) -> dict[str, list[Episode]]:
    """The held-out rule: per subject, last trial -> test, second-to-last -> val, the rest -> train.

    Trials are ordered by name (``01_01`` ... ``01_14``); each returned episode carries
    ``metadata["split"]``. A subject with a single trial only trains; with two, it has no val trial.
    """
    by_subject: dict[str, list[Episode]] = {}
    for ep in episodes:
        by_subject.setdefault(str(ep.metadata.get("subject", ep.name.split("_")[0])), []).append(ep)
    out: dict[str, list[Episode]] = {"train": [], "val": [], "test": []}
    for subject in sorted(by_subject):
        trials = sorted(by_subject[subject], key=lambda e: e.name)
        labels = ["train"] * len(trials)
        if len(trials) >= 2:
            labels[-1] = "test"
        if len(trials) >= 3:
            labels[-2] = "val"
        for ep, label in zip(trials, labels, strict=True):
            out[label].append(dataclasses.replace(ep, metadata={**ep.metadata, "split": label}))
    return out


def run(
    cmu: Path,
    corpus_hours: float,
    seed: int,
    epochs: int | None,
    out: Path,
    models: tuple[str, ...] = ("cmu", "corpus"),
    corpus_dir: Path | None = None,
) -> dict:
    """Train the Base models (``models``: ``"cmu"``, ``"corpus"``), evaluate them with CUR and CVM.

    Returns:
        ``{"held_out": [...], "train_trials": [...], "windows": n, "models": {name: {metric: mm}},
        "train": {name: {...}}, "corpus": {...}}``.
    """
    splits = split_cmu(list(read_episodes(cmu)))
    if not splits["test"] or not splits["val"]:
        raise ValueError(f"{cmu}: need subjects with >= 3 trials for the held-out rule")
    overrides = {"device": "cpu", "seed": seed, "epochs": epochs}
    timings: dict[str, float] = {}

    config = recipe_config("base", quick=True, **overrides)
    runs = {}
    corpus_summary: dict = {}
    if "cmu" in models:
        t0 = time.perf_counter()
        runs["base_cmu"] = train(config, splits["train"] + splits["val"], out=out / "base_cmu")
        timings["train_base_cmu_s"] = time.perf_counter() - t0
    if "corpus" in models:
        if corpus_dir is None:
            t0 = time.perf_counter()
            corpus_dir = out / "corpus"
            corpus_summary = write_corpus(corpus_dir, hours=corpus_hours, seed=seed)
            timings["generate_corpus_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        runs["base_corpus"] = train(config, corpus_dir, out=out / "base_corpus")
        timings["train_base_corpus_s"] = time.perf_counter() - t0

    windows = make_window_set(splits["test"], WindowConfig(heading=config.heading, stride=1))
    forecasters = [
        CurrentPose(),
        ConstantVelocity(),
        *(ModelForecaster(r.model, name=name, heading=config.heading) for name, r in runs.items()),
    ]
    result = evaluate(forecasters, windows, by_task=False, dataset=f"{cmu} held-out trials")
    models = {
        name: {m: round(result.metrics[ALL][name][m].mean_mm, 2) for m in METRICS} for name in result.models
    }
    ses = {name: {m: round(result.metrics[ALL][name][m].se_mm, 2) for m in METRICS} for name in result.models}
    return {
        "held_out": [ep.name for ep in splits["test"]],
        "val_trials": [ep.name for ep in splits["val"]],
        "train_trials": [ep.name for ep in splits["train"]],
        "windows": len(windows),
        "models": models,
        "se_mm": ses,
        "train": {
            name: {
                "windows": r.num_train_windows,
                "epochs": r.config.epochs,
                "best_epoch": r.best_epoch,
                "best_val_loss_mm": round(r.best_val_loss_mm, 2),
            }
            for name, r in runs.items()
        },
        "corpus": {
            "dir": str(corpus_dir) if corpus_dir is not None else None,
            "hours": corpus_hours,
            "seed": seed,
            "episodes": corpus_summary.get("episodes"),
        },
        "timings_s": {k: round(v, 1) for k, v in timings.items()},
    }


def _table(res: dict) -> str:
    lines = [
        f"held-out CMU trials {', '.join(res['held_out'])}: {res['windows']} windows (1 s horizon), mm",
        f"{'model':<12}" + "".join(f"{m:>16}" for m in METRICS),
    ]
    for name, row in res["models"].items():
        lines.append(f"{name:<12}" + "".join(f"{row[m]:>16.1f}" for m in METRICS))
    cur, cvm = res["models"]["cur"], res["models"]["cvm"]
    for name in [m for m in res["models"] if m.startswith("base_")]:
        row = res["models"][name]
        beats = all(row[m] < min(cur[m], cvm[m]) for m in ("all_joints_ade", "all_joints_fde"))
        lines.append(f"{name} beats CUR and CVM on all-joints ADE and FDE: {beats}")
    return "\n".join(lines)


def main() -> None:
    """Parse arguments, run, print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cmu", type=Path, default=DEFAULT_CMU, help="CMU ASF/AMC directory")
    parser.add_argument("--corpus-hours", type=float, default=0.3, help="generated corpus size (h)")
    parser.add_argument("--seed", type=int, default=0, help="corpus and training seed")
    parser.add_argument("--epochs", type=int, default=None, help="override the quick profile's epochs")
    parser.add_argument("--models", default="cmu,corpus", help="Base models to train: cmu, corpus or both")
    parser.add_argument("--corpus-dir", type=Path, default=None, help="pre-train on this existing corpus")
    parser.add_argument(
        "--out", type=Path, default=None, help="keep runs and results.json here (a new or empty directory)"
    )
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) if args.out is None else new_run_dir(args.out, "real_motion_base")
        models = tuple(m.strip() for m in args.models.split(",") if m.strip())
        if not models or set(models) - {"cmu", "corpus"}:
            parser.error(f"--models: expected cmu, corpus or cmu,corpus (got {args.models!r})")
        res = run(args.cmu, args.corpus_hours, args.seed, args.epochs, out, models, args.corpus_dir)
        (out / "results.json").write_text(json.dumps(res, indent=2) + "\n", encoding="utf-8")
    print(json.dumps(res, indent=2) if args.json else _table(res))


if __name__ == "__main__":
    main()
