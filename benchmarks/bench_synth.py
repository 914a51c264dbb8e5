"""Benchmark: generating the embedded data, and reading it back through the binary cache.

Usage::

    python benchmarks/bench_synth.py [--json] [--hours 1.0] [--repeats 3] [--skip-dataset]

Times, in this one process:

* ``dataset``: :func:`generate_dataset` at CoMaD's scale (61 episodes, generation and JSON writing),
  reported with the motion it produced per wall second (real-time factor);
* ``corpus``: :func:`generate_corpus` of ``--hours`` hours (the issue's budget is 2 minutes per hour);
* ``read``: one written episode read by :func:`read_comad_tracks` (the baseline: JSON parsing and
  validation) against :func:`read_tracks_cached` with a warm cache (median of ``--repeats``).
  The ratio is cached time / JSON time (below 1 is faster).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

from manicast.data.cache import read_tracks_cached
from manicast.data.comad import read_comad_tracks
from manicast.data.synth.generate import generate_corpus, generate_dataset


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--hours", type=float, default=1.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-dataset", action="store_true", help="time the corpus and the cache only")
    args = parser.parse_args()
    results: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        if not args.skip_dataset:
            t0 = time.perf_counter()
            summary = generate_dataset(root / "comad", seed=0)
            wall = time.perf_counter() - t0
            motion_s = sum(st["duration_mean_s"] * st["episodes"] for st in summary["tasks"].values())
            results.update(
                dataset_s=wall,
                dataset_generate_s=summary["generate_s"],
                dataset_write_s=summary["write_s"],
                dataset_realtime_factor=motion_s / wall,
            )
            episode = root / "comad" / "handover" / "train" / "handover_0.json"
        else:
            generate_dataset(root / "comad", seed=0, quick=True)
            episode = next((root / "comad" / "handover" / "train").glob("*.json"))
        t0 = time.perf_counter()
        generate_corpus(root / "corpus", hours=args.hours, seed=0)
        results.update(corpus_s=time.perf_counter() - t0, corpus_hours=args.hours)
        read_tracks_cached(episode)  # warm the cache
        json_s = _median_time(lambda: read_comad_tracks(episode), args.repeats)
        cached_s = _median_time(lambda: read_tracks_cached(episode), args.repeats)
        results.update(read_json_s=json_s, read_cached_s=cached_s, read_cached_over_json=cached_s / json_s)
    if args.json:
        print(json.dumps(results, indent=2))
        return
    if "dataset_s" in results:
        print(
            f"dataset (61 episodes): {results['dataset_s']:.1f} s "
            f"(generate {results['dataset_generate_s']:.1f} s, write {results['dataset_write_s']:.1f} s), "
            f"{results['dataset_realtime_factor']:.0f}x real time"
        )
    print(f"corpus ({args.hours:g} h): {results['corpus_s']:.1f} s")
    print(
        f"read one episode: JSON {results['read_json_s']:.3f} s, cached {results['read_cached_s']:.4f} s, "
        f"ratio {results['read_cached_over_json']:.3f}"
    )


if __name__ == "__main__":
    main()
