"""Does a Base trained on real mocap beat holding still (CUR) on people it never saw? Per regime, per horizon.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/real_motion_transfer.py \\
        --bandai BANDAI/Bandai-Namco-Research-Motiondataset-{1,2}/data \\
        --cmu ../shared/data/cmu_mocap/asfamc [--stage val|val_linear|test|done|all] \\
        [--variants before,chosen,...] [--cache DIR] [--out DIR] [--json]

Issue 21 part 3 ("learning that transfers"). Every number is the all-joints error (mean over the 7
forecast joints of the L2 distance, mm) at 40 / 120 / 280 / 520 ms / 1 s (25 Hz model frames 1, 3, 7,
13, 25), on every stride-1 window of the held-out recordings, ``--heading canonical``; "vs CUR" is the
1 s error (FDE) relative to CUR's on the same windows.

**Protocol** (fixed and committed before any test number was looked at):

* **Data.** Bandai Namco Research Motion Dataset 1 (174 BVH here, 0.30 h: walk/run/dash and 10
  in-place contents: bow, bye, byebye, call, guide, respond, punch, kick, slash, dance) and 2 (2,902
  BVH, 3.56 h: walk, run, turns, and wave / raise hands), read with the joint map of
  ``transfer_data.py``; CMU subjects 01 (playground, 14 trials) and 03 (uneven terrain, 4 trials),
  ASF/AMC. The Bandai JSON names no actor and all files share one skeleton, so a held-out *actor*
  cannot be formed; the held-out unit for validation is the other Bandai release.
* **Validation** (every choice is made here): train on Bandai 2 (every 20th file is the run's internal
  validation, for the best-epoch bookkeeping only; the model of the last epoch is scored), score on
  all of Bandai 1 (other session, other contents and styles: its in-place contents are not in Bandai
  2). Primary criterion: in-place 1 s error vs CUR (lower is better), subject to locomotion staying at
  least 50 % below CUR.
* **Test** (leave one CMU subject out; reported as measured, nothing chosen on it): train on Bandai 1 +
  Bandai 2 + CMU 01, score CMU 03; train on Bandai 1 + Bandai 2 + CMU 03, score CMU 01 (internal
  validation: every 20th recording, bookkeeping only). The "Done when" run (all four sources) is timed
  on its own (``--stage done``; ``all`` runs every stage).
* **Regimes.** A window is *locomotion* when the waist's horizontal travel from its first observed
  frame to its last future frame, divided by that time (1.36 s), is at least 0.35 m/s, else
  *in-place*. 0.35 m/s is the threshold that best separates Bandai 1's locomotion contents (walk*,
  run, dash) from its in-place ones (3.5 % of windows misclassified; 0.30: 3.7 %, 0.40: 3.8 %).
* ``--stage corpus`` (added 2026-12-24, session 5): the Base of a generated corpus alone (the role
  AMASS plays; what ``reproduce`` pre-trains by default), for changes of the generator. Variants
  ``corpus_only*`` (0.5 h of corpus, corpus seed 0 / 1 / 2, the corpus's own val split for the
  bookkeeping) are scored on Bandai 1 (validation: a generator calibrated on Bandai 1 is not
  validated by it) and on CMU 01, CMU 03 and, with ``--kth``, the KTH handover sample (test).
* ``--stage val_linear`` (added 2026-12-24, session 4): validation with Bandai 1 brought to 25 Hz by
  linear interpolation first, so that its truth lies at exact 40 ms steps (the release's nearest
  frames of a 30 fps file step 33 or 67 ms); for choosing ``TrainConfig.resample``.

Variants (:data:`VARIANTS`): ``before`` is the quick profile as it was (issue 21's baseline); the
others change one thing or combine what validation kept (see ``docs/real_motion.md`` for the table).
Prints a table (or ``--json``) and writes ``results.json`` under ``--out`` (default: a temporary
directory).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pickle
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from manicast.data.episode import Episode
from manicast.data.io import read_episodes
from manicast.forecast.training import recipe_config, train
from manicast.forecast.training.recipes import REAL_MOTION_BASE
from manicast.rundirs import new_run_dir
from transfer_data import (
    HORIZON_FRAMES,
    EvalWindows,
    eval_windows,
    horizon_errors_mm,
    read_bandai,
    resample_linear,
)

#: Locomotion when the waist travels at least this fast over the window (m/s); see the docstring.
LOCOMOTION_MPS = 0.35
HEADING = "canonical"


@dataclasses.dataclass(frozen=True)
class Variant:
    """One training variant: TrainConfig overrides on top of the quick profile, and the data it adds.

    Attributes:
        overrides: :func:`~manicast.forecast.training.recipe_config` overrides.
        corpus_hours: hours of generated corpus added to the training data.
        linear_bandai: resample the Bandai training files to 25 Hz by linear interpolation first.
        corpus_seed: the generated corpus's seed.
    """

    overrides: dict[str, Any]
    corpus_hours: float = 0.0
    linear_bandai: bool = False
    corpus_seed: int = 0


def _mlp(
    dropout: float = 0.0,
    pose: bool = False,
    augment: dict[str, Any] | None = None,
    waist: bool = False,
    per_frame: bool = False,
    **kw: Any,
) -> dict[str, Any]:
    """Overrides of an MLP Base: the quick size, this dropout, pose and waist input, augmentation."""
    model = {"hidden": 512, "layers": 2, "dropout": dropout, "pose_input": pose}
    if waist:
        model.update(waist_input=True, per_frame_waist=per_frame)
    return {"model": model, "augment": augment, "max_iterations": 4000, **kw}


_MS = {"mirror": True, "scale": 0.1}
#: The variants measured on validation (docs/real_motion.md); ``before`` is the quick profile (issue 21's
#: baseline), ``chosen`` the validation choice (:data:`~manicast.forecast.training.recipes.REAL_MOTION_BASE`).
VARIANTS: dict[str, Variant] = {
    "before": Variant(_mlp()),
    "iters16000": Variant(_mlp(max_iterations=16000)),
    "speeds": Variant(_mlp(augment={"speeds": (0.8, 1.25)})),
    "mirror_scale": Variant(_mlp(augment=_MS)),
    "pose": Variant(_mlp(pose=True)),
    "dropout03": Variant(_mlp(0.3)),
    "dropout05": Variant(_mlp(0.5)),
    "dropout05_iters2000": Variant(_mlp(0.5, max_iterations=2000)),
    "dropout05_iters8000": Variant(_mlp(0.5, max_iterations=8000)),
    "dropout05_ms": Variant(_mlp(0.5, augment=_MS)),
    "dropout05_ms_lean10": Variant(_mlp(0.5, augment={**_MS, "lean_deg": 10.0})),
    "dropout05_ms_lean20": Variant(_mlp(0.5, augment={**_MS, "lean_deg": 20.0})),
    "dropout05_ms_pose": Variant(_mlp(0.5, True, _MS)),
    "dropout05_ms_pose_iters8000": Variant(_mlp(0.5, True, _MS, max_iterations=8000)),
    "dropout05_ms02_pose": Variant(_mlp(0.5, True, {"mirror": True, "scale": 0.2})),
    "corpus05": Variant(_mlp(), 0.5),
    "corpus2": Variant(_mlp(), 2.0),
    "corpus2_dropout05": Variant(_mlp(0.5), 2.0),
    "corpus2_dropout05_ms": Variant(_mlp(0.5, augment=_MS), 2.0),
    "corpus2_dropout05_sway5cm": Variant(_mlp(0.5, augment={"sway_m": 0.05}), 2.0),
    "corpus2_dropout05_linear": Variant(_mlp(0.5), 2.0, linear_bandai=True),
    "corpus2_dropout05_ms_pose": Variant(_mlp(0.5, True, _MS), 2.0),
    "chosen": Variant(dict(REAL_MOTION_BASE)),
    # The waist's own history as an input (MLPConfig.waist_input; 2026-12-24, docs/real_motion.md).
    "waist": Variant(_mlp(waist=True)),
    "waist_frame": Variant(_mlp(waist=True, per_frame=True)),
    "waist_linear": Variant(_mlp(waist=True), linear_bandai=True),
    "dropout05_waist": Variant(_mlp(0.5, waist=True)),
    "dropout05_ms_waist": Variant(_mlp(0.5, augment=_MS, waist=True)),
    "dropout05_ms_pose_waist": Variant(_mlp(0.5, True, _MS, waist=True)),
    "dropout05_ms_pose_waist_frame": Variant(_mlp(0.5, True, _MS, waist=True, per_frame=True)),
    # Fast in-place motion that reverses (Bandai 2's waves played 1.5x and 2x), with and without the waist.
    "fast": Variant(_mlp(augment={"speeds": (1.5, 2.0)})),
    "waist_fast": Variant(_mlp(augment={"speeds": (1.5, 2.0)}, waist=True)),
    "dropout05_ms_pose_waist_fast": Variant(_mlp(0.5, True, {**_MS, "speeds": (1.5, 2.0)}, waist=True)),
    # Second seeds of the two best (the tie on validation).
    "dropout05_ms_pose_waist_seed1": Variant(_mlp(0.5, True, _MS, waist=True, seed=1)),
    "dropout05_ms_pose_waist_fast_seed1": Variant(
        _mlp(0.5, True, {**_MS, "speeds": (1.5, 2.0)}, waist=True, seed=1)
    ),
    # The training loss (TrainConfig.velocity_weight, step_ramp; 2026-12-24 (later), docs/real_motion.md):
    # a displacement-error term, and per-step weights ramping towards the horizon's end or start.
    "vel05": Variant(_mlp(velocity_weight=0.5)),
    "vel1": Variant(_mlp(velocity_weight=1.0)),
    "vel2": Variant(_mlp(velocity_weight=2.0)),
    "ramp_late": Variant(_mlp(step_ramp=0.5)),
    "ramp_late1": Variant(_mlp(step_ramp=1.0)),
    "ramp_early": Variant(_mlp(step_ramp=-0.5)),
    "ramp_early1": Variant(_mlp(step_ramp=-1.0)),
    "vel4": Variant(_mlp(velocity_weight=4.0)),
    "vel1_seed1": Variant(_mlp(velocity_weight=1.0, seed=1)),
    "vel2_seed1": Variant(_mlp(velocity_weight=2.0, seed=1)),
    "vel4_seed1": Variant(_mlp(velocity_weight=4.0, seed=1)),
    "vel4_seed2": Variant(_mlp(velocity_weight=4.0, seed=2)),
    "vel4_seed3": Variant(_mlp(velocity_weight=4.0, seed=3)),
    "vel8": Variant(_mlp(velocity_weight=8.0)),
    "ramp_late1_seed1": Variant(_mlp(step_ramp=1.0, seed=1)),
    "before_seed1": Variant(_mlp(seed=1)),
    "before_seed2": Variant(_mlp(seed=2)),
    "before_seed3": Variant(_mlp(seed=3)),
    "dropout05_ms_pose_vel1": Variant(_mlp(0.5, True, _MS, velocity_weight=1.0)),
    "dropout05_ms_pose_vel2": Variant(_mlp(0.5, True, _MS, velocity_weight=2.0)),
    "dropout05_ms_pose_vel4": Variant(_mlp(0.5, True, _MS, velocity_weight=4.0)),
    # The library's linear resampling to 25 Hz (TrainConfig.resample; every source, 2026-12-24 session 4).
    "linear": Variant(_mlp(resample="linear")),
    "linear_seed1": Variant(_mlp(resample="linear", seed=1)),
    # The generated corpus alone (--stage corpus; 2026-12-24 session 5), three corpus seeds.
    "corpus_only": Variant(_mlp(), corpus_hours=0.5),
    "corpus_only_c1": Variant(_mlp(), corpus_hours=0.5, corpus_seed=1),
    "corpus_only_c2": Variant(_mlp(), corpus_hours=0.5, corpus_seed=2),
}


def split_tag(episodes: Sequence[Episode], every: int = 20) -> list[Episode]:
    """Every ``every``-th episode (from the 8th) validates the run (bookkeeping), the others train."""
    return [
        dataclasses.replace(ep, metadata={**ep.metadata, "split": "val" if i % every == 7 else "train"})
        for i, ep in enumerate(episodes)
    ]


def score(model: torch.nn.Module, ew: EvalWindows) -> dict[str, Any]:
    """Per-regime, per-horizon all-joints errors (mm) of the model and CUR, and the 1 s ratio."""
    history, waist = ew.windows.history, ew.windows.waist
    takes_waist = bool(getattr(model, "needs_waist", False))
    if takes_waist and waist is None:
        raise ValueError("score: the model takes the waist's history, the eval windows carry none")

    def forward(i: int) -> np.ndarray:
        chunk = torch.from_numpy(history[i : i + 4096])
        if takes_waist:
            return model(chunk, torch.from_numpy(waist[i : i + 4096])).numpy()  # type: ignore[index]
        return model(chunk).numpy()

    with torch.no_grad():
        model.eval()
        pred = np.concatenate([forward(i) for i in range(0, len(history), 4096)])
    err = horizon_errors_mm(pred, ew.windows.future)
    cur = horizon_errors_mm(np.repeat(history[:, -1:], pred.shape[1], axis=1), ew.windows.future)
    out: dict[str, Any] = {}
    regimes = {
        "in_place": ew.waist_speed_mps < LOCOMOTION_MPS,
        "locomotion": ew.waist_speed_mps >= LOCOMOTION_MPS,
    }
    for regime, mask in regimes.items():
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


def corpus_episodes(hours: float, cache: Path | None, seed: int = 0) -> list[Episode]:
    """``hours`` of generated corpus (``seed``) in memory, cached as a pickle under ``cache``.

    Each episode carries its split of :func:`~manicast.data.synth.corpus.corpus_splits` (as
    ``manicast data generate-corpus`` writes it); a cache names the generator's source hash, so a
    changed generator is not read from an old cache.
    """
    import hashlib
    import math

    import manicast.data.synth as synth
    from manicast.data.synth.corpus import EPISODE_S, corpus_episode, corpus_splits

    sources = sorted(Path(synth.__file__).parent.glob("*.py"))
    code = hashlib.blake2b(b"".join(f.read_bytes() for f in sources), digest_size=6).hexdigest()
    path = None if cache is None else cache / f"corpus-{hours}-seed{seed}-{code}.pkl"
    if path is not None and path.exists():
        with path.open("rb") as fh:
            return pickle.load(fh)  # noqa: S301 - our own cache
    count = math.ceil(hours * 3600 / EPISODE_S)
    episodes = [
        dataclasses.replace(ep, metadata={**ep.metadata, "split": split})
        for ep, split in zip(
            (corpus_episode(i, seed, EPISODE_S) for i in range(count)), corpus_splits(count), strict=True
        )
    ]
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("wb") as fh:
            pickle.dump(episodes, fh)
    return episodes


def run_variant(
    name: str, train_episodes: list[Episode], evals: dict[str, EvalWindows], out: Path, cache: Path | None
) -> dict[str, Any]:
    """Train one variant on ``train_episodes`` (plus its corpus) and score it on each eval set."""
    variant = VARIANTS[name]
    config = recipe_config("base", quick=True, device="cpu", heading=HEADING, **variant.overrides)
    if variant.linear_bandai:
        train_episodes = [
            resample_linear(ep) if ep.metadata.get("format") == "bvh" else ep for ep in train_episodes
        ]
    data = split_tag(train_episodes)
    if variant.corpus_hours > 0:
        corpus = corpus_episodes(variant.corpus_hours, cache, variant.corpus_seed)
        if data:  # beside real data the whole corpus trains (the real files validate)
            corpus = [dataclasses.replace(ep, metadata={**ep.metadata, "split": "train"}) for ep in corpus]
        data += corpus
    t0 = time.perf_counter()
    result = train(config, data, out=out)
    seconds = time.perf_counter() - t0
    return {
        "train_s": round(seconds, 1),
        "train_windows": result.num_train_windows,
        "scores": {k: score(result.model, ew) for k, ew in evals.items()},
    }


#: A stage's training episodes and its scored sets (name -> episodes).
Plan = tuple[list[Episode], dict[str, list[Episode]]]


def plans_of(
    stage: str,
    b1: list[Episode],
    b2: list[Episode],
    subjects: dict[str, list[Episode]],
    kth: Path | None = None,
) -> dict[str, Plan]:
    """What each stage trains on and scores (module docstring), by stage name."""
    plans: dict[str, Plan] = {}
    if stage in ("val", "all"):
        plans["val"] = (b2, {"bandai1": b1})
    if stage == "val_linear":  # the validation truth at exact 40 ms steps (30 fps -> 25 Hz linearly)
        plans["val_linear"] = (b2, {"bandai1_linear": [resample_linear(ep) for ep in b1]})
    if stage in ("test", "all"):
        for held in sorted(subjects):
            others = [ep for s, eps in sorted(subjects.items()) if s != held for ep in eps]
            plans[f"test_cmu{held}"] = (b1 + b2 + others, {f"cmu{held}": subjects[held]})
    if stage == "corpus":  # the generated corpus alone: no real training data
        tests = {f"cmu{s}": eps for s, eps in sorted(subjects.items())}
        if kth is not None:
            tests["kth"] = list(read_episodes(kth))
        plans["corpus"] = ([], {"bandai1": b1, **tests})
    if stage in ("done", "all"):
        plans["done_when"] = (b1 + b2 + [ep for s in sorted(subjects) for ep in subjects[s]], {})
    return plans


def run(
    bandai: Sequence[Path],
    cmu: Path,
    stage: str,
    variants: Sequence[str],
    out: Path,
    cache: Path | None,
    kth: Path | None = None,
) -> dict[str, Any]:
    """The stages of the protocol for each variant; see the module docstring."""
    b1, b2 = (read_bandai(d, cache) for d in bandai)
    subjects: dict[str, list[Episode]] = {}
    for ep in read_episodes(cmu):
        subjects.setdefault(ep.name.split("_")[0], []).append(ep)
    res: dict[str, Any] = {"locomotion_mps": LOCOMOTION_MPS, "heading": HEADING, "stages": {}}
    for plan, (train_eps, eval_eps) in plans_of(stage, b1, b2, subjects, kth).items():
        evals = {k: eval_windows(v, HEADING, stride=1) for k, v in eval_eps.items()}
        res["stages"][plan] = {}
        for name in variants:
            row = run_variant(name, train_eps, evals, out / f"{plan}-{name}", cache)
            res["stages"][plan][name] = row
            for set_name, per_regime in row["scores"].items():
                for regime, s in per_regime.items():
                    print(
                        f"{plan:14s} {name:14s} {set_name:8s} {regime:10s} n={s['windows']:6d} "
                        f"model {'/'.join(f'{x:.0f}' for x in s['model_mm'])} "
                        f"cur {'/'.join(f'{x:.0f}' for x in s['cur_mm'])} "
                        f"1 s vs CUR {s['fde_vs_cur_pct']:+.1f} % ({row['train_s']:.0f} s)",
                        flush=True,
                    )
    return res


def main() -> None:
    """Parse arguments, run, print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bandai", type=Path, nargs=2, required=True, help="Bandai 1 and 2 data dirs")
    parser.add_argument("--cmu", type=Path, required=True, help="CMU ASF/AMC directory (subjects 01, 03)")
    parser.add_argument(
        "--stage", choices=("val", "val_linear", "test", "corpus", "done", "all"), default="val"
    )
    parser.add_argument("--kth", type=Path, default=None, help="the KTH handover sample (--stage corpus)")
    parser.add_argument("--variants", default="before,chosen", help=f"comma-separated, of {list(VARIANTS)}")
    parser.add_argument("--cache", type=Path, default=None, help="cache the parsed BVH and corpus here")
    parser.add_argument("--out", type=Path, default=None, help="keep runs and results.json here")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args()
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = sorted(set(variants) - set(VARIANTS))
    if unknown or not variants:
        parser.error(f"--variants: unknown {unknown} (expected some of {list(VARIANTS)})")
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) if args.out is None else new_run_dir(args.out, "real_motion_transfer")
        res = run(args.bandai, args.cmu, args.stage, variants, out, args.cache, args.kth)
        (out / "results.json").write_text(json.dumps(res, indent=2) + "\n", encoding="utf-8")
    if args.json:
        print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
