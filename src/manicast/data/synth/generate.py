"""Top-level generators: the embedded CoMaD-format dataset and the pre-training motion corpus.

:func:`generate_dataset` writes what the real release has, in its layout, through the CoMaD writer
(:func:`manicast.data.comad.write_comad_directory`)::

    OUT/reactive_stirring/{train,val,test}/reactive_stirring_<i>.json      19 episodes
    OUT/handover/{train,val,test}/handover_<i>.json                        27 episodes
    OUT/table_setting/{train,val,test}/table_setting_<i>.json              15 episodes
    OUT/reactive_stirring/reactive_stirring_transitions.json, ..._metadata.json
    OUT/handover/handover_transitions.json
    OUT/splits.txt
    OUT/synth/summary.json     what was generated (people, scale, annotation statistics, timings)
    OUT/synth/events.json      ground-truth event times per episode (reach onsets, handover times, ...)

Episode ``i`` of a task lands in the split the release puts it in (:data:`RELEASE_SPLITS`), so the split
sizes match the real ``splits.txt``. Two invented participants play all episodes, as two people
recorded all of CoMaD. Every episode has its own random stream (seed, task, index), so an episode does
not change when others are added.

:func:`generate_corpus` writes single-person upper-body motion (see :mod:`manicast.data.synth.corpus`).
"""

from __future__ import annotations

import json
import logging
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from manicast.conventions import TASK_NAMES
from manicast.data.comad import write_comad_directory
from manicast.data.episode import Episode
from manicast.data.synth.anthropometry import Person
from manicast.data.synth.corpus import write_corpus
from manicast.data.synth.mocap import WRITE_DECIMALS, MocapNoise
from manicast.data.synth.tasks import EPISODE_SCRIPTS, GeneratedEpisode
from manicast.rundirs import write_generated

logger = logging.getLogger(__name__)

#: The release's split of each task's episode indices (from its ``splits.txt``).
RELEASE_SPLITS: dict[str, dict[str, tuple[int, ...]]] = {
    "reactive_stirring": {
        "train": (0, 2, 3, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 18),
        "val": (1, 15, 16),
        "test": (4, 17),
    },
    "handover": {
        "train": (0, 1, 3, 4, 7, 8, 11, 12, 13, 15, 16, 17, 18, 20, 21, 22, 23, 24, 25, 26),
        "val": (5, 6, 9, 14),
        "test": (2, 10, 19),
    },
    "table_setting": {
        "train": (0, 1, 2, 5, 7, 8, 9, 10, 11, 12, 14),
        "val": (6, 13),
        "test": (3, 4),
    },
}
#: ``--quick``: episodes per task and their splits.
QUICK_SPLITS: dict[str, tuple[int, ...]] = {"train": (0, 1), "val": (2,), "test": (3,)}
#: The two invented participants.
PARTICIPANTS: tuple[str, str] = ("Alex", "Sam")


def participants(seed: int) -> tuple[Person, Person]:
    """The two participants of a dataset generated with ``seed`` (bodies and styles fixed by the seed)."""
    rng = np.random.default_rng([seed, 7919])
    return Person.sample(PARTICIPANTS[0], rng), Person.sample(PARTICIPANTS[1], rng)


def _split_table(quick: bool) -> dict[str, dict[int, str]]:
    table = {}
    for task in TASK_NAMES:
        splits = QUICK_SPLITS if quick else RELEASE_SPLITS[task]
        table[task] = {i: split for split, indices in splits.items() for i in indices}
    return table


def generate_episode(
    task: str,
    index: int,
    people: tuple[Person, Person],
    seed: int,
    *,
    quick: bool = False,
    noise: MocapNoise | None = None,
) -> GeneratedEpisode:
    """One episode of ``task`` (its own random stream ``(seed, task, index)``), by its script.

    The script is :data:`manicast.data.synth.tasks.EPISODE_SCRIPTS` ``[task]``.

    Raises:
        ValueError: for an unknown task.
    """
    if task not in TASK_NAMES:
        raise ValueError(f"task must be one of {TASK_NAMES} (got {task!r})")
    noise = noise or MocapNoise()
    rng = np.random.default_rng([seed, TASK_NAMES.index(task) + 1, index])
    role = int(rng.integers(2))  # which participant stands on the human side (reaches, gives)
    name = f"{task}_{index}"
    return EPISODE_SCRIPTS[task](people, name, rng, human_index=role, noise=noise, quick=quick)


def generate_episodes(
    seed: int = 0, quick: bool = False, tasks: tuple[str, ...] = TASK_NAMES, progress: bool = False
) -> list[GeneratedEpisode]:
    """All episodes of the dataset in memory, each with ``metadata["split"]`` set.

    Args:
        seed: dataset seed.
        quick: a few short episodes per task instead of CoMaD's scale.
        tasks: which tasks.
        progress: show a progress bar.
    """
    people = participants(seed)
    table = _split_table(quick)
    jobs = [(task, i) for task in tasks for i in sorted(table[task])]
    out = []
    for task, i in tqdm(jobs, desc="generating episodes", unit="episode", disable=not progress):
        generated = generate_episode(task, i, people, seed, quick=quick)
        generated.episode.metadata["split"] = table[task][i]
        out.append(generated)
    return out


def annotation_statistics(episodes: list[Episode]) -> dict[str, dict[str, float]]:
    """Per task: episodes, duration, windows per episode, window lengths and the transition fraction.

    The transition fraction is the share of 120 Hz frames inside an annotated window.
    """
    stats: dict[str, dict[str, float]] = {}
    for task in sorted({ep.task for ep in episodes if ep.task}):
        eps = [ep for ep in episodes if ep.task == task]
        lengths = [w.duration_s for ep in eps for w in ep.transitions]
        fractions = [float(ep.transition_mask().mean()) for ep in eps]
        durations = [ep.duration_s for ep in eps]
        stats[task] = {
            "episodes": len(eps),
            "duration_mean_s": float(np.mean(durations)),
            "duration_min_s": float(np.min(durations)),
            "duration_max_s": float(np.max(durations)),
            "windows_per_episode": float(np.mean([len(ep.transitions) for ep in eps])),
            "window_mean_s": float(np.mean(lengths)) if lengths else math.nan,
            "window_min_s": float(np.min(lengths)) if lengths else math.nan,
            "window_max_s": float(np.max(lengths)) if lengths else math.nan,
            "transition_fraction": float(np.mean(fractions)),
        }
    return stats


def _person_summary(person: Person) -> dict[str, Any]:
    b, s = person.body, person.style
    return {
        "name": person.name,
        "height_m": round(b.height, 4),
        "upper_arm_m": round(b.upper_arm, 4),
        "forearm_m": round(b.forearm, 4),
        "shoulder_width_m": round(2 * b.shoulder_half_width, 4),
        "fitts_a_s": round(s.fitts_a, 4),
        "fitts_b_s_per_bit": round(s.fitts_b, 4),
        "handedness": "right" if s.handedness > 0 else "left",
    }


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return round(float(value), 4)
    if isinstance(value, np.integer):
        return int(value)
    return value


def generate_dataset(
    out: str | Path, seed: int = 0, quick: bool = False, progress: bool = False, *, force: bool = False
) -> dict[str, Any]:
    """Generate the embedded two-person dataset and write it in the CoMaD release layout.

    Args:
        out: output directory (created). What is written is recorded in ``OUT/.manicast-manifest``;
            a re-run replaces only the files it recorded (and removes those it no longer writes); a
            directory holding other files is refused (see :func:`manicast.rundirs.write_generated`).
        seed: dataset seed; the same seed gives the same files.
        quick: four short episodes per task (2 train, 1 val, 1 test) for tests and the quick profile.
        progress: show progress bars.
        force: write beside files this generator did not write (they are never deleted or
            overwritten: a run that would overwrite one is refused).

    Returns:
        The summary also written to ``OUT/synth/summary.json``: participants, per-task annotation
        statistics (:func:`annotation_statistics`), episode files and timings in seconds.

    Raises:
        DataError: ``out`` holds foreign files (without ``force``), the run would overwrite one, or
            ``out`` cannot be a directory.
    """
    return write_generated(
        out,
        "manicast.data.synth",
        lambda staging: _write_dataset(staging, seed, quick, progress),
        force=force,
    )


def _write_dataset(out: Path, seed: int, quick: bool, progress: bool) -> dict[str, Any]:
    """Generate the dataset and write it under ``out`` (a fresh staging directory)."""
    t0 = time.perf_counter()
    generated = generate_episodes(seed, quick, progress=progress)
    t_generate = time.perf_counter() - t0
    episodes = [g.episode for g in generated]
    t1 = time.perf_counter()
    files = write_comad_directory(episodes, out, decimals=WRITE_DECIMALS, progress=progress)
    t_write = time.perf_counter() - t1
    people = participants(seed)
    summary: dict[str, Any] = {
        "generator": "manicast.data.synth",
        "seed": seed,
        "quick": quick,
        "rate_hz": 120.0,
        "participants": [_person_summary(p) for p in people],
        "mocap_noise": MocapNoise().__dict__,
        "tasks": annotation_statistics(episodes),
        "episodes": [str(f.relative_to(out)) for f in files],
        "missing_marker_fraction": float(
            np.mean([t.missing.mean() for ep in episodes for t in ep.persons.values()])
        ),
        "generate_s": t_generate,
        "write_s": t_write,
    }
    events = {g.episode.name: g.events for g in generated}
    (out / "synth").mkdir(parents=True, exist_ok=True)
    (out / "synth" / "summary.json").write_text(
        json.dumps(_jsonable(summary), indent=2) + "\n", encoding="utf-8"
    )
    (out / "synth" / "events.json").write_text(
        json.dumps(_jsonable(events), indent=1) + "\n", encoding="utf-8"
    )
    logger.info(
        "generated %d episodes in %.1f s, wrote them to %s in %.1f s", len(episodes), t_generate, out, t_write
    )
    return summary


def generate_corpus(
    out: str | Path, hours: float, seed: int = 0, progress: bool = False, *, force: bool = False
) -> dict[str, Any]:
    """Generate ``hours`` of single-person motion for pre-training (see :mod:`manicast.data.synth.corpus`).

    The output directory follows the same policy as :func:`generate_dataset`: a re-run into its own
    directory replaces its files and leaves no stale episodes; foreign files are never touched.

    Returns:
        A summary (episodes, subjects, hours, timings), also written to ``OUT/synth/summary.json``.

    Raises:
        ValueError: for a non-positive or non-finite ``hours`` (before anything is written).
        DataError: see :func:`generate_dataset`.
    """
    if not (math.isfinite(hours) and hours > 0):
        raise ValueError(f"hours must be a positive number (got {hours!r})")
    return write_generated(
        out,
        "manicast.data.synth.corpus",
        lambda staging: write_corpus(staging, hours, seed, progress=progress),
        force=force,
    )
