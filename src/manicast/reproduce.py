"""``manicast reproduce``: the paper's tables and figures from a fresh install, in one command.

The pipeline, every stage timed and its outputs kept under ``OUT``::

    OUT/data/comad/        1. generated CoMaD-format episodes (the three tasks, release layout)
    OUT/data/corpus/          and a single-person motion corpus (the role AMASS plays)
    OUT/runs/<recipe>/     2. the model family: Base (corpus), Scratch, then FineTuned, ManiCast-T,
                              ManiCast, ManiCast-W fine-tuned from Base (CoMaD train split)
    OUT/forecast/          3. forecasting metrics on the test split (Table 1 layout, horizon plot)
    OUT/plan/<task>/       4. closed-loop planning of every forecaster on the test episodes of each
                              task (Table 2 layout), recordings included
    OUT/conformal/         with levels (``--alpha``, off by default): calibrations on ``val``,
                              closed loops at each level (:func:`run_conformal`, issue 14)
    OUT/figures/           5. Fig. 3-5 style figures, a table-setting distance plot, a GIF
    OUT/report.md             the report: every number in it comes from this run
    OUT/config.json           the resolved settings: profile, the whole closed-loop config, overrides

Profiles: ``quick`` (CoMaD-scale generated data: 61 episodes; a 0.3 h corpus; the training
recipes' quick step budgets; every learned model but Base trained with 3 seeds and pooled; the two
ManiCast controls; 128 MPPI particles; closed loops around each interaction with the models of the
first seed; two processes of one torch thread each; with ``--alpha``, CUR, CVM, FineTuned and
ManiCast calibrated and planned at each level) is sized for 20 minutes on 2 idle cores;
``full`` uses the paper's settings (50 + 50 epochs, 500 particles, whole test episodes; 3 seeds)
and takes hours on a CPU. Both write ``OUT/results.json`` (see :mod:`manicast.report.results`).

With ``base`` (``--base CKPT``) the four fine-tunes are also trained from that Base (models
``given:<recipe>``, under ``OUT/runs/given-base/``) and compared with ours on every forecasting
table, in the paired comparisons and in the planning tables. The quick profile trains that family
with the first seed only and plans its Base, FineTuned and ManiCast (``given_seeds``,
``given_plan``): a release Base is an STS-GCN, several times slower per training step than the quick
profile's residual MLP, and this keeps ``--quick --base`` within the quick budget.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from manicast.conventions import TASK_NAMES
from manicast.sim.evaluate import PlanEvalConfig, planning_table, run_planning
from manicast.sim.recording import Recording
from manicast.sim.rollout import ClosedLoopConfig
from manicast.tasks.metrics.table import PlanningTable

logger = logging.getLogger(__name__)

#: The trained family, in training order (Base first: the others start from it).
FAMILY: tuple[str, ...] = ("base", "scratch", "finetuned", "manicast-t", "manicast", "manicast-w")
#: The two controls: ManiCast with P_T replaced by a random subset of the same size, and with the
#: transition annotations shuffled; model name -> ``TrainConfig.transitions``. Both must show no gain.
CONTROLS: dict[str, str] = {"manicast-random": "random", "manicast-shuffled": "shuffled"}
#: The baselines of the planning table, in the paper's column order.
BASELINES: tuple[str, ...] = ("cur", "fut", "cvm", "worst")
#: Prefix of the models fine-tuned from a Base given with ``--base`` (``given:manicast``, ...).
GIVEN_PREFIX = "given:"
#: The recipes fine-tuned from a given Base (the family's fine-tunes).
GIVEN_FAMILY: tuple[str, ...] = ("finetuned", "manicast-t", "manicast", "manicast-w")


@dataclass(frozen=True)
class ReproduceProfile:
    """The scale of a reproduction.

    Attributes:
        name: ``"quick"`` or ``"full"``.
        quick_data: generate the small data set (four short episodes per task: smoke runs only);
            False: the CoMaD-scale data set (61 episodes, the release's splits).
        corpus_hours: hours of generated single-person motion for pre-training.
        quick_train: use the training recipes' quick profile.
        num_particles: MPPI particles of the closed loops.
        segments: ``"events"`` (around each interaction) or ``"episode"`` (whole test episodes).
        jobs: parallel processes of training and of the closed loops (one torch thread each).
        seed: seed of the data, the training (first seed) and the MPC.
        seeds: training seeds of every learned model except Base (``seed, seed + 1, ...``); Base is
            trained once (seed ``seed``) and every fine-tune starts from it.
        controls: train the two controls (:data:`CONTROLS`) with every seed.
        bootstrap: episode-bootstrap resamples of the intervals.
        animation_s: seconds of closed loop animated.
        epochs: training epochs of every recipe (None: the recipe's, quick or paper); for smoke runs.
        horizon: MPC horizon steps (30: the paper's).
        pre_s: closed-loop time before each interaction (``"events"`` segments), seconds.
        post_s: closed-loop time after it, seconds.
        table_window_s: table-setting time simulated per test episode (``"events"``), seconds.
        train_overrides: :class:`~manicast.forecast.training.TrainConfig` fields set on every training run
            (e.g. ``(("steps_per_epoch", 2),)`` for smoke runs); reported as deviations.
        plan_models: forecasters of the planning evaluation (None: the baselines and the family).
        settle_s: planner time before each closed loop's first recorded step, seconds.
        eval_stride: model frames between the test windows of the forecasting evaluation (1: every
            window, the paper's protocol).
        given_seeds: training seeds of the family fine-tuned from a Base given with ``--base`` (the
            first ``given_seeds`` of :attr:`train_seeds`; None: all of them). The quick profile uses 1:
            a given release Base is an STS-GCN, whose training steps cost several times those of the
            quick profile's residual MLP (the report's deviations give both measured times).
        given_plan: models of the given-Base family planned in closed loop beside ours (recipe names;
            ``"base"`` is the given Base itself; None: all of them).
        risk_models: forecasters calibrated and planned with risk bounds when ``reproduce`` is given
            levels (``--alpha``): some of ``cur``, ``cvm`` and the family (None: all of them; see
            :func:`risk_models`).
        risk_tasks: tasks planned at each level (table setting: the inflated capsules; stirring: the
            inflated trigger). Handover is not among the defaults: it has no forecast-driven trigger
            and, at the closed loop's default human-collision weight 0, no term the capsules enter.
        risk_split: split of the generated data the calibration uses (disjoint from ``test``).
        risk_score: the conformal score, ``"absolute"`` (the error in metres, one radius per step and
            point) or ``"normalized"`` (the error over a scale from the observed history; radii
            follow the partner's motion: :func:`manicast.forecast.conformal.calibrate`).
    """

    name: str
    quick_data: bool
    corpus_hours: float
    quick_train: bool
    num_particles: int
    segments: str
    jobs: int
    seed: int = 0
    seeds: int = 3
    controls: bool = True
    bootstrap: int = 2000
    animation_s: float = 12.0
    epochs: int | None = None
    horizon: int = 30
    pre_s: float = 2.5
    post_s: float = 2.5
    table_window_s: float = 10.0
    train_overrides: tuple[tuple[str, Any], ...] = ()
    plan_models: tuple[str, ...] | None = None
    settle_s: float = 1.0
    eval_stride: int = 1
    given_seeds: int | None = None
    given_plan: tuple[str, ...] | None = None
    risk_models: tuple[str, ...] | None = None
    risk_tasks: tuple[str, ...] = ("table_setting", "reactive_stirring")
    risk_split: str = "val"
    risk_score: str = "absolute"

    def __post_init__(self) -> None:
        for name in ("jobs", "seeds", "eval_stride"):
            if getattr(self, name) < 1:
                raise ValueError(f"ReproduceProfile.{name} must be >= 1 (got {getattr(self, name)!r})")
        if self.given_seeds is not None and not 1 <= self.given_seeds <= self.seeds:
            raise ValueError(
                f"ReproduceProfile.given_seeds must be in [1, seeds={self.seeds}] or None "
                f"(got {self.given_seeds!r})"
            )
        unknown = sorted(set(self.given_plan or ()) - {"base", *GIVEN_FAMILY})
        if unknown:
            raise ValueError(
                f"ReproduceProfile.given_plan: unknown model(s) {unknown}; expected some of "
                f"{('base', *GIVEN_FAMILY)}"
            )
        unknown = sorted(set(self.risk_models or ()) - {"cur", "cvm", *FAMILY})
        if unknown:
            raise ValueError(
                f"ReproduceProfile.risk_models: unknown model(s) {unknown}; expected some of "
                f"{('cur', 'cvm', *FAMILY)}"
            )
        bad_tasks = sorted(set(self.risk_tasks) - set(TASK_NAMES))
        if bad_tasks:
            raise ValueError(
                f"ReproduceProfile.risk_tasks: unknown task(s) {bad_tasks}; expected some of {TASK_NAMES}"
            )
        if self.risk_split not in ("train", "val"):
            raise ValueError(f"ReproduceProfile.risk_split must be train or val (got {self.risk_split!r})")
        if self.risk_score not in ("absolute", "normalized"):
            raise ValueError(
                f"ReproduceProfile.risk_score must be absolute or normalized (got {self.risk_score!r})"
            )
        if self.bootstrap < 0:
            raise ValueError(f"ReproduceProfile.bootstrap must be >= 0 (got {self.bootstrap!r})")

    @property
    def train_seeds(self) -> tuple[int, ...]:
        """The training seeds of the learned models (Base: the first only)."""
        return tuple(self.seed + k for k in range(self.seeds))

    @property
    def given_train_seeds(self) -> tuple[int, ...]:
        """The training seeds of the family fine-tuned from a given Base (a prefix of :attr:`train_seeds`)."""
        return self.train_seeds[: self.seeds if self.given_seeds is None else self.given_seeds]

    @property
    def given_planned(self) -> tuple[str, ...]:
        """Models of the given-Base family planned (``given:`` names), in family order."""
        chosen = ("base", *GIVEN_FAMILY) if self.given_plan is None else self.given_plan
        return tuple(GIVEN_PREFIX + m for m in ("base", *GIVEN_FAMILY) if m in chosen)

    def describe(self) -> str:
        """A sentence for the report."""
        data = "quick (4 short episodes per task)" if self.quick_data else "CoMaD-scale (61 episodes)"
        epochs = "quick" if self.quick_train else "paper"
        if self.epochs is not None:
            epochs = f"{self.epochs}-epoch"
        span = "segments around each interaction" if self.segments == "events" else "whole episodes"
        return (
            f"{self.name}: {data} data, {self.corpus_hours:g} h corpus, {epochs} training, "
            f"{self.seeds} training seed(s) ({', '.join(map(str, self.train_seeds))}; Base once), "
            f"{self.num_particles} MPPI particles, closed loops over {span}, {self.jobs} process(es), "
            f"seed {self.seed}."
        )


PROFILES: dict[str, ReproduceProfile] = {
    "quick": ReproduceProfile(
        "quick",
        False,
        0.3,
        True,
        128,
        "events",
        2,
        given_seeds=1,
        given_plan=("base", "finetuned", "manicast"),
        risk_models=("cur", "cvm", "finetuned", "manicast"),
    ),
    "full": ReproduceProfile("full", False, 1.0, False, 500, "episode", 2, animation_s=20.0),
}


@dataclass
class ReproduceResult:
    """What a reproduction produced: the report, results.json, the tables and the stage timings (seconds)."""

    report: Path
    planning: dict[str, PlanningTable]
    forecast: dict[str, Any] | None
    timings_s: dict[str, float] = field(default_factory=dict)
    results: Path | None = None


@dataclass(frozen=True)
class TrainJob:
    """One training run of the family.

    Attributes:
        name: the model's name in the results (``"manicast"``, ``"manicast-random"``, ...).
        recipe: the training recipe.
        seed: training seed.
        data: data directory.
        out: run directory.
        overrides: further :class:`~manicast.forecast.training.TrainConfig` fields.
        needs_base: starts from the Base checkpoint.
        given_base: starts from the Base given with ``--base`` instead of ours.
        sources: several data sources read as one corpus instead of ``data``
            (:func:`manicast.data.sources.read_sources`, group-hash splits); recorded in the run's
            ``data_sources.json``.
    """

    name: str
    recipe: str
    seed: int
    data: str
    out: str
    overrides: tuple[tuple[str, Any], ...] = ()
    needs_base: bool = False
    given_base: bool = False
    sources: tuple[str, ...] = ()


@dataclass(frozen=True)
class RealMotion:
    """Real motion in a reproduction (``--corpus``, ``--with-generated``, ``--real-eval``).

    Attributes:
        corpus: data sources (BVH, CMU ASF/AMC, AMASS, ... as they come) Base is pre-trained on,
            instead of the generated corpus; empty: the generated corpus (the embedded default).
        with_generated: pre-train Base on ``corpus`` and the generated corpus together.
        evaluate: held-out real recordings for the report's real-motion section (per regime, per
            recording; CUR and CVM beside the family and, with ``--base``, the given family).
    """

    corpus: tuple[str, ...] = ()
    with_generated: bool = False
    evaluate: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.with_generated and not self.corpus:
            raise ValueError("--with-generated mixes the generated corpus into --corpus: give --corpus DIR")

    def check(self) -> None:
        """Refuse a source that does not exist or holds no readable format, before anything runs.

        Raises:
            DataError: naming the source.
        """
        from manicast.data.io import detect_format

        for source in (*self.corpus, *self.evaluate):
            detect_format(source)


def _timed(timings: dict[str, float], stage: str, fn: Callable[[], Any]) -> Any:
    logger.info("stage %s ...", stage)
    t0 = time.perf_counter()
    out = fn()
    timings[stage] = time.perf_counter() - t0
    logger.info("stage %s done in %.1f s", stage, timings[stage])
    return out


def _generate(out: Path, profile: ReproduceProfile, progress: bool, corpus: bool = True) -> dict[str, Any]:
    """The generated CoMaD-format data and the generated pre-training corpus (not with ``corpus=False``)."""
    from manicast.data.synth.generate import generate_corpus, generate_dataset

    summary = generate_dataset(
        out / "data" / "comad", seed=profile.seed, quick=profile.quick_data, progress=progress
    )
    made = (
        generate_corpus(
            out / "data" / "corpus", hours=profile.corpus_hours, seed=profile.seed, progress=progress
        )
        if corpus
        else None
    )
    return {"comad": summary, "corpus": made}


def controls_supported() -> dict[str, bool]:
    """Whether the training code knows each control's ``transitions`` source."""
    from manicast.forecast.training import recipe_config

    out = {}
    for name, source in CONTROLS.items():
        try:
            recipe_config("manicast", transitions=source)
            out[name] = True
        except ValueError:
            out[name] = False
    return out


def _config(job: TrainJob, profile: ReproduceProfile) -> Any:
    from manicast.forecast.training import recipe_config

    return recipe_config(
        job.recipe,
        quick=profile.quick_train,
        seed=job.seed,
        epochs=profile.epochs,
        **{**dict(profile.train_overrides), **dict(job.overrides)},
    )


def _run_job(job: TrainJob, profile: ReproduceProfile, init: str | None, progress: bool) -> dict[str, Any]:
    """Train one job (in this process or a worker); returns its checkpoint, validation loss and time."""
    from manicast.forecast.training import train

    data: Any = job.data
    if job.sources:
        from manicast.data.sources import read_sources, split_counts

        data = read_sources(job.sources, splits=True)
    result = train(_config(job, profile), data, out=job.out, init=init, progress=progress)
    if job.sources:
        record = {
            "sources": list(job.sources),
            "split_rule": "manicast.data.sources: split of each recording group by SHA-256 (8:1:1)",
            "episodes": split_counts(data),
        }
        (result.best_checkpoint.parent / "data_sources.json").write_text(json.dumps(record, indent=1))
    return {
        "checkpoint": str(result.best_checkpoint),
        "best_val_loss_mm": float(result.best_val_loss_mm),
        "seconds": float(result.seconds),
        "train_windows": int(result.num_train_windows),
    }


def _origin(path: Path) -> str:
    """Where a checkpoint's weights came from (an imported release file or one of our runs)."""
    from manicast.forecast.checkpoint import read_metadata
    from manicast.forecast.release import describe_origin

    return describe_origin(read_metadata(path))


def _warm_cache(data: Path) -> None:
    from manicast.data.io import read_episodes

    t0 = time.perf_counter()
    episodes = read_episodes(data)
    logger.info(
        "read %d episodes of %s once (caches written) in %.1f s",
        len(episodes),
        data,
        time.perf_counter() - t0,
    )


def _worker_init() -> None:
    import torch

    torch.set_num_threads(1)


def training_jobs(
    out: Path,
    profile: ReproduceProfile,
    controls: Sequence[str],
    given_base: bool = False,
    real: RealMotion | None = None,
) -> list[TrainJob]:
    """Every training run: Base once, each learned model and control per seed (and the given-Base family).

    With ``real.corpus``, Base reads those sources (and the generated corpus with ``with_generated``).
    """
    comad, corpus = str(out / "data" / "comad"), str(out / "data" / "corpus")
    sources: tuple[str, ...] = ()
    if real is not None and real.corpus:
        sources = (*real.corpus, corpus) if real.with_generated else tuple(real.corpus)
    jobs = [TrainJob("base", "base", profile.seed, corpus, str(out / "runs" / "base"), sources=sources)]
    for seed in profile.train_seeds:
        for recipe in FAMILY[1:]:
            jobs.append(
                TrainJob(
                    recipe,
                    recipe,
                    seed,
                    comad,
                    str(out / "runs" / recipe / f"seed{seed}"),
                    needs_base=recipe != "scratch",
                )
            )
        for name in controls:
            jobs.append(
                TrainJob(
                    name,
                    "manicast",
                    seed,
                    comad,
                    str(out / "runs" / name / f"seed{seed}"),
                    overrides=(("transitions", CONTROLS[name]),),
                    needs_base=True,
                )
            )
        if given_base and seed in profile.given_train_seeds:
            for recipe in GIVEN_FAMILY:
                jobs.append(
                    TrainJob(
                        GIVEN_PREFIX + recipe,
                        recipe,
                        seed,
                        comad,
                        str(out / "runs" / "given-base" / recipe / f"seed{seed}"),
                        needs_base=True,
                        given_base=True,
                    )
                )
    return jobs


def _train_family(
    out: Path,
    profile: ReproduceProfile,
    progress: bool,
    controls: Sequence[str],
    base: Path | None = None,
    real: RealMotion | None = None,
) -> tuple[dict[str, dict[int, Path]], list[dict[str, Any]]]:
    """Train the family: Base first; the runs that do not need it (Scratch) alongside; then the rest.

    With ``profile.jobs > 1`` the runs go to that many worker processes with one torch thread each.
    With ``base`` given, the fine-tunes are trained twice: from our Base (as without it) and from
    the given one (models ``given:<recipe>``; the given checkpoint itself is ``given:base``).

    Returns:
        model name -> seed -> best checkpoint, and one record per run (name, seed, time, loss).
    """
    jobs = training_jobs(out, profile, controls, given_base=base is not None, real=real)
    checkpoints: dict[str, dict[int, Path]] = {}
    records: list[dict[str, Any]] = []
    if base is not None:
        checkpoints[GIVEN_PREFIX + "base"] = {profile.seed: Path(base)}

    def init_of(job: TrainJob) -> str | None:
        if not job.needs_base:
            return None
        return str(base) if job.given_base else str(checkpoints["base"][profile.seed])

    def done(job: TrainJob, info: dict[str, Any]) -> None:
        checkpoints.setdefault(job.name, {})[job.seed] = Path(info["checkpoint"])
        records.append({"model": job.name, "seed": job.seed, **info})
        logger.info(
            "trained %s (seed %d): best validation loss %.1f mm in %.0f s",
            job.name,
            job.seed,
            info["best_val_loss_mm"],
            info["seconds"],
        )

    if profile.jobs == 1:
        for job in sorted(jobs, key=lambda j: j.needs_base and not j.given_base):
            done(job, _run_job(job, profile, init_of(job), progress))
        return checkpoints, records
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    waiting = [j for j in jobs if j.needs_base and not j.given_base]
    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(max_workers=profile.jobs, mp_context=ctx, initializer=_worker_init) as pool:
        first = [j for j in jobs if j.name == "base"]
        running = {pool.submit(_run_job, j, profile, None, False): j for j in first}
        # While Base trains, read the CoMaD episodes once here: that writes their binary caches, so
        # the workers' runs read the caches instead of each parsing the JSON files again.
        _warm_cache(out / "data" / "comad")
        rest = [j for j in jobs if j not in waiting and j not in first]
        running.update({pool.submit(_run_job, j, profile, init_of(j), False): j for j in rest})
        while running:
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in finished:
                job = running.pop(fut)
                done(job, fut.result())
                if job.name == "base":
                    running.update({pool.submit(_run_job, j, profile, init_of(j), False): j for j in waiting})
                    waiting = []
    # Parallel jobs finish in any order: seeds in ascending order, so per-seed lists
    # (results.json's seed_means) come out the same in every run.
    return {m: dict(sorted(by_seed.items())) for m, by_seed in checkpoints.items()}, records


def _evaluate_forecasts(
    out: Path, checkpoints: dict[str, dict[int, Path]], profile: ReproduceProfile, progress: bool
) -> Any:
    from manicast.forecast.baselines import ConstantVelocity, CurrentPose, RecordedFuture
    from manicast.forecast.evaluate import evaluate, load_eval_set, write_report
    from manicast.forecast.metrics import BootstrapConfig
    from manicast.forecast.protocol import Forecaster

    windows, onsets = load_eval_set(out / "data" / "comad", split="test", stride=profile.eval_stride)
    forecasters: list[Forecaster] = [CurrentPose(), RecordedFuture(windows), ConstantVelocity()]
    forecasters += _family_forecasters(checkpoints)  # ours first, then the given Base's family
    result = evaluate(
        forecasters,
        windows,
        dataset="generated CoMaD, test split",
        progress=progress,
        pool=True,
        bootstrap=BootstrapConfig(resamples=profile.bootstrap, seed=profile.seed),
        onsets=onsets,
    )
    write_report(result, out / "forecast")
    return result


def _family_forecasters(checkpoints: dict[str, dict[int, Path]]) -> list[Any]:
    """Every checkpoint of the family by model name, all seeds; ours first, then the given Base's."""
    from manicast.forecast.registry import load_forecaster

    rank = [*FAMILY, *CONTROLS]
    order = sorted(
        checkpoints,
        key=lambda n: (
            n.startswith(GIVEN_PREFIX),
            rank.index(n.removeprefix(GIVEN_PREFIX)) if n.removeprefix(GIVEN_PREFIX) in rank else len(rank),
        ),
    )
    return [
        load_forecaster(path, fast=True, name=name) for name in order for path in checkpoints[name].values()
    ]


def _evaluate_real(
    out: Path, checkpoints: dict[str, dict[int, Path]], sources: Sequence[str], profile: ReproduceProfile
) -> tuple[str, dict[str, Any]]:
    """The real-motion section: CUR, CVM and the family on held-out real recordings, per regime and recording.

    Writes ``OUT/forecast-real/`` (the ``eval forecast`` files). Seeds of one model are pooled, as in
    the main forecasting table.

    Returns:
        The section's markdown and its ``results.json`` entry.
    """
    from manicast.data.regimes import LOCOMOTION_MIN_SPEED_M_S
    from manicast.forecast.baselines import ConstantVelocity, CurrentPose
    from manicast.forecast.evaluate import (
        REGIME_PREFIX,
        evaluate,
        load_eval_data,
        regime_groups,
        write_report,
    )
    from manicast.forecast.metrics import BootstrapConfig
    from manicast.forecast.regime_report import recordings_markdown, vs_cur, vs_cur_markdown

    data = load_eval_data(list(sources), split="all", stride=profile.eval_stride)
    groups = regime_groups(data.windows, data.episodes)
    result = evaluate(
        [CurrentPose(), ConstantVelocity(), *_family_forecasters(checkpoints)],
        data.windows,
        dataset="held-out real recordings: " + ", ".join(sources),
        pool=True,
        bootstrap=BootstrapConfig(resamples=profile.bootstrap, seed=profile.seed),
        groups=groups,
    )
    write_report(result, out / "forecast-real")
    regimes = [g for g in result.groups if g.startswith(REGIME_PREFIX)]
    vs = vs_cur(result, regimes)
    rows = result.by_recording()
    loco = groups[REGIME_PREFIX + "locomotion"]
    for row, e in zip(rows, np.unique(result.episode), strict=True):
        row["locomotion_share"] = round(float(loco[result.episode == e].mean()), 3)
    counts = {g.removeprefix(REGIME_PREFIX): result.counts[g] for g in regimes}
    md = [
        "## Real motion (held-out recordings)",
        "",
        f"Data: {', '.join(sources)}: {len(data.episodes)} recordings, {len(data.windows)} windows (stride "
        f"{profile.eval_stride}); regimes by the partner's waist speed over the window (locomotion from "
        f"{LOCOMOTION_MIN_SPEED_M_S:g} m/s, manicast.data.regimes): "
        + ", ".join(f"{k} {v['windows']} windows in {v['episodes']} recordings" for k, v in counts.items())
        + ". No model of this run trained on these recordings unless they were also given to --corpus.",
        "",
        result.to_markdown(groups=["all", *regimes]),
        vs_cur_markdown(vs, LOCOMOTION_MIN_SPEED_M_S),
        recordings_markdown(rows, result.models),
    ]
    entry = {
        "sources": list(sources),
        "threshold_m_s": LOCOMOTION_MIN_SPEED_M_S,
        "counts": counts,
        "metrics": {g.removeprefix(REGIME_PREFIX): result.summary(g) for g in ["all", *regimes]},
        "vs_cur_all_joints_fde": vs,
        "recordings": rows,
    }
    return "\n".join(md), entry


def _checked_real(real: RealMotion | None) -> RealMotion:
    """``real`` (or none), its sources checked before anything runs."""
    real = real or RealMotion()
    real.check()
    return real


def _real_stage(
    out: Path,
    checkpoints: dict[str, dict[int, Path]],
    real: RealMotion,
    profile: ReproduceProfile,
    timings: dict[str, float],
) -> tuple[str | None, dict[str, Any] | None]:
    """The real-motion section (timed as a stage) when ``real.evaluate`` names recordings, else Nones."""
    if not real.evaluate:
        return None, None
    return _timed(
        timings, "evaluate real motion", lambda: _evaluate_real(out, checkpoints, real.evaluate, profile)
    )


def plan_config(profile: ReproduceProfile, overrides: Sequence[str] = ()) -> PlanEvalConfig:
    """The planning evaluation of ``profile``, with ``KEY=VALUE`` closed-loop ``overrides`` applied last.

    Args:
        profile: its particles, horizon, seed and settle time set the closed loop.
        overrides: dotted fields of :class:`~manicast.sim.rollout.ClosedLoopConfig`
            (:func:`manicast.config_overrides.apply_overrides`), e.g. ``mpc.mppi.num_particles=64``.

    Raises:
        ValueError: for an unknown key or a bad value (named).
    """
    from manicast.config_overrides import apply_overrides, apply_values

    closed_loop = apply_values(
        ClosedLoopConfig(settle_s=profile.settle_s),
        {
            "mpc.mppi.num_particles": profile.num_particles,
            "mpc.mppi.horizon": profile.horizon,
            "mpc.mppi.seed": profile.seed,
        },
    )
    return PlanEvalConfig(
        closed_loop=apply_overrides(closed_loop, overrides),
        segments=profile.segments,
        jobs=profile.jobs,
        pre_s=profile.pre_s,
        post_s=profile.post_s,
        table_window_s=profile.table_window_s,
    )


def _plan(
    out: Path, checkpoints: dict[str, Path], profile: ReproduceProfile, config: PlanEvalConfig, progress: bool
) -> tuple[dict[str, PlanningTable], dict[str, dict[str, list[Recording]]], PlanEvalConfig]:
    from manicast.data.comad import read_comad_directory
    from manicast.report.tables import planning_csv, planning_markdown

    forecasters: dict[str, Any] = {name: name for name in BASELINES}
    forecasters.update({recipe: str(path) for recipe, path in checkpoints.items()})
    if profile.plan_models is not None:
        forecasters = {k: v for k, v in forecasters.items() if k in profile.plan_models}
    episodes = read_comad_directory(out / "data" / "comad", splits=("test",))
    tables: dict[str, PlanningTable] = {}
    recordings: dict[str, dict[str, list[Recording]]] = {}
    for task in TASK_NAMES:
        eps = [e for e in episodes if e.task == task]
        if not eps:
            logger.warning("no test episode of %s: its planning table is left out", task)
            continue
        task_dir = out / "plan" / task
        recs = run_planning(eps, task, forecasters, config, out=task_dir / "recordings", progress=progress)
        table = planning_table(task, recs, config)
        task_dir.mkdir(parents=True, exist_ok=True)
        (task_dir / "table.md").write_text(planning_markdown(table), encoding="utf-8")
        (task_dir / "table.csv").write_text(planning_csv(table), encoding="utf-8")
        (task_dir / "results.json").write_text(json.dumps(table.to_dict(), indent=1), encoding="utf-8")
        tables[task], recordings[task] = table, recs
    return tables, recordings, config


def _figures(
    out: Path,
    forecast: dict[str, Any] | None,
    recordings: dict[str, dict[str, list[Recording]]],
    config: PlanEvalConfig,
    profile: ReproduceProfile,
) -> dict[str, Path]:
    from manicast.report.animation import animate_run
    from manicast.report.figures import (
        forecast_error_figure,
        handover_paths_figure,
        min_distance_figure,
        wrist_x_figure,
    )
    from manicast.tasks.handover.table import recorded_handovers

    fig_dir = out / "figures"
    figures: dict[str, Path] = {}
    if forecast is not None:
        figures["forecast_errors"] = forecast_error_figure(forecast, fig_dir / "forecast_errors.png")
    stir = recordings.get("reactive_stirring")
    if stir:
        first = {m: recs[0] for m, recs in stir.items() if recs}
        figures["wrist_x"] = wrist_x_figure(first, fig_dir / "stirring_wrist_x.png")
        pick = next(
            (m for m in ("manicast", "manicast-w", "finetuned", "cur") if m in first), next(iter(first))
        )
        figures["animation"] = animate_run(
            first[pick], fig_dir / "closed_loop.gif", max_seconds=profile.animation_s
        )
    hand = recordings.get("handover")
    if hand:
        for i, rec in enumerate(next(iter(hand.values()))):
            events = recorded_handovers(rec)
            if events:
                ev = events[0]
                chosen = {m: recs[i] for m, recs in hand.items() if m != "worst"}
                grasp = config.scene("handover").grasp_position(np.asarray(ev.location))
                figures["handover_paths"] = handover_paths_figure(
                    chosen, ev, grasp, fig_dir / "handover_paths.png"
                )
                break
    table = recordings.get("table_setting")
    if table:
        first = {m: recs[0] for m, recs in table.items() if recs}
        figures["min_distance"] = min_distance_figure(
            first, fig_dir / "table_setting_distance.png", config.scene("table_setting").contact_threshold
        )
    return figures


def data_table(comad: dict[str, Any], result: Any | None) -> str:
    """The data summary as a markdown table: per task, episodes per split, durations, annotations, windows."""
    splits: dict[str, dict[str, int]] = {}
    for rel in comad.get("episodes", []):
        parts = Path(rel).parts
        if len(parts) >= 3:
            splits.setdefault(parts[0], {}).setdefault(parts[1], 0)
            splits[parts[0]][parts[1]] += 1
    header = (
        "| task | episodes (train/val/test) | mean duration (s) | transition windows / episode | "
        "mean transition window (s) | transition share of time | test windows | test T windows |"
    )
    lines = [header, "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for task, st in comad.get("tasks", {}).items():
        sp = splits.get(task, {})
        counts = result.counts.get(task) if result is not None else None
        split_text = "/".join(str(sp.get(k, 0)) for k in ("train", "val", "test"))
        nan = float("nan")
        cells = [
            task,
            f"{st.get('episodes', '?')} ({split_text})",
            f"{st.get('duration_mean_s', nan):.1f}",
            f"{st.get('windows_per_episode', nan):.2f}",
            f"{st.get('window_mean_s', nan):.1f}",
            f"{100 * st.get('transition_fraction', nan):.0f} %",
            str(counts["windows"]) if counts else "–",
            str(counts["transition_windows"]) if counts else "–",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _statistics_lines(profile: ReproduceProfile, result: Any) -> list[str]:
    members = {m: k for m, k in result.members.items() if k > 1}
    return [
        f"Values: mean over the test windows (stride {profile.eval_stride}, 25 Hz) of each window's error, "
        "in mm. A learned "
        f"model trained with {profile.seeds} seeds ({', '.join(map(str, profile.train_seeds))}) is one "
        "column: its per-window, per-frame errors are averaged over the seeds' models first "
        + (f"(pooled: {', '.join(f'{m} x{k}' for m, k in members.items())}). " if members else ". ")
        + "Base is trained once and every fine-tune starts from it.",
        f"Intervals: episode-level bootstrap, {profile.bootstrap} resamples of whole test episodes "
        "(windows overlap, so windows are not independent); percentile 95 % interval of the "
        "window-weighted mean. They describe the variation over test episodes of the seed-averaged "
        "model; the seeds' own spread is in results.json (`seed_means`).",
        "Paired comparisons: the per-window difference of two models on the same windows, bootstrapped "
        "by episode the same way (negative: the first model is better). With as few test episodes as "
        "here an interval rests on few clusters: read the episode counts beside it.",
        "T- metrics per task: stirring and handover over their transition windows (stirring: the "
        "reaching partner's); table setting is annotated as all transition, so its T- values equal its "
        "plain ones and are not repeated in its table.",
    ]


def _control_lines(paired: dict[str, Any], supported: dict[str, bool]) -> list[str]:
    lines = []
    for name, ok in supported.items():
        if not ok:
            lines.append(
                f"{name}: not trained; the training code has no transitions={CONTROLS[name]!r} source yet."
            )
    for task in ("reactive_stirring", "handover"):
        for name in CONTROLS:
            cell = paired.get(task, {}).get(f"{name}_vs_finetuned", {}).get("t_wrists_fde")
            vs = paired.get(task, {}).get(f"manicast_vs_{name}", {}).get("t_wrists_fde")
            if cell is None:
                continue
            lo, hi = cell["ci95"]
            if cell.get("episodes", 2) < 2:
                lines.append(f"{task}: {name} - FineTuned T-wrists FDE {cell['diff']:+.1f} mm (1 episode).")
                continue
            if hi < 0:
                gain = "a gain (interval below 0)"
            elif lo <= 0:
                gain = "no gain (interval covers 0)"
            else:
                gain = "a loss (interval above 0)"
            text = (
                f"{task}: {name} - FineTuned T-wrists FDE {cell['diff']:+.1f} mm [{lo:+.1f}, {hi:+.1f}]: "
                f"{gain}"
            )
            if vs is not None:
                text += (
                    f"; ManiCast - {name} {vs['diff']:+.1f} mm [{vs['ci95'][0]:+.1f}, {vs['ci95'][1]:+.1f}]"
                )
            lines.append(text + ".")
    return lines


def _given_lines(base: Path, profile: ReproduceProfile) -> list[str]:
    """The report's data lines on the family fine-tuned from a given Base."""
    seeds = ", ".join(map(str, profile.given_train_seeds))
    planned = ", ".join(profile.given_planned)
    return [
        f"Given Base (columns given:...): {_origin(base)}.",
        f"The family fine-tuned from it (given:...) is trained with seed(s) {seeds} and compared with ours "
        f"on every forecasting table, in the paired comparisons and in the planning tables ({planned}).",
    ]


def _budget_line(profile: ReproduceProfile, records: Sequence[dict[str, Any]]) -> str:
    """The given-Base family's budget, with the measured fine-tune times of both families."""

    def mean_s(given: bool) -> str:
        names = {GIVEN_PREFIX + m for m in GIVEN_FAMILY} if given else set(GIVEN_FAMILY)
        times = [r["seconds"] for r in records if r["model"] in names]
        return f"{sum(times) / len(times):.0f} s" if times else "not measured"

    return (
        f"Given-Base family: {len(profile.given_train_seeds)} training seed(s) of {profile.seeds} "
        "(same recipes and iteration budgets as ours); planned: "
        + (", ".join(profile.given_planned) or "none")
        + f". A fine-tune from the given Base took {mean_s(True)} on average against {mean_s(False)} "
        "for ours (the given Base's architecture, e.g. the release's STS-GCN, costs more per step than "
        "the quick profile's residual MLP)."
    )


def _deviations(
    profile: ReproduceProfile,
    checkpoints: dict[str, dict[int, Path]],
    base: Path | None,
    config: PlanEvalConfig,
    overrides: Sequence[str],
    records: Sequence[dict[str, Any]] = (),
    real: RealMotion | None = None,
) -> list[str]:
    particles = config.closed_loop.mpc.mppi.num_particles
    real = real or RealMotion()
    if real.corpus:
        data = (
            "Data: generated CoMaD-format episodes stand in for the real CoMaD episodes, and Base is "
            "pre-trained on the real corpora "
            + ", ".join(real.corpus)
            + (" and a generated single-person corpus" if real.with_generated else "")
            + " instead of AMASS (not available here)"
        )
    else:
        data = (
            "Data: generated CoMaD-format episodes and a generated single-person corpus stand in for the "
            "real CoMaD episodes and AMASS (not available here)"
        )
    out = [
        data
        + (" (the quick data set: 4 short episodes per task)." if profile.quick_data else " (61 episodes)."),
        f"MPPI particles: {particles} (paper 500); closed loops "
        + ("around each interaction only." if profile.segments == "events" else "over whole test episodes."),
        f"Training seeds: {profile.seeds} per learned model (the paper reports one training); Base once"
        + (f"; the fine-tunes also from the given Base {base}." if base is not None else "."),
    ]
    if profile.quick_train:
        from manicast.forecast.training.recipes import QUICK_ARCHITECTURE_NOTE

        out.append(QUICK_ARCHITECTURE_NOTE)
    if base is not None:
        out.append(_budget_line(profile, records))
    if overrides:
        out.append("Closed-loop settings changed with --set: " + ", ".join(overrides) + ".")
    from manicast.forecast.checkpoint import read_metadata

    for name, by_seed in checkpoints.items():
        if name.startswith(GIVEN_PREFIX) and name != GIVEN_PREFIX + "base":
            continue
        path = by_seed.get(profile.seed, next(iter(by_seed.values())))
        try:
            found = read_metadata(path).extra.get("deviations")
        except (OSError, ValueError, KeyError) as exc:  # a checkpoint without readable metadata
            out.append(f"{name}: deviations unknown ({exc}).")
            continue
        if name == GIVEN_PREFIX + "base":
            out.append(f"Given Base: {_origin(path)}; fine-tuned from it with the same recipes and seeds.")
        elif found is None:
            out.append(f"{name}: the checkpoint records no deviations ({path}).")
        elif found:
            cells = ", ".join(f"{k} {v[0]!r} (paper {v[1]!r})" for k, v in found.items())
            out.append(f"{name} (recorded in its checkpoint; every seed alike): {cells}.")
    return out


def _check_base(base: str | Path) -> None:
    """Refuse a ``--base`` that is no file or no readable manicast checkpoint, before anything runs.

    Raises:
        ValueError: if ``base`` is no file, or (from :func:`read_metadata`) no manicast checkpoint.
    """
    if not Path(base).is_file():
        raise ValueError(f"--base: {base}: no such checkpoint file")
    from manicast.forecast.checkpoint import read_metadata

    read_metadata(base)  # fail now, not after the data and Base: a raw release file is refused here


def _data_lines(
    comad: dict[str, Any],
    profile: ReproduceProfile,
    base: str | Path | None,
    recordings: dict[str, Any],
    checkpoints: dict[str, dict[int, Path]],
    train_records: Sequence[dict[str, Any]],
    real: RealMotion | None = None,
) -> list[str]:
    """The report's data section: the episodes, closed-loop runs, the family's Base and the trainings."""
    real = real or RealMotion()
    generated = f"{profile.corpus_hours:g} h of generated single-person motion"
    if real.corpus:
        corpus = (
            "the real corpora "
            + ", ".join(real.corpus)
            + (f" with {generated}" if real.with_generated else "")
            + " (read as they come; splits by recording group, runs/base/data_sources.json)"
        )
    else:
        corpus = generated
    lines = [
        f"{len(comad['episodes'])} generated CoMaD-format episodes (seed {profile.seed}); pre-training "
        f"corpus: {corpus}"
        + (
            f"; the family is also fine-tuned from the given Base {base} (columns given:...)."
            if base is not None
            else "."
        ),
    ]
    for task, recs in recordings.items():
        n = len(next(iter(recs.values()), []))
        lines.append(
            f"{task}: {n} closed-loop run(s) per forecaster on the test split (models of training seed "
            f"{profile.seed}; the controls are not planned)."
        )
    lines.append(f"Base of the family: {_origin(checkpoints['base'][profile.seed])}.")
    if base is not None:
        lines += _given_lines(Path(base), profile)
    by_model: dict[str, list[str]] = {}
    for rec in train_records:
        by_model.setdefault(rec["model"], []).append(
            f"seed {rec['seed']}: {rec['best_val_loss_mm']:.1f} mm in {rec['seconds']:.0f} s"
        )
    lines += [f"Training {m}: " + "; ".join(v) + "." for m, v in by_model.items()]
    return lines


def _command(
    profile: ReproduceProfile,
    base: str | Path | None,
    overrides: Sequence[str],
    out: Path,
    alphas: Sequence[float] = (),
    adaptive: bool = False,
    real: RealMotion | None = None,
) -> str:
    """The ``manicast reproduce`` command line that reruns this run."""
    from manicast.forecast.conformal import level_key

    real = real or RealMotion()

    return (
        "manicast reproduce"
        + (" --quick" if profile.name == "quick" else "")
        + f" --seed {profile.seed}"
        + (f" --base {base}" if base is not None else "")
        + "".join(f" --set {item}" for item in overrides)
        + (f" --alpha {','.join(level_key(a) for a in alphas)}" if alphas else "")
        + (" --adaptive" if adaptive else "")
        + (" --corpus " + " ".join(real.corpus) if real.corpus else "")
        + (" --with-generated" if real.with_generated else "")
        + (" --real-eval " + " ".join(real.evaluate) if real.evaluate else "")
        + f" --out {out}"
    )


def _check_alphas(alphas: Sequence[float], adaptive: bool) -> tuple[float, ...]:
    """The levels of ``reproduce(alphas=...)``, checked before anything runs (empty: off).

    Raises:
        ValueError: for a level outside (0, 1), or ``adaptive`` without levels.
    """
    from manicast.forecast.conformal import parse_alphas

    if not alphas:
        if adaptive:
            raise ValueError("reproduce: adaptive=True (--adaptive) needs levels (--alpha)")
        return ()
    return parse_alphas(alphas)


def _forecast_markdown(result: Any) -> str:
    """The forecasting tables: one per task (:data:`TASK_NAMES` order), then all tasks together if several."""
    groups = [g for g in TASK_NAMES if g in result.groups] or list(result.groups)
    if len(result.groups) > 1:
        forecast_md = "\n".join(f"### {g}\n\n" + result.to_markdown(groups=[g]) for g in groups)
        forecast_md += "\n### All tasks together\n\n" + result.to_markdown(groups=["all"])
    else:
        forecast_md = result.to_markdown()
    return forecast_md


# ------------------------------------------------------------ calibrated uncertainty (issue 14)
#: Levels always calibrated and covered (planning uses only the levels asked for).
COVERAGE_LEVELS: tuple[float, ...] = (0.05, 0.1, 0.2)


@dataclass
class ConformalRun:
    """What the calibrated-uncertainty stage produced (``reproduce(alphas=...)``).

    Attributes:
        models: table name -> forecaster spec (``cur``, ``cvm``, a first-seed checkpoint path).
        levels: miss levels planned with (split conformal; with ``adaptive`` also ACI).
        adaptive: planned with adaptive conformal inference as well.
        calibration_dir: the ``manicast calibrate``-format directories, one per model.
        calibration: model -> ``{"windows", "episodes", "independent_windows", "radius_1s_m"}``
            (the ``all`` group on the calibration split; radius: mean over the 7 joints at 1 s per level).
        coverage: results.json's ``coverage`` (:func:`~manicast.forecast.conformal.evaluation_coverage`).
        coverage_adaptive: model -> level -> :func:`~manicast.forecast.conformal.adaptive_coverage`.
        planning: setting (``"0.1"``, ``"0.1 ACI"``) -> task -> planning table.
        seconds: wall time of calibration and coverage, and of the planning, seconds.
    """

    models: dict[str, str]
    levels: tuple[float, ...]
    adaptive: bool
    calibration_dir: Path
    calibration: dict[str, dict[str, Any]]
    coverage: dict[str, Any]
    coverage_adaptive: dict[str, Any]
    planning: dict[str, dict[str, PlanningTable]] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)


def risk_models(profile: ReproduceProfile, checkpoints: dict[str, dict[int, Path]]) -> dict[str, str]:
    """Forecasters calibrated and planned with risk bounds: CUR, CVM and the family's first-seed models.

    ``profile.risk_models`` (None: all of them) picks a subset; FUT and WORST are never calibrated,
    the controls and the given-Base family are not (their checkpoints share recipe names with ours,
    and a calibration is matched to a closed-loop forecaster by that name).
    """
    specs = {"cur": "cur", "cvm": "cvm"}
    specs.update(
        {m: str(checkpoints[m][profile.seed]) for m in FAMILY if profile.seed in checkpoints.get(m, {})}
    )
    if profile.risk_models is not None:
        specs = {k: v for k, v in specs.items() if k in profile.risk_models}
    return specs


def _calibrate_models(
    out: Path, models: dict[str, str], levels: Sequence[float], split: str, score: str = "absolute"
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split-conformal calibration of every model on ``split`` (hand tips at the planner's hand length).

    Writes ``out/conformal/calibration/<model>/`` (``manicast calibrate``'s files).

    Returns:
        model -> :class:`~manicast.forecast.conformal.Calibration`, and model -> its summary.
    """
    from manicast.forecast.conformal import calibrate, level_key
    from manicast.forecast.evaluate import load_windows
    from manicast.robot.human_model import HumanBodyConfig
    from manicast.sim.forecasts import resolve_forecaster

    data = out / "data" / "comad"
    windows = load_windows(data, split=split)
    hand = HumanBodyConfig().hand_length
    cals: dict[str, Any] = {}
    summary: dict[str, Any] = {}
    for name, spec in models.items():
        info = {"data": str(data), "split": split, "tasks": None, "forecaster_spec": spec}
        cal = calibrate(resolve_forecaster(spec), windows, levels, info, hand_length=hand, score=score)
        cal.save(out / "conformal" / "calibration" / name)
        group = cal.groups["all"]
        cals[name] = cal
        summary[name] = {
            "forecaster": cal.forecaster,
            "windows": group.windows,
            "episodes": group.episodes,
            "independent_windows": group.independent_windows,
            "hand_length_m": hand,
            "score": cal.score,
            "radius_1s_m": {  # metres for both scores (normalised: averaged over the calibration windows)
                level_key(a): float(group.mean_radii(i)[-1, :7].mean()) for i, a in enumerate(cal.alphas)
            },
        }
    return cals, summary


def _coverage(
    out: Path,
    models: dict[str, str],
    cals: dict[str, Any],
    levels: Sequence[float],
    gamma: float,
    feedback: str = "horizon",
    method: str = "aci",
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Coverage on the test split (every window, stride 1): split conformal and an online method.

    The online method is the closed loop's (``method``, ``feedback``, step ``gamma``), replayed in
    time order.
    """
    from manicast.forecast.conformal import adaptive_coverage, evaluation_coverage, level_key
    from manicast.forecast.evaluate import load_windows, predict
    from manicast.sim.forecasts import resolve_forecaster

    windows = load_windows(out / "data" / "comad", split="test")
    forecasters = {name: resolve_forecaster(spec) for name, spec in models.items()}
    by_name = {name: cals[name] for name in models}
    coverage = evaluation_coverage(list(forecasters.items()), windows, by_name, levels)
    adaptive: dict[str, Any] = {}
    for name, forecaster in forecasters.items():
        scores = cals[name].scores(predict(forecaster, windows), windows.future)
        adaptive[name] = {
            level_key(a): adaptive_coverage(
                scores, windows, cals[name], a, gamma, feedback=feedback, method=method
            )
            for a in levels
        }
    return coverage, adaptive


def risk_plan_config(
    plan_eval: PlanEvalConfig, calibration_dir: Path, alpha: float, adaptive: bool
) -> PlanEvalConfig:
    """The planning evaluation at ``alpha``: inflated capsules, and stirring's inflated trigger.

    Table setting's beta term avoids the inflated capsules; stirring's cost has no human term at the
    closed loop's default weight, so there it is the trigger (rest once a wrist's calibrated ball
    reaches the pot) that the level changes.
    """
    import dataclasses

    closed = dataclasses.replace(
        plan_eval.closed_loop, calibrations=(str(calibration_dir),), alpha=float(alpha), adaptive=adaptive
    )
    stirring = dataclasses.replace(plan_eval.scene("reactive_stirring"), inflated_trigger=True)
    return dataclasses.replace(
        plan_eval, closed_loop=closed, scenes={**plan_eval.scenes, "reactive_stirring": stirring}
    )


def setting_key(alpha: float, adaptive: bool) -> str:
    """``"0.1"`` (split conformal) or ``"0.1 ACI"`` (adaptive): the key of a risk-bounded planning run."""
    from manicast.forecast.conformal import level_key

    return level_key(alpha) + (" ACI" if adaptive else "")


def _plan_risk(
    out: Path, run: ConformalRun, profile: ReproduceProfile, plan_eval: PlanEvalConfig, progress: bool
) -> None:
    """Closed loops of ``run.models`` on ``profile.risk_tasks`` at each level into ``run.planning``."""
    from manicast.data.comad import read_comad_directory
    from manicast.report.tables import planning_markdown

    episodes = read_comad_directory(out / "data" / "comad", splits=("test",))
    for alpha in run.levels:
        for adaptive in (False, True) if run.adaptive else (False,):
            key = setting_key(alpha, adaptive)
            config = risk_plan_config(plan_eval, run.calibration_dir, alpha, adaptive)
            for task in profile.risk_tasks:
                eps = [e for e in episodes if e.task == task]
                if not eps:
                    continue
                task_dir = out / "conformal" / "plan" / key.replace(" ", "_") / task
                recs = run_planning(
                    eps, task, run.models, config, out=task_dir / "recordings", progress=progress
                )
                table = planning_table(task, recs, config)
                (task_dir / "table.md").write_text(planning_markdown(table), encoding="utf-8")
                (task_dir / "results.json").write_text(
                    json.dumps(table.to_dict(), indent=1), encoding="utf-8"
                )
                run.planning.setdefault(key, {})[task] = table


def run_conformal(
    out: Path,
    checkpoints: dict[str, dict[int, Path]],
    profile: ReproduceProfile,
    plan_eval: PlanEvalConfig,
    alphas: Sequence[float],
    adaptive: bool = False,
    progress: bool = False,
) -> ConformalRun:
    """Calibrate, measure coverage and plan with risk bounds (the ``--alpha`` stage of ``reproduce``).

    Every model of :func:`risk_models` is calibrated (split conformal, hand tips) on the generated
    data's ``profile.risk_split`` split at :data:`COVERAGE_LEVELS` and ``alphas``; its coverage is
    measured on every ``test`` window; then it plans ``profile.risk_tasks`` at each of ``alphas``.
    """
    from manicast.forecast.conformal import parse_alphas

    levels = parse_alphas(alphas)
    models = risk_models(profile, checkpoints)
    t0 = time.perf_counter()
    all_levels = tuple(sorted({*COVERAGE_LEVELS, *levels}))
    cals, summary = _calibrate_models(out, models, all_levels, profile.risk_split, profile.risk_score)
    closed = plan_eval.closed_loop
    step = closed.quantile_step if closed.online_method == "quantile" else closed.aci_gamma
    coverage, ada = _coverage(
        out, models, cals, all_levels, step, closed.online_feedback, closed.online_method
    )
    run = ConformalRun(models, levels, adaptive, out / "conformal" / "calibration", summary, coverage, ada)
    run.seconds["calibrate and coverage"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    _plan_risk(out, run, profile, plan_eval, progress)
    run.seconds["plan with alpha"] = time.perf_counter() - t0
    logger.info("calibrated uncertainty: %s", {k: round(v, 1) for k, v in run.seconds.items()})
    return run


def _online_text(closed: ClosedLoopConfig) -> str:
    """The closed loop's online conformal method in words (the report's notes)."""
    if closed.online_method == "quantile":
        method = f"quantile tracking, step {closed.quantile_step:g} of each element's largest score"
    else:
        method = f"ACI, step size {closed.aci_gamma:g}"
    if closed.online_feedback == "per_step":
        feedback = "each step's truth as soon as it exists"
    else:
        feedback = "each forecast's truth 1 s later"
    return f"{method}, {feedback}"


def _conformal_notes(run: ConformalRun, profile: ReproduceProfile, plan_eval: PlanEvalConfig) -> list[str]:
    """What the calibrated-uncertainty stage ran, for the report (also a deviation line)."""
    from manicast.forecast.conformal import level_key

    weight = plan_eval.closed_loop.mpc.costs["human_collision"].weight
    span = (
        f"the first {profile.table_window_s:g} s of each test episode (table setting) and "
        f"{profile.pre_s:g} s before to {profile.post_s:g} s after each reach (stirring)"
        if profile.segments == "events"
        else "whole test episodes"
    )
    return [
        "Models calibrated and planned with risk bounds: "
        + ", ".join(run.models)
        + (
            f" (the profile's subset; left out: {', '.join(left)})"
            if (left := [m for m in ("cur", "cvm", *FAMILY) if m not in run.models])
            else ""
        )
        + f"; the learned ones are training seed {profile.seed}'s checkpoints (the forecasting tables pool "
        "the seeds, the coverage here is of that one seed's model).",
        f"Calibration: split conformal on the `{profile.risk_split}` split of the generated data, per "
        "horizon step and point (7 joints and the 2 hand tips at the planner's hand length), levels "
        + ", ".join(level_key(a) for a in sorted({*COVERAGE_LEVELS, *run.levels}))
        + f"; online method: {_online_text(plan_eval.closed_loop)}. Files: `conformal/calibration/<model>/`.",
        "Planned with risk bounds at alpha "
        + ", ".join(level_key(a) for a in run.levels)
        + (" (split conformal, and adaptive: ACI)" if run.adaptive else " (split conformal)")
        + f": {', '.join(profile.risk_tasks)}, over {span}, "
        f"{plan_eval.closed_loop.mpc.mppi.num_particles} MPPI particles, the segments of the plain runs.",
        "Table setting avoids the inflated capsules (its beta term); stirring rests once a forecast wrist's "
        "calibrated ball reaches the pot (the inflated trigger). Handover is not planned with risk bounds: "
        "it has no forecast-driven trigger, and the planner's own human-collision term has weight "
        f"{weight:g} here, so the inflated capsules enter none of its costs.",
        "Stirring's arm-motion rows of the risk-bounded tables (`conformal/plan/`) are measured against "
        "that run's own CUR column; the section quotes the mode rows only.",
    ]


def _conformal_report(
    out: Path,
    run: ConformalRun,
    tables: dict[str, PlanningTable],
    profile: ReproduceProfile,
    plan_eval: PlanEvalConfig,
) -> tuple[dict[str, Any], str, list[str]]:
    """results.json's keys, the figures, the report's section from them, and the deviation lines."""
    from manicast.report.conformal_figures import coverage_figure, planning_tradeoff_figure
    from manicast.report.conformal_section import conformal_markdown, conformal_results
    from manicast.report.results import planning_section

    info = {
        "levels": list(run.levels),
        "models": list(run.models),
        "adaptive": run.adaptive,
        "tasks": list(profile.risk_tasks),
        "calibration": run.calibration,
        "seconds": run.seconds,
    }
    extra = conformal_results(run.coverage, run.coverage_adaptive, tables, run.planning, info)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    figures: dict[str, str] = {}
    for model, levels in run.coverage.items():
        path = coverage_figure(
            levels, fig_dir / f"coverage_{model}.png", run.coverage_adaptive.get(model), f"coverage: {model}"
        )
        figures[f"coverage_{model}"] = str(path.relative_to(out))
    for task in profile.risk_tasks:
        by_setting = {"none": tables[task].to_dict()} if task in tables else {}
        by_setting.update({k: t[task].to_dict() for k, t in run.planning.items() if task in t})
        if len(by_setting) > 1:
            path = planning_tradeoff_figure(
                by_setting, fig_dir / f"tradeoff_{task}.png", list(run.models), task
            )
            figures[f"tradeoff_{task}"] = str(path.relative_to(out))
    shown = {**extra, "planning": planning_section(tables)}
    notes = _conformal_notes(run, profile, plan_eval)
    deviations = ["Beyond the paper (--alpha, issue 14): " + notes[0] + " " + notes[2]]
    return extra, conformal_markdown(shown, figures, notes), deviations


def _conformal_stage(
    out: Path,
    checkpoints: dict[str, dict[int, Path]],
    profile: ReproduceProfile,
    plan_eval: PlanEvalConfig,
    tables: dict[str, PlanningTable],
    alphas: Sequence[float],
    adaptive: bool,
    progress: bool,
    timings: dict[str, float],
) -> tuple[dict[str, Any], str | None, list[str]]:
    """The ``alphas`` stage of :func:`reproduce` (nothing when empty); its timings go into ``timings``."""
    if not alphas:
        return {}, None, []
    run = run_conformal(out, checkpoints, profile, plan_eval, alphas, adaptive, progress)
    timings.update(run.seconds)
    return _conformal_report(out, run, tables, profile, plan_eval)


def reproduce(
    out: str | Path,
    profile: ReproduceProfile,
    progress: bool = True,
    base: str | Path | None = None,
    overrides: Sequence[str] = (),
    alphas: Sequence[float] = (),
    adaptive: bool = False,
    real: RealMotion | None = None,
) -> ReproduceResult:
    """Run the whole pipeline (see the module docstring) into ``out``.

    Args:
        out: output directory; it must not already hold a run (no run overwrites another).
        profile: :data:`PROFILES` ``["quick"]`` or ``["full"]`` (or a custom one).
        progress: show progress bars.
        base: a Base checkpoint (ours or an imported release one) to fine-tune the family from
            instead of training Base here.
        overrides: ``KEY=VALUE`` fields of the closed loops' config, applied after the profile's
            (see :func:`plan_config`); checked before anything runs.
        alphas: miss levels of calibrated uncertainty (issue 14; empty: off): after the plain
            planning, :func:`run_conformal` calibrates, measures coverage and plans at each level;
            results.json and report.md gain its section (:mod:`manicast.report.conformal_section`).
        adaptive: with ``alphas``, also plan with adaptive conformal inference at each level.
        real: real motion (issue 21): Base pre-trained on real corpora (``real.corpus``, instead of or
            with the generated corpus) and the report's real-motion section on held-out real
            recordings (``real.evaluate``; results.json ``real_motion``). None: neither.

    Returns:
        The report and results.json paths, the planning tables, the forecasting results and the timings.

    Raises:
        ValueError: if ``out`` already holds files, or for a bad override.
    """
    from manicast.report.builder import ReportInputs, build_report
    from manicast.report.figures import event_aligned_figure
    from manicast.report.observations import acceptance_checks, observation_verdicts
    from manicast.report.results import build_results, forecasting_section, paired_section
    from manicast.rundirs import check_run_dir, new_run_dir

    out = check_run_dir(out)  # no run overwrites another (manicast.rundirs)
    overrides = tuple(overrides)
    plan_eval = plan_config(profile, overrides)  # a bad --set fails now, not after training
    alphas = _check_alphas(alphas, adaptive)
    if base is not None:
        _check_base(base)
    real = _checked_real(real)  # a missing or unreadable source fails now, not after the training
    out = new_run_dir(out, "reproduce")
    timings: dict[str, float] = {}
    supported = controls_supported() if profile.controls else {}
    controls = [name for name, ok in supported.items() if ok]
    for name, ok in supported.items():
        if not ok:
            logger.warning(
                "control %s left out: transitions=%r is not a training source", name, CONTROLS[name]
            )
    data = _timed(
        timings,
        "generate data",
        lambda: _generate(out, profile, progress, not real.corpus or real.with_generated),
    )
    checkpoints, train_records = _timed(
        timings,
        "train family",
        lambda: _train_family(out, profile, progress, controls, None if base is None else Path(base), real),
    )
    result = _timed(
        timings, "evaluate forecasting", lambda: _evaluate_forecasts(out, checkpoints, profile, progress)
    )
    real_md, real_entry = _real_stage(out, checkpoints, real, profile, timings)
    forecast = result.to_dict()
    paired = paired_section(result)
    planned = (*FAMILY, *profile.given_planned)
    plan_models = {name: checkpoints[name][profile.seed] for name in planned if name in checkpoints}
    tables, recordings, config = _timed(
        timings, "evaluate planning", lambda: _plan(out, plan_models, profile, plan_eval, progress)
    )
    conformal_extra, conformal_md, conformal_dev = _conformal_stage(
        out, checkpoints, profile, plan_eval, tables, alphas, adaptive, progress, timings
    )

    def make_figures() -> dict[str, Path]:
        figs = _figures(out, forecast, recordings, config, profile)
        event = event_aligned_figure(forecast, out / "figures" / "event_aligned.png")
        if event is not None:
            figs["event_aligned"] = event
        return figs

    figures = _timed(timings, "figures", make_figures)
    comad = data["comad"]
    lines = _data_lines(comad, profile, base, recordings, checkpoints, train_records, real)
    settings = {
        "profile": asdict(profile),
        "closed_loop": asdict(config.closed_loop),
        "overrides": list(overrides),
        "plan": {k: v for k, v in asdict(config).items() if k not in ("closed_loop",)},
        "checkpoints": {k: {str(s): str(p) for s, p in v.items()} for k, v in checkpoints.items()},
        "base": None if base is None else str(base),
        "alphas": list(alphas),
        "adaptive": adaptive,
        "real_motion": asdict(real),
    }
    command = _command(profile, base, overrides, out, alphas, adaptive, real)
    forecast_md = _forecast_markdown(result)
    verdicts = observation_verdicts(tables, forecast, paired)
    checks = acceptance_checks(tables, forecasting_section(result)["forecasting"], paired)
    inputs = ReportInputs(
        title="ManiCast reproduction",
        profile=profile.describe(),
        command=command,
        timings_s=timings,
        data=lines,
        data_table=data_table(comad, result),
        forecast_markdown=forecast_md,
        forecast_results=forecast,
        planning=tables,
        conformal_markdown=conformal_md,
        real_motion_markdown=real_md,
        figures=figures,
        settings=settings,
        deviations=_deviations(
            profile, checkpoints, None if base is None else Path(base), config, overrides, train_records, real
        )
        + conformal_dev,
        paired=paired,
        controls=_control_lines(paired, supported),
        statistics=_statistics_lines(profile, result),
        checks=checks,
        notes=[
            "The numbers measure this framework on generated data, not the paper's robot.",
            "Stirring mode switches use the issue's rule (rest while any forecast wrist is within epsilon of "
            "the pot over the horizon); the offline rows use the released evaluation's rule (final-step "
            "right wrist x >= 0.4 m, matched within 1 s).",
            f"Python {sys.version.split()[0]}.",
        ],
    )
    report = build_report(out, inputs)
    results = build_results(
        result,
        tables,
        verdicts,
        seed=profile.seed,
        seeds=list(profile.train_seeds),
        profile=profile.name,
        base=None if base is None else str(base),
        controls={name: name in controls for name in CONTROLS},
        checks=checks,
        timings_s=timings,
        **conformal_extra,
        **({"real_motion": real_entry} if real_entry is not None else {}),
    )
    results_path = out / "results.json"
    results_path.write_text(json.dumps(results, indent=1), encoding="utf-8")
    (out / "timings.json").write_text(json.dumps(timings, indent=1), encoding="utf-8")
    (out / "config.json").write_text(json.dumps(settings, indent=1, default=str), encoding="utf-8")
    logger.info("report written to %s (%.1f s in all)", report, sum(timings.values()))
    return ReproduceResult(report, tables, forecast, timings, results_path)
