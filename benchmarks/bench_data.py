"""Benchmark: read and window a 60 s two-person 120 Hz CoMaD episode.

Usage::

    python benchmarks/bench_data.py [--json] [--repeats 5] [--seconds 60]

Generates a random-walk episode (25 markers, 0.05 % missing), writes it with the CoMaD writer, then
times, in this one process (median of ``--repeats`` runs, variants interleaved):

* ``baseline read``: plain ``json.load`` + ``numpy.asarray`` (what the release does, no checks);
* ``manicast read``: :func:`read_comad_episode` (full validation, missing mask), with orjson when
  installed and with the standard library parser;
* ``baseline windows``: the release's loop (resample, slice every start, skip missing, subtract the
  waist) on the baseline arrays;
* ``manicast windows``: :func:`make_windows` with the paper's protocol.

Ratios are manicast time / baseline time (below 1 is faster).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from manicast.data.comad import parse as comad_parse
from manicast.data.comad import read_comad_episode, write_comad_episode
from manicast.data.episode import Episode, PersonTrack
from manicast.data.windows import WindowConfig, make_windows
from manicast.skeleton import COMAD_MARKER_INDEX, COMAD_MARKERS, FORECAST_JOINTS, WAIST_JOINT


def make_episode(seconds: float, seed: int = 0) -> Episode:
    """Two people, random-walk markers around a standing pose, 0.05 % of markers missing."""
    rng = np.random.default_rng(seed)
    frames = int(round(seconds * 120))
    persons = {}
    for i, name in enumerate(("Kushal", "Prithwish")):
        walk = rng.normal(0, 0.002, (frames, 25, 3)).cumsum(axis=0)
        positions = (walk + rng.normal([i, 0.0, 1.2], 0.3, (1, 25, 3))).astype(np.float32)
        missing = rng.random((frames, 25)) < 0.0005
        positions[missing] = 0.0
        persons[name] = PersonTrack(positions, missing)
    return Episode(persons, COMAD_MARKERS, 120.0, name="bench_0")


def baseline_read(path: Path) -> dict[str, np.ndarray]:
    """The release's reading: json.load and numpy.asarray, nothing checked."""
    with open(path) as f:
        data = json.load(f)
    return {name: np.asarray(frames, dtype=np.float32) for name, frames in data.items()}


def baseline_windows(arrays: dict[str, np.ndarray], history: int = 10, horizon: int = 25) -> int:
    """The release's loop: resample to 25 Hz, slice every start, skip missing, centre on the waist."""
    joints = [COMAD_MARKER_INDEX[j] for j in FORECAST_JOINTS]
    waist = COMAD_MARKER_INDEX[WAIST_JOINT]
    length = history + horizon
    windows = []
    for tensor in arrays.values():
        frames = tensor.shape[0]
        select = np.round(np.linspace(0, frames - 1, int(round(frames / 120 * 25)))).astype(int)
        skipped = tensor[select]
        for start in range(skipped.shape[0] - length + 1):
            window = skipped[start : start + length][:, joints + [waist]]
            if (window == 0).all(axis=-1).any():
                continue
            windows.append(window[:, :-1] - window[history - 1 : history, -1:])
    return len(windows)


def interleaved_times(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Median seconds of each function, run round-robin so that all see the same machine load."""
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {name: statistics.median(ts) for name, ts in times.items()}


def with_stdlib_json(fn: Callable[[], object]) -> Callable[[], object]:
    """Run ``fn`` with the CoMaD reader's orjson accelerator switched off."""

    def run() -> object:
        saved, comad_parse._orjson = comad_parse._orjson, None
        try:
            return fn()
        finally:
            comad_parse._orjson = saved

    return run


def run(seconds: float, repeats: int) -> dict:
    episode = make_episode(seconds)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench_0.json"
        start = time.perf_counter()
        write_comad_episode(episode, path)
        write_s = time.perf_counter() - start
        size_mb = path.stat().st_size / 1e6

        def read() -> Episode:
            return read_comad_episode(path, find_annotations=False)

        results = interleaved_times(
            {
                "baseline_read_s": lambda: baseline_read(path),
                "manicast_read_s": read,
                "manicast_read_stdlib_json_s": with_stdlib_json(read),
            },
            repeats,
        )
        arrays = baseline_read(path)
        loaded = read()
    config = WindowConfig()
    results |= interleaved_times(
        {
            "baseline_windows_s": lambda: baseline_windows(arrays),
            "manicast_windows_s": lambda: make_windows(loaded, config),
        },
        repeats,
    )
    n_windows = len(make_windows(loaded, config))
    n_baseline = baseline_windows(arrays)
    return {
        "episode": {
            "seconds": seconds,
            "persons": 2,
            "markers": 25,
            "rate_hz": 120.0,
            "file_mb": round(size_mb, 2),
        },
        "repeats": repeats,
        "orjson": comad_parse._orjson is not None,
        "write_s": write_s,
        **results,
        "read_ratio": results["manicast_read_s"] / results["baseline_read_s"],
        "read_stdlib_json_ratio": results["manicast_read_stdlib_json_s"] / results["baseline_read_s"],
        "windows_ratio": results["manicast_windows_s"] / results["baseline_windows_s"],
        "windows": n_windows,
        "baseline_windows": n_baseline,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=60.0)
    args = parser.parse_args(argv)
    out = run(args.seconds, args.repeats)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    ep = out["episode"]
    print(f"CoMaD episode: {ep['seconds']:g} s, 2 persons, 25 markers, 120 Hz, {ep['file_mb']} MB")
    print(
        f"orjson installed: {out['orjson']}; median of {out['repeats']} runs; "
        f"write took {out['write_s']:.3f} s"
    )
    rows = [
        ("read", "baseline json.load + asarray", out["baseline_read_s"], None),
        ("read", "manicast read_comad_episode", out["manicast_read_s"], out["read_ratio"]),
        ("read", "manicast, stdlib json", out["manicast_read_stdlib_json_s"], out["read_stdlib_json_ratio"]),
        ("window", "baseline release loop", out["baseline_windows_s"], None),
        ("window", "manicast make_windows", out["manicast_windows_s"], out["windows_ratio"]),
    ]
    for stage, what, seconds, ratio in rows:
        shown = "" if ratio is None else f"  ratio {ratio:.2f}"
        print(f"  {stage:<7}{what:<32}{seconds * 1e3:9.1f} ms{shown}")
    print(f"  windows: manicast {out['windows']}, baseline {out['baseline_windows']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
