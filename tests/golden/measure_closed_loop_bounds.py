"""Measure the spread of the closed-loop statistics and write ``closed_loop_bounds.json`` beside this file.

Usage (from the repository root; about 20 CPU-minutes on an idle core)::

    python tests/golden/measure_closed_loop_bounds.py [--seeds 1,2,3] [--generic-seeds 0] [--out FILE]

Each run is the ``manicast eval plan`` of ``test_behaviour_unchanged.test_eval_plan_within_measured_bounds``
(the generated quick data, 16 particles, event segments, CUR/CVM/FUT) in a fresh process under
``OMP_NUM_THREADS=1``: MPPI seeds ``--seeds`` with the CPU's own kernels, and ``--generic-seeds``
with ``ATEN_CPU_CAPABILITY=default`` (torch's generic kernels: the closest this machine comes to
another CPU). A seed stands in for a CPU: a last-bit difference decorrelates a chaotic closed loop
as completely as another seed does. The test runs seed 0 with the CPU's own kernels, left out here:
each run of the test on this or another CPU is a check on a trajectory the bounds were not fitted to.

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


def measure(runs: list[tuple[int, bool]]) -> dict[str, dict[str, dict[str, list[float]]]]:
    """``task -> forecaster -> statistic -> [value per run]`` of runs ``(seed, generic kernels)``."""
    values: dict[str, dict[str, dict[str, list[float]]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "comad"
        generate_dataset(data, seed=0, quick=True)
        for seed, generic in runs:
            env = {**os.environ, "OMP_NUM_THREADS": "1"}
            if generic:
                env["ATEN_CPU_CAPABILITY"] = "default"
            for task in TASKS:
                out = Path(tmp) / f"{task}_{seed}_{int(generic)}"
                args = eval_plan_args(data, task, out, seed)
                subprocess.run(
                    [sys.executable, "-m", "manicast", *args], check=True, env=env, capture_output=True
                )
                for name, stats in recording_statistics(out / "recordings").items():
                    for key, value in stats.items():
                        values.setdefault(task, {}).setdefault(name, {}).setdefault(key, []).append(value)
                print(f"seed {seed}{' (generic kernels)' if generic else ''} {task}: done", flush=True)
    return values


Values = dict[str, dict[str, dict[str, list[float]]]]


def write(values: Values, runs: list[tuple[int, bool]], path: Path) -> None:
    """The bounds file: per statistic the measured values and their bounds."""
    out = {
        task: {
            name: {key: {"values": v, "bounds": list(bounds(v))} for key, v in sorted(stats.items())}
            for name, stats in sorted(by_name.items())
        }
        for task, by_name in values.items()
    }
    out["_measured"] = {
        "runs": [{"seed": s, "ATEN_CPU_CAPABILITY": "default" if g else None} for s, g in runs],
        "command": "python tests/golden/measure_closed_loop_bounds.py",
    }
    path.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n", encoding="utf-8")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1,2,3", help="MPPI seeds to measure (default 1,2,3)")
    parser.add_argument("--generic-seeds", default="0", help="seeds run with the generic kernels (default 0)")
    parser.add_argument("--out", type=Path, default=HERE / "closed_loop_bounds.json")
    args = parser.parse_args()
    runs = [(int(s), False) for s in args.seeds.split(",") if s]
    runs += [(int(s), True) for s in args.generic_seeds.split(",") if s]
    write(measure(runs), runs, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
