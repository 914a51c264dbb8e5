"""The windows of a run: read, filter, split and window the data, and mark the transition windows.

**Splits.** CoMaD episodes keep their ``metadata["split"]``; others are split 8:1:1 by episode with
``split_seed`` (:func:`~manicast.data.windows.split_episodes`).

**Transitions.** ``"annotated"``: the annotated windows (table setting counts as transition as a whole,
as in the release's reader); in reactive stirring only the reaching person's windows are transitions
(the release's intent: its stirring loop takes the annotated ``name`` only). ``"cost"``: the top
``delta`` % of each task's windows by ``C_max`` (:mod:`manicast.forecast.transition_costs`). Two
controls that must show no gain, both drawn with the run's ``seed`` (another draw for validation):
``"random"``, as many windows per task as the annotated ``P_T``, drawn uniformly from that task's
eligible windows (:func:`~manicast.data.windows.random_transition_mask`); ``"shuffled"``, the
annotated runs of each episode and person moved, keeping their lengths, to random non-overlapping
places of the same episode and person (:func:`~manicast.data.windows.shuffled_transition_mask`). A
task whose eligible windows are all transitions (table setting) is the same under both controls.

Reading and windowing a data directory happens once per process (an in-process cache keyed by the
files' sizes and times and the windowing settings); the transition masks are made for each run.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import os
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from manicast.data.episode import Episode
from manicast.data.windows import (
    WindowSet,
    make_window_set,
    random_transition_mask,
    reaching_person_mask,
    shuffled_transition_mask,
    split_episodes,
)
from manicast.forecast.training.config import TrainConfig
from manicast.forecast.transition_costs import cost_transitions

logger = logging.getLogger(__name__)


@dataclass
class TrainingData:
    """Windows of one run, pre-stacked for fast batching.

    Attributes:
        train: training windows.
        val: validation windows.
        train_transition: ``(N_train,)`` bool transition mask used for ``P_T``.
        val_transition: ``(N_val,)`` bool transition mask of the validation windows.
        description: where the data came from (a path, or a description of in-memory episodes).
        fingerprint: hex digest of the windows and masks.
        tasks: tasks present in the training windows.
        episodes: number of episodes per split.
    """

    train: WindowSet
    val: WindowSet
    train_transition: np.ndarray
    val_transition: np.ndarray
    description: str
    fingerprint: str
    tasks: tuple[str, ...]
    episodes: dict[str, int]


@dataclass
class _Windowed:
    """Split and windowed episodes (what :func:`prepare_data` keeps between runs on the same data)."""

    train: WindowSet
    val: WindowSet
    eligible: dict[str, np.ndarray]
    description: str
    episodes: dict[str, int]
    windows_digest: str


#: Windowed data of recent runs, keyed by the data's files (size, mtime) and the windowing settings.
#: Training the family on one data directory in one process then reads and windows it once.
_WINDOWED: OrderedDict[tuple[Any, ...], _Windowed] = OrderedDict()
_WINDOWED_MAX = 2


def clear_prepared_cache() -> None:
    """Forget the windowed data that :func:`prepare_data` keeps between runs (frees its memory)."""
    _WINDOWED.clear()


def prepare_data(
    config: TrainConfig, data: str | Path | Sequence[Episode], read_options: Mapping[str, Any] | None = None
) -> TrainingData:
    """Read, filter, split and window the data of a run, and mark its transition windows.

    Reading and windowing a data directory is done once per process: later runs on the same files
    with the same windowing settings reuse the windows (see :func:`clear_prepared_cache`); the
    transition masks are made for each run. The returned window sets are shared with those runs:
    read them, do not modify them in place.

    Args:
        config: the run.
        data: a data directory/file for :func:`manicast.data.io.read_episodes`, or episodes.
        read_options: keyword options of the reader (e.g. ``smpl_skeleton=`` for AMASS).

    Raises:
        ValueError: when nothing is left to train or validate on, or a recipe that needs transition
            windows finds none.
    """
    windowed = _window_data(config, data, read_options)
    train, val, description = windowed.train, windowed.val, windowed.description
    masks = {
        split: transition_mask(config, windows, windowed.eligible[split], split)
        for split, windows in (("train", train), ("val", val))
    }
    if config.transition_fraction > 0 and not masks["train"].any():
        raise ValueError(
            f"{description}: transitions={config.transitions}: recipe {config.recipe} samples transition "
            f"windows (f={config.transition_fraction}) but the training split has none"
        )
    return TrainingData(
        train=train,
        val=val,
        train_transition=masks["train"],
        val_transition=masks["val"],
        description=description,
        fingerprint=_fingerprint(
            np.frombuffer(bytes.fromhex(windowed.windows_digest), np.uint8), masks["train"], masks["val"]
        ),
        tasks=tuple(sorted({str(t) for t in train.task if t})),
        episodes=dict(windowed.episodes),
    )


def transition_mask(config: TrainConfig, windows: WindowSet, eligible: np.ndarray, split: str) -> np.ndarray:
    """``(N,)`` bool: the windows of ``P_T`` under ``config.transitions``.

    ``"annotated"`` and ``"cost"`` as the module docstring says; the controls start from the annotated
    ``P_T`` and keep its size per task (``"random"``) or per episode and person (``"shuffled"``), drawn with
    ``config.seed`` (a different draw for the validation ``split``).
    """
    if config.transitions == "cost":
        return cost_transitions(windows, config.cost_config(), eligible)
    annotated = windows.is_transition & eligible
    seed = config.seed * 2 + (1 if split == "val" else 0)
    if config.transitions == "random":
        return random_transition_mask(windows, annotated, eligible, seed)
    if config.transitions == "shuffled":
        return shuffled_transition_mask(windows, annotated, eligible, seed)
    return annotated


def _window_data(
    config: TrainConfig, data: str | Path | Sequence[Episode], read_options: Mapping[str, Any] | None
) -> _Windowed:
    """The split and windowed data, from the cache when these files were windowed the same way."""
    key = _data_key(config, data, read_options)
    if key is not None and key in _WINDOWED:
        _WINDOWED.move_to_end(key)
        logger.debug("%s: windows reused from an earlier run in this process", key[0])
        return _WINDOWED[key]
    episodes, description = _read(data, read_options)
    splits = _split(config, _select_tasks(config, episodes, description), description)
    configs = {"train": config.window_config(), "val": config.val_window_config()}
    # Playback-speed augmentation: the training episodes once more at each speed (validation as it is).
    faster = [ep for s in config.augment.speeds for ep in at_speed(splits["train"], s)]
    windowed = {"train": [*splits["train"], *faster], "val": splits["val"]}
    parts = {k: make_window_set(windowed[k], configs[k]) for k in ("train", "val")}
    for name, windows in parts.items():
        if len(windows) == 0:
            raise ValueError(f"{description}: {name} split: no complete {configs[name].length}-frame window")
    train, val = parts["train"], parts["val"]
    out = _Windowed(
        train=train,
        val=val,
        eligible={k: _eligible_persons(parts[k], windowed[k], config.stirring_reaching_only) for k in parts},
        description=description,
        episodes={k: len(v) for k, v in splits.items()},
        windows_digest=_fingerprint(train.history, train.future, val.history, val.future),
    )
    if key is not None:
        _WINDOWED[key] = out
        while len(_WINDOWED) > _WINDOWED_MAX:
            _WINDOWED.popitem(last=False)
    return out


def at_speed(episodes: Sequence[Episode], speed: float) -> list[Episode]:
    """The episodes played ``speed`` times as fast: the same frames at ``speed x`` their rate.

    Annotated transition times (seconds) shrink by the same factor. A speed above 1 gives fewer
    windows (each recording lasts ``1 / speed`` as long), below 1 more.
    """
    out = []
    for ep in episodes:
        transitions = [
            dataclasses.replace(t, start_s=t.start_s / speed, end_s=t.end_s / speed) for t in ep.transitions
        ]
        out.append(
            dataclasses.replace(
                ep,
                rate_hz=ep.rate_hz * speed,
                transitions=transitions,
                metadata={**ep.metadata, "playback_speed": speed},
            )
        )
    return out


def _read(
    data: str | Path | Sequence[Episode], read_options: Mapping[str, Any] | None
) -> tuple[list[Episode], str]:
    """The episodes and a description of where they came from."""
    if isinstance(data, str | os.PathLike):
        path = Path(data)
        if not path.exists():
            raise FileNotFoundError(f"{path}: no such data directory or file")
        from manicast.data.io import read_episodes  # the reader dispatch (CoMaD, CMU, BVH, AMASS, ...)

        return list(read_episodes(path, **dict(read_options or {}))), str(path)
    episodes = list(data)
    if not all(isinstance(ep, Episode) for ep in episodes):
        raise ValueError("data: expected a path or a sequence of Episode objects")
    return episodes, f"<{len(episodes)} episodes in memory>"


def _select_tasks(config: TrainConfig, episodes: list[Episode], description: str) -> list[Episode]:
    """The episodes of ``config.tasks`` (CoMaD data), or all of them (a corpus)."""
    if config.source == "comad":
        found = sorted({str(ep.task) for ep in episodes})
        episodes = [ep for ep in episodes if ep.task in config.tasks]
        if not episodes:
            raise ValueError(
                f"{description}: tasks: expected episodes of {list(config.tasks)}, found tasks {found}"
            )
    if not episodes:
        raise ValueError(f"{description}: no episodes to train on")
    return episodes


def _split(config: TrainConfig, episodes: list[Episode], description: str) -> dict[str, list[Episode]]:
    """The episodes' splits, with one validation episode taken from training when the split has none."""
    splits = split_episodes(episodes, seed=config.split_seed)
    if not splits["val"] and len(splits["train"]) > 1:
        moved = splits["train"].pop()
        splits["val"].append(moved)
        logger.warning(
            "%s: no validation episode in the split; using %r for validation", description, moved.name
        )
    if not splits["train"] or not splits["val"]:
        raise ValueError(
            f"{description}: split: need at least one train and one val episode "
            f"(got {len(splits['train'])} train, {len(splits['val'])} val)"
        )
    return splits


def _eligible_persons(windows: WindowSet, episodes: Sequence[Episode], reaching_only: bool) -> np.ndarray:
    """``(N,)`` bool: windows whose person may be in a transition (stirring: the reaching person only)."""
    if not reaching_only:
        return np.ones(len(windows), dtype=bool)
    return reaching_person_mask(windows, episodes)


def _fingerprint(*arrays: np.ndarray) -> str:
    """BLAKE2b (128-bit) hex digest of the arrays' dtypes, shapes and bytes."""
    digest = hashlib.blake2b(digest_size=16)
    for array in arrays:
        array = np.ascontiguousarray(array)
        digest.update(str((array.dtype.str, array.shape)).encode())
        digest.update(array.reshape(-1).view(np.uint8).data)  # a memoryview: no copy of the (large) arrays
    return digest.hexdigest()


def _data_key(
    config: TrainConfig, data: str | Path | Sequence[Episode], read_options: Mapping[str, Any] | None
) -> tuple[Any, ...] | None:
    """A key that changes whenever the data's files or the windowing change; None for in-memory data."""
    if not isinstance(data, str | os.PathLike):
        return None
    path = Path(data)
    if not path.exists():
        return None
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    stamps = tuple(
        (str(p.relative_to(path)) if p != path else p.name, p.stat().st_size, p.stat().st_mtime_ns)
        for p in files
        if not any(part.startswith(".") for part in p.relative_to(path).parts)  # readers' caches
    )
    return (
        str(path.resolve()),
        stamps,
        repr(sorted((read_options or {}).items())),
        config.source,
        config.tasks if config.source == "comad" else (),
        config.split_seed,
        config.stirring_reaching_only,
        config.window_config(),
        config.val_window_config(),
        config.augment.speeds,
    )
