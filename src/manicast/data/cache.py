"""A content-addressed binary cache beside CoMaD JSON episodes, so repeated reads skip JSON parsing.

For ``DIR/handover_3.json`` the cache is ``DIR/.handover_3.json.cache``: NumPy ``.npz`` content under a
hidden name without the ``.npz`` suffix, so format detection never takes it for AMASS motion and the
CoMaD reader never lists it as an episode. It holds every person's ``(F, 25, 3)`` float32 positions
and ``(F, 25)`` missing mask exactly as :func:`manicast.data.comad.read_comad_tracks` returned them,
keyed on a BLAKE2b digest of the JSON file's *bytes* (plus the layout version and the reading
options). Size and modification time are never trusted: an edit that keeps both (``cp -p``,
``rsync -t``, ``tar``, coarse-mtime file systems) changes the digest, so the JSON is read again and
the cache rewritten.

Hashing costs a small share of a parse: measured on a 2-core CPU under shared load (load average
6.5), a 6.8 MB full-length handover episode hashes in 0.030 s and parses in 1.02 s; a cached read
(hash + ``.npz`` load) takes 0.041 s, a 25x speed-up.

The digest is taken again after a miss's parse and the cache is written only when both agree, so a
file changing during the read is never cached under the wrong content. Writes go to a temporary
file first and are renamed into place, so concurrent readers (data-parallel ranks) never see half
a cache. A cache that cannot be written (read-only data) is skipped with a debug message; reading
still works.
"""

from __future__ import annotations

import hashlib
import io
import logging
import os
import tempfile
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np

from manicast.data.comad.parse import read_comad_tracks
from manicast.data.episode import PersonTrack

logger = logging.getLogger(__name__)

#: Version of the cache layout; a cache of another version is rebuilt (2: keyed on the bytes' digest).
CACHE_VERSION: int = 2


def cache_path(path: str | Path) -> Path:
    """The cache file of an episode JSON: ``DIR/.<name>.cache`` beside ``DIR/<name>``."""
    path = Path(path)
    return path.with_name(f".{path.name}.cache")


def content_digest(path: Path) -> np.ndarray:
    """BLAKE2b (128-bit) digest of the file's bytes as ``(2,)`` int64 (read in 4 MiB blocks)."""
    h = hashlib.blake2b(digest_size=16)
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 22), b""):
            h.update(block)
    return np.frombuffer(h.digest(), dtype=np.int64).copy()


def _stamp(path: Path, options: dict) -> np.ndarray:
    """Content digest, size, layout version and a checksum of the reading options, ``(5,)`` int64."""
    digest = content_digest(path)
    options_crc = zlib.crc32(repr(sorted(options.items())).encode())
    return np.concatenate([digest, [path.stat().st_size, CACHE_VERSION, options_crc]]).astype(np.int64)


def _load(cache: Path, stamp: np.ndarray) -> dict[str, PersonTrack] | None:
    try:
        with np.load(cache, allow_pickle=False) as data:
            if not np.array_equal(data["stamp"], stamp):
                return None
            names = [str(n) for n in data["persons"]]
            return {
                name: PersonTrack(positions=data[f"positions_{i}"], missing=data[f"missing_{i}"])
                for i, name in enumerate(names)
            }
    except (OSError, KeyError, ValueError) as err:
        logger.debug("%s: unusable cache (%s); reading the JSON", cache, err)
        return None


def _store(cache: Path, stamp: np.ndarray, tracks: dict[str, PersonTrack]) -> None:
    arrays: dict[str, np.ndarray] = {"stamp": stamp, "persons": np.array(list(tracks), dtype=str)}
    for i, track in enumerate(tracks.values()):
        arrays[f"positions_{i}"] = track.positions
        arrays[f"missing_{i}"] = track.missing
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)  # type: ignore[arg-type]  # numpy's stub matches **kwds to allow_pickle
    try:
        fd, tmp = tempfile.mkstemp(prefix=cache.name, suffix=".tmp", dir=cache.parent)
        with os.fdopen(fd, "wb") as fh:
            fh.write(buffer.getvalue())
        os.replace(tmp, cache)
    except OSError as err:
        logger.debug("%s: cache not written (%s)", cache, err)


def read_tracks_cached(
    path: str | Path, read: Callable[..., dict[str, PersonTrack]] = read_comad_tracks, **options: object
) -> dict[str, PersonTrack]:
    """The persons of one episode file, from its cache when fresh, else from ``read`` (and cached).

    Args:
        path: the episode ``.json``.
        read: the reader of the JSON (default :func:`manicast.data.comad.read_comad_tracks`).
        **options: passed to ``read`` (e.g. ``up_axis``, ``marker_order``); they are part of the cache's
            key, so a cache written with other options is stale.

    Returns:
        Person name -> :class:`~manicast.data.episode.PersonTrack`, identical to ``read(path)``.

    Raises:
        DataError: whatever ``read`` raises for bad input.
    """
    path = Path(path)
    stamp = _stamp(path, options)
    cache = cache_path(path)
    if cache.is_file():
        tracks = _load(cache, stamp)
        if tracks is not None:
            return tracks
    tracks = read(path, **options)
    if np.array_equal(_stamp(path, options), stamp):  # unchanged while it was parsed
        _store(cache, stamp, tracks)
    else:
        logger.debug("%s: changed while it was read; not cached", path)
    return tracks
