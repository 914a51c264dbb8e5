"""Benchmark: the small per-step operations of the live tick, compiled against their torch reference.

Usage::

    python benchmarks/bench_tick_ops.py [--json] [--calls 5000] [--repeats 7]

Times, in this one process (median over ``--repeats`` rounds of ``--calls`` calls each, variants
interleaved round by round so load from other processes hits them alike):

* the command's limited step of one joint vector: :func:`manicast.planner.rollout.limited_step`
  (one compiled call where numba is installed) vs. :func:`~manicast.planner.rollout.limited_step_torch`,
  float32 (the planner's) and float64 (the simulated arm's);
* the TCP of the measured state: ``FrankaKinematics.tcp_host`` (one compiled call on host arrays)
  vs. ``FrankaKinematics.tcp`` (torch), float64 (the control loop's) and float32 (the planner's).

Each torch operation releases and retakes Python's interpreter lock; alone they cost microseconds,
beside the live run's other threads each is a chance to wait (docs/live.md, session 6). Ratios are
reference time / compiled time (above 1: the compiled call is faster).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable

import numpy as np
import torch

from manicast.planner.rollout import Limits, limited_step, limited_step_torch
from manicast.robot import FrankaKinematics


def _per_call_us(fn: Callable[[], object], calls: int) -> float:
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - start) / calls * 1e6


def cases() -> dict[str, tuple[Callable[[], object], Callable[[], object]]]:
    """Name -> (compiled, reference) of each operation, on a fixed state."""
    out: dict[str, tuple[Callable[[], object], Callable[[], object]]] = {}
    rng = np.random.default_rng(0)
    for dtype in (torch.float32, torch.float64):
        kin = FrankaKinematics(dtype=dtype)
        lim = Limits(kin.limits.q_min, kin.limits.q_max, kin.limits.v_max, kin.limits.a_max)
        q = 0.5 * (lim.q_min + lim.q_max)
        qd = torch.as_tensor(rng.uniform(-0.5, 0.5, 7), dtype=dtype)
        qdd = torch.as_tensor(rng.normal(0.0, 5.0, 7), dtype=dtype)
        name = str(dtype).removeprefix("torch.")
        out[f"limited_step {name}"] = (
            lambda q=q, qd=qd, qdd=qdd, lim=lim: limited_step(q, qd, qdd, 0.02, lim),
            lambda q=q, qd=qd, qdd=qdd, lim=lim: limited_step_torch(q, qd, qdd, 0.02, lim),
        )
        joints = rng.uniform(-2.0, 2.0, 7)
        out[f"tcp of one state {name}"] = (
            lambda kin=kin, joints=joints: kin.tcp_host(joints),
            lambda kin=kin, joints=joints: kin.tcp(torch.from_numpy(joints).reshape(1, -1)),
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--calls", type=int, default=5000, help="calls per round (default 5000)")
    parser.add_argument("--repeats", type=int, default=7, help="rounds (default 7)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    results: dict[str, dict[str, float]] = {}
    for name, (compiled, reference) in cases().items():
        compiled(), reference()  # compile / warm up
        times: dict[str, list[float]] = {"compiled": [], "reference": []}
        for _ in range(args.repeats):
            times["compiled"].append(_per_call_us(compiled, args.calls))
            times["reference"].append(_per_call_us(reference, args.calls))
        med = {k: statistics.median(v) for k, v in times.items()}
        results[name] = {
            "compiled_us": med["compiled"],
            "reference_us": med["reference"],
            "ratio": med["reference"] / med["compiled"],
        }
    if args.json:
        print(json.dumps(results, indent=1))
        return
    for name, r in results.items():
        print(
            f"{name:<26} compiled {r['compiled_us']:7.1f} us   torch {r['reference_us']:7.1f} us"
            f"   ratio {r['ratio']:5.1f}x"
        )


if __name__ == "__main__":
    main()
