"""Where locomotion starts: the valley of the waist-speed distribution over real recordings' windows.

Usage::

    python benchmarks/regime_threshold.py DATA [DATA ...] [--stride 5] [--bin 0.05] [--json]

e.g. ``DATA`` = the two Bandai Namco Research Motion Dataset directories and
``../shared/data/cmu_mocap/asfamc``. Reads every source as it comes
(:func:`manicast.data.sources.read_sources`; the read time is printed, wall and CPU), cuts the
paper's windows (25 Hz, 10 in, 25 out) every ``--stride`` model frames, computes each window's waist
speed (:func:`manicast.data.regimes.window_waist_speed`), histograms it in ``--bin`` m/s bins from 0
to 2.5 m/s and prints the histogram, the in-place mode (the fullest bin below 0.3 m/s), the walking
mode (the fullest bin from 0.6 to 2.0 m/s) and the valley: the least populated bin between the two modes
(its upper edge is the threshold :data:`manicast.data.regimes.LOCOMOTION_MIN_SPEED_M_S` records).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from manicast.data.regimes import window_waist_speed
from manicast.data.sources import read_sources
from manicast.data.windows import WindowConfig, make_window_set


def modes_and_valley(counts: np.ndarray, lo: np.ndarray) -> tuple[int, int, int]:
    """Bin indices of the in-place mode (below 0.3 m/s), the walking mode (0.6-2.0 m/s: the last bin
    also holds every faster window, runs and dashes) and the least populated bin between them (the
    first of equals)."""
    still = int(np.argmax(np.where(lo < 0.3, counts, -1)))
    walk = int(np.argmax(np.where((lo >= 0.6) & (lo < 2.0), counts, -1)))
    valley = still + int(np.argmin(counts[still : walk + 1]))
    return still, walk, valley


def main() -> None:
    """Parse the arguments, read, histogram and print."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("data", nargs="+", help="data sources (files or directories)")
    parser.add_argument("--stride", type=int, default=5, help="model frames between windows (default 5)")
    parser.add_argument("--bin", type=float, default=0.05, help="histogram bin in m/s (default 0.05)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    wall, cpu = time.perf_counter(), time.process_time()
    per_source = {}
    speeds = []
    for source in args.data:
        t0, c0 = time.perf_counter(), time.process_time()
        episodes = read_sources([source])
        read_s = (time.perf_counter() - t0, time.process_time() - c0)
        windows = make_window_set(episodes, WindowConfig(stride=args.stride))
        speed = window_waist_speed(windows, episodes)
        speeds.append(speed)
        per_source[source] = {
            "files": len(episodes),
            "hours": round(sum(e.duration_s for e in episodes) / 3600, 3),
            "read_wall_s": round(read_s[0], 1),
            "read_cpu_s": round(read_s[1], 1),
            "windows": len(windows),
            "median_speed_m_s": round(float(np.median(speed)), 3),
        }
    speed = np.concatenate(speeds)
    edges = np.arange(0.0, 2.5 + args.bin / 2, args.bin)
    counts, _ = np.histogram(np.clip(speed, 0, edges[-1] - 1e-9), edges)
    lo = edges[:-1]
    still, walk, valley = modes_and_valley(counts, lo)
    out = {
        "sources": per_source,
        "windows": int(speed.size),
        "bin_m_s": args.bin,
        "histogram": {f"{a:.2f}-{a + args.bin:.2f}": int(c) for a, c in zip(lo, counts, strict=True)},
        "in_place_mode_m_s": [round(lo[still], 2), round(lo[still] + args.bin, 2)],
        "walking_mode_m_s": [round(lo[walk], 2), round(lo[walk] + args.bin, 2)],
        "valley_m_s": [round(lo[valley], 2), round(lo[valley] + args.bin, 2)],
        "share_locomotion_at_valley": round(float((speed >= lo[valley] + args.bin).mean()), 3),
        "total_wall_s": round(time.perf_counter() - wall, 1),
        "total_cpu_s": round(time.process_time() - cpu, 1),
    }
    if args.json:
        print(json.dumps(out, indent=1))
        return
    for source, row in per_source.items():
        print(source, row)
    for label, c in out["histogram"].items():
        print(f"{label:>10} {c:7d} {'#' * int(60 * c / max(counts.max(), 1))}")
    for key in (
        "windows",
        "in_place_mode_m_s",
        "walking_mode_m_s",
        "valley_m_s",
        "share_locomotion_at_valley",
    ):
        print(key, out[key])
    print("total wall s", out["total_wall_s"], "cpu s", out["total_cpu_s"])


if __name__ == "__main__":
    main()
