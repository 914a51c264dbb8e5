"""Benchmark: our training loop against the paper release's loop style, on the same network.

Usage::

    python benchmarks/bench_forecast_train.py [--windows 2048] [--batch 256] [--steps 20] [--threads 1]

Runs :func:`manicast.forecast.bench.compare_train_loops`: the release's style (a ``Dataset`` of
per-window float64 arrays of 25 markers, a shuffling ``DataLoader``, per-batch ``.float().to(device)``
and joint selection, its loss plus the per-joint error and FDE it logs every step) against ours
(index batches into one pre-stacked float32 tensor, :func:`manicast.forecast.training.steps.train_step`),
alternating step by step so load from other processes hits both alike. The ratio is release step
time / ours (above 1: ours is faster).
"""

from __future__ import annotations

import argparse

import torch

from manicast.forecast.bench import compare_train_loops
from manicast.forecast.stsgcn import STSGCN


def main() -> None:
    """Parse the arguments, run the comparison, print step times and the ratio."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--windows", type=int, default=2048)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    result = compare_train_loops(
        STSGCN(), batch_size=args.batch, steps=args.steps, num_windows=args.windows, seed=0
    )
    print(f"windows {args.windows}, batch {args.batch}, threads {args.threads}, steps {args.steps}")
    print(
        f"release loop {result['release_step_ms']:.1f} ms/step ({result['release_windows_per_s']:.0f} "
        f"windows/s), ours {result['manicast_step_ms']:.1f} ms/step "
        f"({result['manicast_windows_per_s']:.0f} windows/s), ratio {result['speedup']:.2f}x"
    )


if __name__ == "__main__":
    main()
