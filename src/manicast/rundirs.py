"""Where commands write: one policy for run directories and generated datasets.

Nothing a command did not write is ever deleted or overwritten. Two kinds of output follow from it:

* **Runs** (``eval forecast``, ``eval plan``, ``train``, ``reproduce``): :func:`new_run_dir`. An
  explicit ``--out`` must be a new or empty directory; without one a run goes to
  ``runs/<command>/<UTC timestamp>/`` (``-1``, ``-2``, ... appended when that exists). A run is never
  written into a directory that holds files: no run overwrites another.
* **Generated data** (``data generate``, ``data generate-corpus``): :func:`write_generated`. The
  generator writes into a hidden staging directory inside ``OUT``, then moves the files into place
  and records them, with a BLAKE2b digest each, in ``OUT/.manicast-manifest`` (hidden and without a
  ``.json`` suffix, so no reader takes it for an episode). A re-run into the same directory replaces
  only files that the manifest lists *and* that still hold what was written (a file the user edited
  since is theirs), and removes the listed files the new run does not write (no stale episodes).
  Every other file is foreign: a directory holding foreign files is refused unless ``force=True``,
  and even then a foreign file is never deleted or overwritten (a run that would have to write one
  is refused before anything is moved).

:func:`check_out_path` validates an output path up front (not a file, no file on its way, not a
symlink loop, writable), so a bad ``--out`` fails before any work.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import logging
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from manicast.errors import DataError

logger = logging.getLogger(__name__)

#: The manifest of a generated directory: ``{"generator": str, "files": {relative path: digest}}``.
MANIFEST_NAME: str = ".manicast-manifest"
#: Prefix of the staging directory a generator writes into before its files are moved into place.
STAGING_PREFIX: str = ".manicast-staging-"
#: Layout version of the manifest.
MANIFEST_VERSION: int = 1

T = TypeVar("T")


def file_digest(path: str | Path) -> str:
    """BLAKE2b (128-bit) hex digest of a file's bytes, read in 1 MiB blocks."""
    h = hashlib.blake2b(digest_size=16)
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def check_out_path(out: str | Path, option: str = "--out") -> Path:
    """Check that ``out`` can be an output directory, before any work is done.

    Args:
        out: the directory (it may not exist yet).
        option: the option's name, for messages.

    Returns:
        ``out`` as a :class:`~pathlib.Path`.

    Raises:
        DataError: ``out`` is a file (or something other than a directory), a component of its path
            is a file, it is a symlink loop, or the nearest existing directory is not writable.
    """
    out = Path(out)
    if str(out) == "":
        raise DataError(None, option, "needs a directory path", str(out))
    try:
        if out.is_symlink() and not out.exists():
            try:
                out.resolve(strict=True)  # a loop raises RuntimeError/OSError(ELOOP) here
            except FileNotFoundError:
                raise DataError(out, option, "is a dangling symbolic link", os.readlink(out)) from None
        if out.exists() and not out.is_dir():
            raise DataError(out, option, "is a file, not a directory", str(out))
        probe = out
        while not probe.exists():
            if probe.is_symlink():
                raise DataError(probe, option, "is a dangling symbolic link on the output path", str(out))
            if probe.parent == probe:
                break
            probe = probe.parent
        if probe.exists() and not probe.is_dir():
            raise DataError(probe, option, "a file stands where a directory of the output path is", str(out))
    except RuntimeError as err:  # pathlib's symlink loop on older Pythons
        raise DataError(out, option, f"cannot be resolved ({err})", str(out)) from None
    except OSError as err:
        raise DataError(out, option, f"cannot be used ({err.strerror or err})", str(out)) from None
    if probe.exists() and not os.access(probe, os.W_OK | os.X_OK):
        raise DataError(probe, option, "the directory is not writable", str(out))
    return out


def new_run_dir(out: str | Path | None, command: str, runs_root: str | Path = "runs") -> Path:
    """Create the directory of a new run; never one that holds files.

    Args:
        out: an explicit directory (must not exist or be empty), or None for
            ``runs_root/<command>/<UTC timestamp>/`` with ``-1``, ``-2``, ... appended when taken.
        command: the command's name for the default location, e.g. ``"eval_forecast"``.
        runs_root: root of the default location.

    Returns:
        The created, empty directory.

    Raises:
        DataError: ``out`` holds files already (no run overwrites another) or cannot be a directory
            (see :func:`check_out_path`).
    """
    if out is None:
        stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%d-%H%M%S")
        root = check_out_path(Path(runs_root) / command, "runs directory")
        k = 0
        while True:
            candidate = root / (stamp if k == 0 else f"{stamp}-{k}")
            try:
                candidate.mkdir(parents=True, exist_ok=False)
                return candidate
            except FileExistsError:
                k += 1
    path = check_run_dir(out)
    path.mkdir(parents=True, exist_ok=True)
    return path


def check_run_dir(out: str | Path, option: str = "--out") -> Path:
    """Check, without creating it, that ``out`` can take a new run (see :func:`new_run_dir`).

    Raises:
        DataError: ``out`` holds files already, or cannot be a directory (:func:`check_out_path`).
    """
    path = check_out_path(out, option)
    if path.is_dir() and any(path.iterdir()):
        names = sorted(p.name for p in path.iterdir())
        raise DataError(
            path, option, "the directory already holds files; a run never overwrites another", names[:5]
        )
    return path


def _relative_files(root: Path) -> set[str]:
    """Every file under ``root`` (not following directory symlinks), as POSIX relative paths."""
    found: set[str] = set()
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        base = Path(dirpath)
        for d in list(dirnames):
            if (base / d).is_symlink():  # a link to a directory is a file-like entry: never entered
                filenames.append(d)
                dirnames.remove(d)
        for name in filenames:
            found.add((base / name).relative_to(root).as_posix())
    return found


def read_manifest(out: str | Path) -> tuple[str | None, dict[str, str]]:
    """Who generated ``out`` and the files it recorded (relative path -> digest); ``(None, {})`` if none.

    Raises:
        DataError: the manifest exists but is not one this module wrote.
    """
    path = Path(out) / MANIFEST_NAME
    if not path.is_file():
        return None, {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        files, generator = data["files"], data["generator"]
        if not isinstance(files, dict) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in files.items()
        ):
            raise TypeError("files must map paths to digests")
        if not isinstance(generator, str):
            raise TypeError("generator must be a string")
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise DataError(path, "files", f"not a manicast manifest ({err})", None) from None
    return generator, dict(files)


def _cache_name(rel: str) -> str:
    """The relative path of the binary cache beside a relative episode path."""
    p = Path(rel)
    return (p.parent / f".{p.name}.cache").as_posix()


def _classify(out: Path, manifest: dict[str, str]) -> tuple[set[str], set[str]]:
    """Split the files under ``out`` into (ours, foreign); derived caches and staging are neither."""
    existing = {
        rel
        for rel in _relative_files(out)
        if rel != MANIFEST_NAME and not rel.split("/", 1)[0].startswith(STAGING_PREFIX)
    }
    ours = set()
    for rel in existing & set(manifest):
        path = out / rel
        if not path.is_symlink() and path.is_file() and file_digest(path) == manifest[rel]:
            ours.add(rel)
    derived = {_cache_name(rel) for rel in ours} & existing
    return ours, existing - ours - derived


def _describe(names: set[str]) -> list[str]:
    listed = sorted(names)
    return listed[:5] + ([f"... {len(listed) - 5} more"] if len(listed) > 5 else [])


def write_generated(out: str | Path, generator: str, write: Callable[[Path], T], *, force: bool = False) -> T:
    """Run ``write(staging_dir)`` and move what it wrote into ``out`` without losing anything.

    Args:
        out: the output directory (created when absent).
        generator: who writes (kept in the manifest), e.g. ``"manicast.data.synth"``.
        write: writes the whole output under the directory it is given; its return value is returned.
        force: accept a directory that holds foreign files (they stay untouched).

    Returns:
        Whatever ``write`` returned.

    Raises:
        DataError: ``out`` holds foreign files and ``force`` is False; the new output would overwrite
            a foreign file (even with ``force``); ``out`` cannot be a directory.
    """
    out = check_out_path(out)
    out.mkdir(parents=True, exist_ok=True)
    previous, manifest = read_manifest(out)
    if previous is not None and previous != generator:
        manifest = {}  # another generator's output is not ours to replace
    ours, foreign = _classify(out, manifest)
    if foreign and not force:
        _refuse_foreign(out, previous, generator, manifest, foreign)
    for leftover in out.glob(f"{STAGING_PREFIX}*"):  # a staging directory of an interrupted run
        if leftover.is_dir() and not leftover.is_symlink():
            shutil.rmtree(leftover, ignore_errors=True)
    staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=out))
    try:
        result = write(staging)
        new = _relative_files(staging)
        blocked = _blocked(out, new, foreign)
        if blocked:
            raise DataError(
                out,
                "--out",
                "the new files would overwrite files this generator did not write; "
                "nothing was changed (move them away or choose another directory)",
                _describe(blocked),
            )
        stale = ours - new
        _install(out, staging, new, stale, generator)
        logger.info(
            "%s: wrote %d files (%d replaced, %d stale removed, %d foreign kept)",
            out,
            len(new),
            len(ours & new),
            len(stale),
            len(foreign),
        )
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return result


def _refuse_foreign(
    out: Path, previous: str | None, generator: str, manifest: dict[str, str], foreign: set[str]
) -> None:
    """Raise the refusal of a directory that holds files this generator did not write."""
    if previous is not None and previous != generator:
        why = f"holds the output of another generator ({previous})"
    elif manifest:
        why = "holds files this generator did not write (or that changed since it wrote them)"
    else:
        why = "holds files that were not generated here"
    raise DataError(
        out,
        "--out",
        f"{why}; choose an empty directory, or pass --force to keep them beside it",
        _describe(foreign),
    )


def _blocked(out: Path, new: set[str], foreign: set[str]) -> set[str]:
    """New files that would overwrite a foreign file, or need a directory where a foreign file stands."""
    blocked = {rel for rel in new if rel in foreign}
    for rel in new:  # a foreign file standing where a directory of a new file must go
        parts = rel.split("/")
        for k in range(1, len(parts)):
            prefix = "/".join(parts[:k])
            if prefix in foreign:
                blocked.add(prefix)
        target = out / rel
        if target.is_dir() and not target.is_symlink():
            blocked.add(rel)
    return blocked


def _install(out: Path, staging: Path, new: set[str], stale: set[str], generator: str) -> None:
    """Remove the ``stale`` files, move the ``new`` ones from ``staging`` into ``out``, write the manifest."""
    for rel in sorted(stale):
        (out / rel).unlink()
        (out / _cache_name(rel)).unlink(missing_ok=True)
        _remove_empty_parents(out, rel)
    digests = {}
    for rel in sorted(new):
        target = out / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        (out / _cache_name(rel)).unlink(missing_ok=True)
        os.replace(staging / rel, target)
        digests[rel] = file_digest(target)
    text = json.dumps({"version": MANIFEST_VERSION, "generator": generator, "files": digests}, indent=1)
    tmp = out / f"{MANIFEST_NAME}.tmp"
    tmp.write_text(text + "\n", encoding="utf-8")
    os.replace(tmp, out / MANIFEST_NAME)


def _remove_empty_parents(out: Path, rel: str) -> None:
    """Remove the directories of ``rel`` that a stale removal left empty (never ``out`` itself)."""
    parent = (out / rel).parent
    while parent != out and parent.is_dir() and not any(parent.iterdir()):
        parent.rmdir()
        parent = parent.parent
