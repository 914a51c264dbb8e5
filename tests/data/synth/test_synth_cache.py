"""The binary cache beside CoMaD JSON episodes."""

from __future__ import annotations

import os

import numpy as np

from manicast.data.cache import cache_path, read_tracks_cached
from manicast.data.comad import read_comad_directory, read_comad_tracks, write_comad_episode
from manicast.data.io import detect_format
from manicast.data.synth.generate import generate_episode, participants


def _counting_reader():
    calls = []

    def read(path, **options):
        calls.append(path)
        return read_comad_tracks(path, **options)

    return read, calls


def test_cache_is_built_once_reused_and_invalidated(tmp_path):
    ep = generate_episode("handover", 0, participants(0), 0, quick=True)
    ep.episode.metadata["split"] = "train"
    path = write_comad_episode(ep.episode, tmp_path / "handover" / "train" / "handover_0.json", decimals=4)
    read, calls = _counting_reader()
    first = read_tracks_cached(path, read)
    assert cache_path(path).is_file() and len(calls) == 1
    again = read_tracks_cached(path, read)
    assert len(calls) == 1  # served from the cache
    for name, track in first.items():
        np.testing.assert_array_equal(again[name].positions, track.positions)
        np.testing.assert_array_equal(again[name].missing, track.missing)
    # The cache is invisible to format detection and to the directory reader.
    assert detect_format(tmp_path) == "comad"
    assert [e.name for e in read_comad_directory(tmp_path)] == ["handover_0"]
    # Rewriting the JSON (new content) makes the cache stale.
    other = generate_episode("handover", 1, participants(0), 0, quick=True).episode
    write_comad_episode(other, path, decimals=4)
    os.utime(path, ns=(1, 1))
    fresh = read_tracks_cached(path, read)
    assert len(calls) == 2
    name = next(iter(fresh))
    np.testing.assert_allclose(fresh[name].positions, other.persons[name].positions, atol=6e-5)


def test_unwritable_directory_still_reads(tmp_path):
    ep = generate_episode("table_setting", 0, participants(0), 0, quick=True).episode
    path = write_comad_episode(ep, tmp_path / "table_setting_0.json", decimals=4)
    os.chmod(tmp_path, 0o555)
    try:
        tracks = read_tracks_cached(path)
        assert set(tracks) == set(ep.persons)
        assert not cache_path(path).exists() or os.access(tmp_path, os.W_OK)
    finally:
        os.chmod(tmp_path, 0o755)


def test_directory_reads_use_the_cache_and_match_plain_reads(tmp_path):
    ep = generate_episode("handover", 0, participants(0), 0, quick=True).episode
    path = write_comad_episode(ep, tmp_path / "handover_0.json", decimals=4)
    plain = read_comad_directory(tmp_path, cache=False)
    assert not cache_path(path).exists()
    first = read_comad_directory(tmp_path)  # cache=True by default: builds the cache
    assert cache_path(path).exists()
    second = read_comad_directory(tmp_path)  # reads it back
    for a, b, c in zip(plain, first, second, strict=True):
        for name in a.persons:
            np.testing.assert_array_equal(a.persons[name].positions, b.persons[name].positions)
            np.testing.assert_array_equal(a.persons[name].positions, c.persons[name].positions)
            np.testing.assert_array_equal(a.persons[name].missing, c.persons[name].missing)


def test_cache_written_with_other_options_is_not_reused(tmp_path):
    ep = generate_episode("handover", 0, participants(0), 0, quick=True).episode
    path = write_comad_episode(ep, tmp_path / "handover_0.json", decimals=4)
    z_up = read_tracks_cached(path, up_axis="z")
    y_up = read_tracks_cached(path, up_axis="y")
    name = next(iter(z_up))
    expected = read_comad_tracks(path, up_axis="y")[name].positions
    np.testing.assert_array_equal(y_up[name].positions, expected)
    assert not np.array_equal(z_up[name].positions, y_up[name].positions)


def _edit_keeping_size_and_mtime(path, new_bytes):
    """Overwrite ``path`` with same-length bytes and restore its mtime (what cp -p / touch -r do)."""
    st = os.stat(path)
    assert len(new_bytes) == st.st_size
    path.write_bytes(new_bytes)
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    after = os.stat(path)
    assert (after.st_size, after.st_mtime_ns) == (st.st_size, st.st_mtime_ns)


def test_an_edit_that_keeps_size_and_mtime_is_never_served_stale(tmp_path):
    ep = generate_episode("handover", 0, participants(0), 0, quick=True).episode
    path = write_comad_episode(ep, tmp_path / "handover_0.json", decimals=4)
    read, calls = _counting_reader()
    first = read_tracks_cached(path, read)
    raw = path.read_bytes()
    # Change one digit of the first coordinate, keeping the length: same size, same mtime.
    i = raw.index(b"[[[") + 3
    while not raw[i : i + 1].isdigit():
        i += 1
    digit = raw[i : i + 1]
    edited = raw[:i] + (b"7" if digit != b"7" else b"3") + raw[i + 1 :]
    _edit_keeping_size_and_mtime(path, edited)
    fresh = read_tracks_cached(path, read)
    assert len(calls) == 2  # the digest changed: the JSON was parsed again
    expected = read_comad_tracks(path)
    for name, track in expected.items():
        np.testing.assert_array_equal(fresh[name].positions, track.positions)
    name = next(iter(first))
    assert not np.array_equal(fresh[name].positions, first[name].positions)


def test_cp_p_of_another_episode_is_not_served_from_the_old_cache(tmp_path):
    import shutil

    a = generate_episode("handover", 0, participants(0), 0, quick=True).episode
    b = generate_episode("handover", 1, participants(0), 0, quick=True).episode
    pa = write_comad_episode(a, tmp_path / "a" / "handover_0.json", decimals=4)
    pb = write_comad_episode(b, tmp_path / "b" / "handover_0.json", decimals=4)
    before = read_tracks_cached(pa)
    shutil.copy2(pb, pa)  # cp -p: content and mtime of b
    after = read_tracks_cached(pa)
    expected = read_comad_tracks(pb)
    for name, track in expected.items():
        np.testing.assert_array_equal(after[name].positions, track.positions)
    assert any(
        not np.array_equal(before[n].positions, after[n].positions) for n in before if n in after
    ) or set(before) != set(after)
