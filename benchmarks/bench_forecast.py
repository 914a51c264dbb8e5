"""Benchmark: STS-GCN forecast latency (batch 1, one thread) and training throughput.

Usage::

    python benchmarks/bench_forecast.py [--json] [--iterations 2000]

Times, in this one process and interleaved call by call (so load from other processes hits all
alike), with the same weights and inputs (NumPy in and out):

* ``two-einsum eager``: the original STS-GCN formulation (temporal then spatial adjacency as two
  einsums), plain eager PyTorch; the baseline of every ratio;
* ``eager``: :class:`~manicast.forecast.stsgcn.STSGCN` in eager PyTorch (both adjacencies as one
  ``(T*J) x (T*J)`` product);
* ``torchscript``: its frozen trace;
* ``onnxruntime``: the project's inference path (:class:`~manicast.forecast.inference.FastForecaster`).

Then training throughput (windows/s, batch 256, forward + backward + Adam) of the two formulations.
"""

from __future__ import annotations

import argparse
import copy
import json
import time

import numpy as np
import torch

from bench_stsgcn import ReferenceSTSGCN
from manicast.forecast.inference import FastForecaster
from manicast.forecast.stsgcn import STSGCN
from manicast.forecast.training import measure_train_throughput


def two_einsum_copy(model: STSGCN) -> STSGCN:
    """A copy of ``model`` running the original formulation (:func:`bench_stsgcn.reference_forward`)."""
    out = copy.deepcopy(model)
    out.__class__ = ReferenceSTSGCN
    out.two_einsum = True
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--iterations", type=int, default=2000)
    parser.add_argument("--train-steps", type=int, default=20)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    model = STSGCN().eval()
    reference = two_einsum_copy(model).eval()
    fast = {b: FastForecaster(model, backend=b) for b in ("torchscript", "onnxruntime")}
    inputs = np.random.default_rng(0).normal(0, 0.3, size=(64, 1, 10, 7, 3)).astype(np.float32)

    def eager_of(m: STSGCN):
        def run(x: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                return m(torch.from_numpy(x)).numpy()

        return run

    paths = {"two-einsum eager": eager_of(reference), "eager": eager_of(model)}
    paths.update({name: f.forecast for name, f in fast.items()})
    expected = paths["two-einsum eager"](inputs[0])
    diffs = {name: float(np.abs(run(inputs[0]) - expected).max()) for name, run in paths.items()}
    times: dict[str, list[float]] = {name: [] for name in paths}
    for i in range(args.iterations + 200):
        x = inputs[i % 64]
        for name, run in paths.items():
            t0 = time.perf_counter()
            run(x)
            if i >= 200:
                times[name].append(time.perf_counter() - t0)
    base = float(np.median(times["two-einsum eager"]))
    latency = {
        name: {
            "median_ms": float(np.median(t)) * 1e3,
            "p99_ms": float(np.percentile(t, 99)) * 1e3,
            "ratio_to_two_einsum": float(np.median(t)) / base,
            "max_abs_diff_m": diffs[name],
        }
        for name, t in times.items()
    }
    train = {
        "two-einsum": measure_train_throughput(copy.deepcopy(reference), 256, args.train_steps),
        "stsgcn": measure_train_throughput(copy.deepcopy(model), 256, args.train_steps),
    }
    result = {"latency_batch1_1thread": latency, "train_windows_per_s": train}
    if args.json:
        print(json.dumps(result))
        return
    print(f"batch 1, 1 thread, {args.iterations} interleaved calls each")
    for name, v in latency.items():
        print(
            f"  {name:<17} median {v['median_ms']:.3f} ms  p99 {v['p99_ms']:.3f} ms  "
            f"x{v['ratio_to_two_einsum']:.2f} of two-einsum  max diff {v['max_abs_diff_m']:.1e} m"
        )
    ratio = train["stsgcn"] / train["two-einsum"]
    print(
        f"training (batch 256): two-einsum {train['two-einsum']:.0f} windows/s, "
        f"stsgcn {train['stsgcn']:.0f} windows/s (x{ratio:.2f})"
    )


if __name__ == "__main__":
    main()
