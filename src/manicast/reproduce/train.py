"""Stage 2, train: the model family, Base first, each learned model and control per seed.

Writes ``OUT/runs/<recipe>/seed<k>/`` (``OUT/runs/base/`` once; with ``--base`` also
``OUT/runs/given-base/<recipe>/seed<k>/``); its record is ``OUT/stages/train.json``
(:class:`~manicast.reproduce.records.TrainOutput`: every checkpoint by model and seed, one line per
training run). With ``profile.jobs > 1`` the runs go to worker processes of one torch thread each.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from manicast.reproduce.profile import (
    CONTROLS,
    FAMILY,
    GIVEN_FAMILY,
    GIVEN_PREFIX,
    RealMotion,
    ReproduceProfile,
)
from manicast.reproduce.records import RunInputs, TrainOutput

logger = logging.getLogger(__name__)

#: The stage's name in the report's timing table.
TIMING = "train family"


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


def train_family(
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


def run_train(out: Path, inputs: RunInputs, progress: bool = False) -> TrainOutput:
    """Train the family into ``out/runs`` (see :func:`train_family`); checkpoints relative to ``out``."""
    t0 = time.perf_counter()
    checkpoints, records = train_family(
        out, inputs.profile, progress, inputs.controls, inputs.base_path, inputs.real
    )
    seconds = {TIMING: time.perf_counter() - t0}
    rel = {m: {s: _relative(p, out) for s, p in by_seed.items()} for m, by_seed in checkpoints.items()}
    return TrainOutput(rel, records, seconds)


def _relative(path: Path, out: Path) -> str:
    """``path`` relative to ``out`` when inside it (a run directory moves as a whole), else as given."""
    try:
        return os.path.relpath(path, out) if Path(path).resolve().is_relative_to(out.resolve()) else str(path)
    except ValueError:  # another drive
        return str(path)
