"""Measure the spread of the closed-loop statistics and write ``closed_loop_bounds.json`` beside this file.

Usage (from the repository root; about 20 CPU-minutes on an idle core)::

    python tests/golden/measure_closed_loop_bounds.py [--seeds 1,2,3,4] [--out FILE]

Each run is the ``manicast eval plan`` of ``test_behaviour_unchanged.test_eval_plan_within_measured_bounds``
(the generated quick data, 16 particles, event segments, CUR/CVM/FUT) with another MPPI seed, in a
fresh process under ``OMP_NUM_THREADS=1``. A seed stands in for a CPU: a last-bit difference
decorrelates a chaotic closed loop as completely as another seed does. The test itself runs seed 0,
which is left out of the measurement on purpose: every run of the test on another CPU, thread count
or kernel set is then a check on data the bounds were not fitted to.

Per task, forecaster and statistic (:func:`test_behaviour_unchanged.pooled_statistics`) the file
keeps the measured values and the bounds of :func:`test_behaviour_unchanged.bounds`.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from manicast.data.synth.generate import generate_dataset  # noqa: E402
from test_behaviour_unchanged import TASKS, bounds, eval_plan_args, recording_statistics  # noqa: E402


def measure(seeds: list[int]) -> dict[str, dict[str, dict[str, list[float]]]]:
    """``task -> forecaster -> statistic -> [value per seed]``."""
    values: dict[str, dict[str, dict[str, list[float]]]] = {}
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "comad"
        generate_dataset(data, seed=0, quick=True)
        for seed in seeds:
            for task in TASKS:
                out = Path(tmp) / f"{task}_{seed}"
                args = eval_plan_args(data, task, out, seed)
                subprocess.run(
                    [sys.executable, "-m", "manicast", *args], check=True, env=env, capture_output=True
                )
                for name, stats in recording_statistics(out / "recordings").items():
                    for key, value in stats.items():
                        values.setdefault(task, {}).setdefault(name, {}).setdefault(key, []).append(value)
                print(f"seed {seed} {task}: done", flush=True)
    return values


def write(values: dict[str, dict[str, dict[str, list[float]]]], seeds: list[int], path: Path) -> None:
    """The bounds file: per statistic the measured values and their bounds."""
    out = {
        task: {
            name: {key: {"values": v, "bounds": list(bounds(v))} for key, v in sorted(stats.items())}
            for name, stats in sorted(by_name.items())
        }
        for task, by_name in values.items()
    }
    out["_measured"] = {"seeds": seeds, "command": "python tests/golden/measure_closed_loop_bounds.py"}
    path.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n", encoding="utf-8")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1,2,3,4", help="MPPI seeds to measure (default 1,2,3,4)")
    parser.add_argument("--out", type=Path, default=HERE / "closed_loop_bounds.json")
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    write(measure(seeds), seeds, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
