"""Where the episodes of a CoMaD directory are: its layout, its splits, and reading it whole."""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from manicast.data.comad.annotations import SPLITS, TaskAnnotations, load_annotations, read_splits_file
from manicast.data.comad.episode import build_episode, infer_task, read_tracks
from manicast.data.comad.parse import check_up_axis
from manicast.data.episode import Episode
from manicast.errors import DataError

logger = logging.getLogger(__name__)

_ANNOTATION_SUFFIXES = ("_transitions.json", "_metadata.json")


_RESERVED_JSON = ("mapping.json",)


def natural_key(name: str) -> list[Any]:
    """Sort key that orders ``handover_2`` before ``handover_10``."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)]


def is_episode_file(path: Path) -> bool:
    """True for a ``.json`` that is not one of the release's annotation files."""
    name = path.name
    return (
        path.is_file()
        and name.endswith(".json")
        and name not in _RESERVED_JSON
        and not name.endswith(_ANNOTATION_SUFFIXES)
    )


def episode_files(directory: Path) -> list[Path]:
    """The episode files of one directory, in natural order."""
    return sorted((p for p in directory.iterdir() if is_episode_file(p)), key=lambda p: natural_key(p.name))


def _split_dirs(directory: Path) -> list[str]:
    return [s for s in SPLITS if (directory / s).is_dir()]


def find_comad_layout(root: str | Path) -> str | None:
    """Which CoMaD directory layout ``root`` has.

    Returns:
        ``"tasks"`` (``root/<task>/<split>/*.json``), ``"splits"`` (``root/<split>/*.json``, root is a
        task directory), ``"flat"`` (``root/*.json`` episodes) or None.
    """
    root = Path(root)
    if not root.is_dir():
        return None
    if any(child.is_dir() and _split_dirs(child) for child in root.iterdir()):
        return "tasks"
    if _split_dirs(root):
        return "splits"
    if episode_files(root):
        return "flat"
    return None


def read_comad_directory(
    root: str | Path,
    *,
    splits: Sequence[str] = SPLITS,
    tasks: Sequence[str] | None = None,
    up_axis: str = "z",
    progress: bool = False,
    cache: bool = True,
) -> list[Episode]:
    """Read every episode of a CoMaD directory with its annotations.

    Layouts: ``root/<task>/<split>/*.json`` (the release), ``root/<split>/*.json`` (root is one task's
    directory) or a flat ``root/*.json`` (task from the file name, split from ``root/splits.txt`` when
    present; ``splits`` does not filter a flat directory). Annotation files are looked up in the task
    directory, then in ``root``. A ``root/splits.txt`` must agree with the directories.

    Args:
        root: the directory.
        splits: splits to read, in this order.
        tasks: tasks to read (default: all found).
        up_axis: ``"z"`` or ``"y"`` (see :func:`read_comad_episode`).
        progress: show a progress bar.
        cache: use and keep the binary cache beside each file (see :func:`read_comad_episode`).

    Returns:
        Episodes ordered by task name, then split (in ``splits`` order), then natural file order.

    Raises:
        DataError: if no episode is found, a requested task is absent, a file is listed in two
            splits, or any file is bad.
    """
    check_up_axis(up_axis)
    root = Path(root)
    for split in splits:
        if split not in SPLITS:
            raise ValueError(f"splits must be among {SPLITS} (got {split!r})")
    layout = find_comad_layout(root)
    if layout is None:
        raise DataError(
            root, "layout", "no CoMaD episodes (<task>/<split>/*.json, <split>/*.json or *.json)", str(root)
        )
    splits_path = root / "splits.txt"
    listed = read_splits_file(splits_path) if splits_path.is_file() else {}
    listed_split = {
        (t, f): s for t, by_split in listed.items() for s, files in by_split.items() for f in files
    }
    jobs = _jobs(root, layout, splits, listed_split)
    if tasks is not None:
        jobs = _only_tasks(jobs, tasks, root)
    _check_jobs(jobs, layout, listed_split, splits_path)
    annotation_sets: dict[tuple[str | None, tuple[Path, ...]], TaskAnnotations] = {}
    episodes = []
    for task, split, f, dirs in tqdm(jobs, desc="reading CoMaD", unit="episode", disable=not progress):
        if (task, dirs) not in annotation_sets:
            annotation_sets[task, dirs] = load_annotations(dirs, task)
        annotations = annotation_sets[task, dirs]
        tracks = read_tracks(f, up_axis, annotations.marker_order, cache)
        episodes.append(
            build_episode(
                f,
                tracks,
                task=task,
                split=split,
                annotations=annotations,
                transitions=None,
                reaching_person=None,
            )
        )
    _warn_unknown_transitions(annotation_sets, _jobs(root, layout, SPLITS, listed_split))
    logger.debug("read %d CoMaD episodes from %s", len(episodes), root)
    return episodes


def _warn_unknown_transitions(
    annotation_sets: dict[tuple[str | None, tuple[Path, ...]], TaskAnnotations], every_job: list[_Job]
) -> None:
    """Warn once per transitions file about entries naming an episode file the directory lacks.

    ``every_job`` lists the episode files of every split (not only those read), so an entry of
    another split is no surprise. An entry without its file is ignored; usually a file was renamed
    or a copy of the release is partial.
    """
    existing = {(task, f.name) for task, _, f, _ in every_job}
    for (task, _), found in annotation_sets.items():
        if found.transitions is None:
            continue
        unknown = [name for name in found.transitions if (task, name) not in existing]
        if unknown:
            shown = ", ".join(repr(n) for n in unknown[:5]) + (", ..." if len(unknown) > 5 else "")
            logger.warning(
                "%s: %d entr%s for episode files that do not exist (ignored): %s",
                found.transitions_path,
                len(unknown),
                "y" if len(unknown) == 1 else "ies",
                shown,
            )


#: One episode file to read: (task, split, file, directories where its annotations may live).
_Job = tuple[str | None, str | None, Path, tuple[Path, ...]]


def _jobs(
    root: Path, layout: str, splits: Sequence[str], listed_split: dict[tuple[str, str], str]
) -> list[_Job]:
    """The episode files of ``root`` in reading order: task, then split (``splits`` order), then name."""
    jobs: list[_Job] = []
    if layout == "tasks":
        task_dirs = sorted((c for c in root.iterdir() if c.is_dir() and _split_dirs(c)), key=lambda p: p.name)
        for task_dir in task_dirs:
            for split in splits:
                if (task_dir / split).is_dir():
                    jobs += [
                        (task_dir.name, split, f, (task_dir, root)) for f in episode_files(task_dir / split)
                    ]
        return jobs
    if layout == "splits":
        for split in splits:
            if (root / split).is_dir():
                jobs += [(root.name, split, f, (root, root.parent)) for f in episode_files(root / split)]
        return jobs
    for f in episode_files(root):
        task = infer_task(f)
        listed_as = [(t, s) for (t, name), s in listed_split.items() if name == f.name]
        if task is None and len(listed_as) == 1:
            task = listed_as[0][0]  # splits.txt names the task of a file named otherwise
        listed = next((s for t, s in listed_as if t == task), None)
        jobs.append((task, listed, f, (root,)))
    jobs.sort(
        key=lambda job: (job[0] or "", SPLITS.index(job[1]) if job[1] else -1, natural_key(job[2].name))
    )
    return jobs


def _only_tasks(jobs: list[_Job], tasks: Sequence[str], root: Path) -> list[_Job]:
    """The jobs of ``tasks``; :class:`DataError` for a task without episodes."""
    found = {job[0] for job in jobs}
    for task in tasks:
        if task not in found:
            raise DataError(
                root, "tasks", f"no episodes of this task (found {sorted(t for t in found if t)})", task
            )
    return [job for job in jobs if job[0] in set(tasks)]


def _check_jobs(
    jobs: list[_Job], layout: str, listed_split: dict[tuple[str, str], str], splits_path: Path
) -> None:
    """No episode in two splits, and ``splits.txt`` agrees with the directories."""
    seen: dict[tuple[str | None, str], Path] = {}
    for task, split, f, _ in jobs:
        if (task, f.name) in seen:
            raise DataError(f, "split", f"the same episode is also in {seen[task, f.name]}", split)
        seen[task, f.name] = f
        listed = None if task is None else listed_split.get((task, f.name))
        if layout != "flat" and listed is not None and listed != split:
            raise DataError(splits_path, f.name, f"lists it in {listed!r}, but it is in", split)
