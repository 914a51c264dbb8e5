"""Benchmark: one full MPC step vs pytorch_kinematics FK and a pytorch_mppi step, one process.

Usage::

    python benchmarks/bench_mpc.py [--json] [--particles 500] [--horizon 30] [--steps 40]
        [--warmup 10] [--no-human] [--no-baselines] [--converge-seconds 4] [--threads N]

The same as ``manicast bench mpc`` (see :mod:`manicast.planner.bench` for what is timed): the
three step timings are interleaved call by call, so load from other processes hits all alike;
ratios are our median over the baseline's median (below 1: ours is faster).
"""

from __future__ import annotations

import sys

from manicast.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "mpc", *sys.argv[1:]]))
