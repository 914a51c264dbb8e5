"""Several data sources read as one corpus, with deterministic train/val/test splits.

Every command that reads data takes several ``--data`` sources; :func:`read_sources` reads each
(format detected per source, :func:`manicast.data.io.read_episodes`) and records which source each
episode came from (``metadata["data_source"]``).

**Splits of split-less real corpora.** Episodes that carry a split (CoMaD-format data) keep it. The
others get one from their *recording group* (:func:`recording_group`): the file name without a
trailing take number, so every take of one content and style lands in the same split (Bandai Namco
names files ``dataset-N_<content>_<style>_<take>``; its JSON side files hold only ``{"content": i,
"style": j}``, no actor, so a split by actor is not possible there; CMU trials ``SS_TT`` keep their
whole name, the remainder being digits only). The group's SHA-256 picks the split: the first 8 bytes
as a fraction ``u`` in [0, 1), ``train`` below 0.8, ``val`` below 0.9, ``test`` above (the paper's
8:1:1). A file's split depends on its name only: adding or removing sources moves no other file.
Held-out *people* are the caller's to choose: evaluate on a source no model trained on.
"""

from __future__ import annotations

import hashlib
import logging
import re
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from manicast.data.episode import Episode

logger = logging.getLogger(__name__)

#: Split fractions of :func:`assign_splits` (train, val, test).
SPLIT_FRACTIONS: tuple[float, float, float] = (0.8, 0.1, 0.1)

_TAKE = re.compile(r"^(?P<group>.*[A-Za-z].*?)_\d+$")


def recording_group(name: str) -> str:
    """The group of takes a recording belongs to: its name without a trailing ``_<digits>`` take.

    The take number is dropped only when what is left holds a letter (``dataset-1_bow_active_001``
    -> ``dataset-1_bow_active``; CMU ``01_05`` stays ``01_05``).
    """
    match = _TAKE.match(name)
    return match.group("group") if match else name


def split_of(group: str, fractions: tuple[float, float, float] = SPLIT_FRACTIONS) -> str:
    """``"train"``, ``"val"`` or ``"test"`` of a recording group, from its SHA-256 (see the module)."""
    u = int.from_bytes(hashlib.sha256(group.encode("utf-8")).digest()[:8], "big") / 2.0**64
    return "train" if u < fractions[0] else "val" if u < fractions[0] + fractions[1] else "test"


def assign_splits(episodes: Sequence[Episode]) -> list[Episode]:
    """The episodes, each without a ``metadata["split"]`` given one by :func:`split_of` its group."""
    out = []
    for ep in episodes:
        if ep.metadata.get("split") is not None:
            out.append(ep)
            continue
        group = recording_group(ep.name)
        meta = {**ep.metadata, "split": split_of(group), "split_group": group, "split_rule": "group-sha256"}
        out.append(replace(ep, metadata=meta))
    return out


def read_sources(
    sources: Sequence[str | Path], *, splits: bool = False, progress: bool = False, **options: Any
) -> list[Episode]:
    """Read several data sources into one list of episodes, in the order given.

    Args:
        sources: files or directories, each in any format :func:`manicast.data.io.read_episodes`
            reads (detected per source).
        splits: give split-less episodes a split (:func:`assign_splits`), for training.
        progress: progress bars while reading.
        **options: keyword options of :func:`~manicast.data.io.read_episodes` (``joint_map``,
            ``length_unit``, ``up_axis``, ...), applied to every source they fit: BVH-only options
            are passed to BVH sources only.

    Returns:
        The episodes; ``metadata["data_source"]`` names each one's source.

    Raises:
        ValueError: for no sources or one given twice.
        DataError: from the readers, naming the file.
    """
    from manicast.data.io import JOINT_MAP_FORMATS, detect_format, read_episodes

    paths = [Path(s) for s in sources]
    if not paths:
        raise ValueError("read_sources: no data source given")
    resolved = [p.resolve() for p in paths]
    if len(set(resolved)) != len(resolved):
        dup = next(p for p, r in zip(paths, resolved, strict=True) if resolved.count(r) > 1)
        raise ValueError(f"data source {str(dup)!r} is given twice")
    applies = {"joint_map": JOINT_MAP_FORMATS, "length_unit": ("bvh",)}
    episodes: list[Episode] = []
    for path in paths:
        fmt = detect_format(path)
        opts = {k: v for k, v in options.items() if fmt in applies.get(k, (fmt,))}
        read = read_episodes(path, format=fmt, progress=progress, **opts)
        logger.info("%s: %d %s episode(s)", path, len(read), fmt)
        episodes += [replace(ep, metadata={**ep.metadata, "data_source": str(path)}) for ep in read]
    return assign_splits(episodes) if splits else episodes


def split_counts(episodes: Sequence[Episode]) -> dict[str, dict[str, int]]:
    """Source -> split -> episodes (what a run records about its data)."""
    out: dict[str, dict[str, int]] = {}
    for ep in episodes:
        source = str(ep.metadata.get("data_source", ep.source or "?"))
        split = str(ep.metadata.get("split", "none"))
        out.setdefault(source, {}).setdefault(split, 0)
        out[source][split] += 1
    return out
