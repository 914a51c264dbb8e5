"""One entry point that reads any supported motion file or directory into episodes.

Every command reads data through :func:`read_episodes`, so a new format is added here once. The
format is detected from the path (or forced with ``format=``):

============  =====================================================  ==============================
format        file                                                   directory
============  =====================================================  ==============================
``comad``     an episode ``.json``                                   ``<task>/<split>/*.json``,
                                                                     ``<split>/*.json`` or ``*.json``
``cmu``       an ``.amc`` trial (its ``.asf`` beside it)             any ``.amc`` below it
``bvh``       a ``.bvh``                                             any ``.bvh`` below it
``amass``     an ``.npz`` (needs ``smpl_skeleton=``)                 any ``.npz`` below it
``optitrack``                                                        ``*_pose_saved.csv`` segments
``c3d``       a ``.c3d`` (:mod:`manicast.data.c3d`)                  any ``.c3d`` below it
``motive``    a Motive export ``.csv`` (:mod:`manicast.data.motive_csv`)
============  =====================================================  ==============================

A directory that matches several formats, or none, raises :class:`DataError`. Readers of the
other formats are imported only when used.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from functools import partial
from pathlib import Path

from tqdm.auto import tqdm

from manicast.data.episode import Episode
from manicast.data.joint_maps import JointMapSpec, resolve_joint_map
from manicast.data.plausibility import PlausibilityLimits, using_limits
from manicast.errors import DataError

logger = logging.getLogger(__name__)

#: Supported formats and what they are.
FORMATS: dict[str, str] = {
    "comad": "CoMaD episode JSON (ManiCast release), 120 Hz",
    "cmu": "CMU Graphics Lab ASF/AMC",
    "bvh": "Biovision Hierarchy",
    "amass": "AMASS SMPL-family .npz with a SMPL skeleton",
    "optitrack": "OptiTrack per-segment CSV (*_pose_saved.csv)",
    "c3d": "C3D (Vicon, Qualisys, OptiTrack...) with a joint map",
    "motive": "OptiTrack Motive tracking-data CSV export with a joint map",
}

_FILE_SUFFIXES = {
    ".json": "comad",
    ".amc": "cmu",
    ".bvh": "bvh",
    ".npz": "amass",
    ".c3d": "c3d",
    ".csv": "motive",
}
_RECURSIVE_PATTERNS = (("cmu", "*.amc"), ("bvh", "*.bvh"), ("amass", "*.npz"), ("c3d", "*.c3d"))
_OPTITRACK_SUFFIX = "_pose_saved.csv"
#: Formats whose reader takes the source's up axis (the others have a fixed convention).
_UP_AXIS_FORMATS = ("comad", "bvh", "optitrack", "c3d", "motive")
#: Formats whose reader takes a joint map (``joint_map=``).
JOINT_MAP_FORMATS = ("bvh", "c3d", "motive")


def detect_format(path: str | Path) -> str:
    """The format of a motion file or directory (a key of :data:`FORMATS`).

    Raises:
        DataError: if the path does not exist, has no supported motion, or a directory holds
            several formats.
    """
    path = Path(path)
    if not path.exists():
        if path.is_symlink():
            raise DataError(path, "path", "is a dangling symbolic link or a symlink loop", os.readlink(path))
        raise DataError(path, "path", "does not exist", str(path))
    if path.is_file():
        return _detect_file(path)
    found = []
    children = list(path.iterdir())
    if any(c.name.endswith(_OPTITRACK_SUFFIX) for c in children):
        found.append("optitrack")
    from manicast.data.comad import find_comad_layout

    if find_comad_layout(path) is not None and not _bvh_side_files(path):
        found.append("comad")
    for name, pattern in _RECURSIVE_PATTERNS:
        if next(path.rglob(pattern), None) is not None:
            found.append(name)
    if len(found) > 1:
        raise DataError(path, "format", "the directory holds several formats; pass format=", found)
    if not found:
        raise DataError(
            path,
            "format",
            "no supported motion (CoMaD .json, CMU .amc, .bvh, AMASS .npz, *_pose_saved.csv, .c3d)",
            sorted(c.name for c in children)[:8],
        )
    return found[0]


def _bvh_side_files(directory: Path) -> bool:
    """Whether the ``.json`` files of a directory with ``.bvh`` files are their annotations.

    Each is either beside a ``.bvh`` of the same name or a small object of scalars (Bandai Namco
    ships ``{"content": i, "style": j}`` beside each BVH, some without their BVH); none is a motion
    episode, so the directory is a BVH directory.
    """
    jsons = [p for p in directory.glob("*.json") if p.is_file()]
    if not jsons or next(directory.glob("*.bvh"), None) is None:
        return False
    return all(p.with_suffix(".bvh").is_file() or _scalar_json(p) for p in jsons)


def _scalar_json(path: Path, limit_bytes: int = 65536) -> bool:
    """A small ``.json`` holding one object of numbers and strings (an annotation, not motion)."""
    import json

    try:
        if path.stat().st_size > limit_bytes:
            return False
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and all(isinstance(v, int | float | str) for v in data.values())


def _detect_file(path: Path) -> str:
    name = path.name.lower()
    if name.endswith(_OPTITRACK_SUFFIX):
        raise DataError(
            path,
            "format",
            "an OptiTrack recording is a directory of segment CSVs; pass the directory",
            path.name,
        )
    if path.suffix.lower() == ".asf":
        raise DataError(
            path, "format", "an ASF skeleton holds no motion; pass an .amc trial or its directory", path.name
        )
    fmt = _FILE_SUFFIXES.get(path.suffix.lower())
    if fmt is None:
        raise DataError(
            path, "format", f"unknown file type (expected one of {sorted(_FILE_SUFFIXES)})", path.suffix
        )
    if fmt == "comad":
        from manicast.data.comad import is_episode_file

        if not is_episode_file(path):
            raise DataError(
                path,
                "format",
                "a CoMaD annotation file, not an episode; pass the episode or directory",
                path.name,
            )
    return fmt


def read_episodes(
    path: str | Path,
    *,
    format: str | None = None,
    up_axis: str | None = None,
    smpl_skeleton: str | Path | None = None,
    progress: bool = False,
    cache: bool = True,
    plausibility: PlausibilityLimits | None = None,
    joint_map: JointMapSpec | Path = None,
    length_unit: str | float | None = None,
) -> list[Episode]:
    """Read every episode of a supported file or directory.

    Args:
        path: a file or directory (see the module table).
        format: force a format (a key of :data:`FORMATS`) instead of detecting it.
        up_axis: the source's up axis for CoMaD (default ``"z"``), BVH, OptiTrack, C3D and
            Motive CSV (default: found from the data); CMU and AMASS have a fixed convention and
            refuse it.
        smpl_skeleton: the SMPL skeleton file AMASS motion needs (refused by other formats).
        progress: show a progress bar when reading many files.
        cache: for CoMaD JSON, keep and use a binary cache beside each file (it is re-read whenever
            the JSON changes; a read-only directory simply gets no cache).
        plausibility: the limits every position must respect (default
            :data:`manicast.data.plausibility.DEFAULT_LIMITS`); see :mod:`manicast.data.plausibility`.
        joint_map: forecast joint -> file joint (or marker, or bone), as a map or a JSON map file
            (:mod:`manicast.data.joint_maps`). BVH: default the detected naming convention
            (:mod:`manicast.data.bvh_conventions`); C3D and Motive CSV: also a preset name, default
            the first preset that fits.
        length_unit: BVH only: the file unit (``"cm"``, ``"m"``, ``"inch"``, ``"cmu"``, ``"mm"`` or
            metres per unit; default: detected from the arm's length).

    Returns:
        Episodes in the canonical frame (metres, z up), in each reader's deterministic order.

    Raises:
        DataError: for an unknown or ambiguous format, a missing skeleton, or bad data (including
            non-finite or implausible positions, naming file, person, frame, joint and value).
        ValueError: for an option that does not apply to the format.
    """
    path = Path(path)
    fmt = detect_format(path) if format is None else format
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {sorted(FORMATS)} (got {fmt!r})")
    if not path.exists():
        raise DataError(path, "path", "does not exist", str(path))
    if up_axis is not None and fmt not in _UP_AXIS_FORMATS:
        raise ValueError(f"up_axis applies to {_UP_AXIS_FORMATS} only, not to {fmt!r} (got {up_axis!r})")
    if smpl_skeleton is not None and fmt != "amass":
        raise ValueError(f"smpl_skeleton applies to AMASS only, not to {fmt!r}")
    if length_unit is not None and fmt != "bvh":
        raise ValueError(f"length_unit applies to BVH only, not to {fmt!r}")
    skeleton = None if smpl_skeleton is None else Path(smpl_skeleton)
    if joint_map is not None and fmt not in JOINT_MAP_FORMATS:
        raise ValueError(f"joint_map applies to {JOINT_MAP_FORMATS} only, not to {fmt!r}")
    mapping = resolve_joint_map(joint_map)
    if fmt == "bvh" and isinstance(mapping, str):
        raise ValueError(
            f"joint map preset {mapping!r} names markers (C3D, Motive CSV); a BVH file takes a map or a "
            "JSON map file (its naming convention is otherwise detected)"
        )
    reader: Callable[..., list[Episode]] = _READERS[fmt]
    if fmt == "bvh":
        reader = partial(reader, joint_map=mapping, length_unit=length_unit)
    elif fmt in JOINT_MAP_FORMATS:
        reader = partial(reader, joint_map=mapping)
    with using_limits(plausibility):
        episodes = reader(path, up_axis, skeleton, progress, cache)
    logger.debug("read %d %s episode(s) from %s", len(episodes), fmt, path)
    return episodes


def _read_comad(
    path: Path, up_axis: str | None, _skeleton: Path | None, progress: bool, cache: bool
) -> list[Episode]:
    from manicast.data.comad import read_comad_directory, read_comad_episode

    axis = up_axis or "z"
    if path.is_dir():
        return read_comad_directory(path, up_axis=axis, progress=progress, cache=cache)
    return [read_comad_episode(path, up_axis=axis, cache=cache)]


def _read_cmu(
    path: Path, _up_axis: str | None, _skeleton: Path | None, progress: bool, _cache: bool
) -> list[Episode]:
    from manicast.data.cmu import asf_for_trial, read_cmu_directory, read_cmu_trial

    if path.is_dir():
        return read_cmu_directory(path, progress=progress)
    return [read_cmu_trial(asf_for_trial(path), path)]


def _read_bvh(
    path: Path,
    up_axis: str | None,
    _skeleton: Path | None,
    progress: bool,
    _cache: bool,
    joint_map: dict[str, str] | None,
    length_unit: str | float | None,
) -> list[Episode]:
    from manicast.data.bvh import read_bvh

    files = sorted(path.rglob("*.bvh")) if path.is_dir() else [path]
    return [
        read_bvh(f, up_axis=up_axis, joint_map=joint_map, length_unit=length_unit)
        for f in tqdm(files, desc="BVH files", unit="file", disable=not progress)
    ]


def _read_amass(
    path: Path, _up_axis: str | None, skeleton: Path | None, progress: bool, _cache: bool
) -> list[Episode]:
    from manicast.data.amass import read_amass_directory, read_amass_npz

    if skeleton is None:
        raise DataError(
            path, "smpl_skeleton", "AMASS motion needs a SMPL skeleton file (--smpl-skeleton)", None
        )
    if path.is_dir():
        return read_amass_directory(path, skeleton, progress=progress)
    return [read_amass_npz(path, skeleton)]


def _read_optitrack(
    path: Path, up_axis: str | None, _skeleton: Path | None, _progress: bool, _cache: bool
) -> list[Episode]:
    from manicast.data.optitrack import read_optitrack_segments

    if not path.is_dir():
        raise DataError(path, "format", "an OptiTrack recording is a directory of segment CSVs", path.name)
    return [read_optitrack_segments(path, up_axis=up_axis)]


def _read_c3d(
    path: Path,
    up_axis: str | None,
    _skeleton: Path | None,
    progress: bool,
    _cache: bool,
    joint_map: JointMapSpec,
) -> list[Episode]:
    from manicast.data.c3d import read_c3d

    files = sorted(path.rglob("*.c3d")) if path.is_dir() else [path]
    disable = not progress
    return [
        read_c3d(f, joint_map=joint_map, up_axis=up_axis)
        for f in tqdm(files, desc="C3D files", unit="file", disable=disable)
    ]


def _read_motive(
    path: Path,
    up_axis: str | None,
    _skeleton: Path | None,
    _progress: bool,
    _cache: bool,
    joint_map: JointMapSpec,
) -> list[Episode]:
    from manicast.data.motive_csv import read_motive_csv

    if not path.is_file():
        raise DataError(path, "format", "a Motive export is one .csv file; pass the file", path.name)
    return [read_motive_csv(path, joint_map=joint_map, up_axis=up_axis)]


_READERS: dict[str, Callable[..., list[Episode]]] = {
    "comad": _read_comad,
    "cmu": _read_cmu,
    "bvh": _read_bvh,
    "amass": _read_amass,
    "optitrack": _read_optitrack,
    "c3d": _read_c3d,
    "motive": _read_motive,
}
