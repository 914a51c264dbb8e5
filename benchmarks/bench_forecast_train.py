"""Benchmark: the trainer's batching (pre-stacked windows, index batches) against a DataLoader.

Usage::

    python benchmarks/bench_forecast_train.py [--windows 20000] [--batch 256] [--steps 20] [--threads 1]

Times, in this one process, with the same paper-size STS-GCN and the same optimizer step:

* ``fetch``: building one batch only. Baseline: a ``torch.utils.data.DataLoader`` over a list of
  per-window arrays with shuffling and the default collation (``num_workers=0``, as the release);
  manicast: ``TransitionMixtureSampler`` indices into one contiguous tensor (what :func:`train` does).
* ``step``: fetch + forward + weighted loss + backward + Adam, both ways
  (:func:`manicast.forecast.train.measure_train_throughput` measures the manicast one alone).

Ratios are baseline time / manicast time (above 1: manicast is faster).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch
from torch.utils.data import DataLoader

from manicast.data.windows import TransitionMixtureSampler
from manicast.forecast.stsgcn import STSGCN
from manicast.forecast.train import joint_weights, train_step


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--windows", type=int, default=20000)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    history = rng.normal(0, 0.3, (args.windows, 10, 7, 3)).astype(np.float32)
    future = rng.normal(0, 0.3, (args.windows, 25, 7, 3)).astype(np.float32)

    # Baseline: a dataset of per-window arrays, shuffled and collated by a DataLoader.
    items = [(history[i], future[i]) for i in range(args.windows)]
    loader = DataLoader(items, batch_size=args.batch, shuffle=True, num_workers=0)
    # manicast: one contiguous tensor, index batches from the mixture sampler.
    hist_t, fut_t = torch.from_numpy(history), torch.from_numpy(future)
    sampler = TransitionMixtureSampler(np.zeros(args.windows, bool), args.batch, 0.0, num_batches=10**9)
    indices = iter(sampler)

    def loader_batches():
        while True:
            yield from loader

    baseline_iter = loader_batches()

    def fetch_baseline():
        return next(baseline_iter)

    def fetch_manicast():
        idx = torch.from_numpy(next(indices))
        return hist_t[idx], fut_t[idx]

    for fn in (fetch_baseline, fetch_manicast):  # warm up
        fn()
    fetch = {}
    for name, fn in (("baseline", fetch_baseline), ("manicast", fetch_manicast)):
        fetch[name] = _median_time(lambda fn=fn: [fn() for _ in range(20)], 5) / 20

    torch.manual_seed(0)
    model = STSGCN().train()
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-4, weight_decay=1e-5)
    weights = joint_weights(1.0)

    def step(fetcher):
        x, y = fetcher()
        train_step(model, optimizer, x, y, weights, None)

    for fetcher in (fetch_baseline, fetch_manicast):
        step(fetcher)
    step_time = {"baseline": [], "manicast": []}
    for _ in range(args.steps):  # interleaved, so load changes hit both alike
        for name, fetcher in (("baseline", fetch_baseline), ("manicast", fetch_manicast)):
            t0 = time.perf_counter()
            step(fetcher)
            step_time[name].append(time.perf_counter() - t0)
    step_med = {k: statistics.median(v) for k, v in step_time.items()}

    print(f"windows {args.windows}, batch {args.batch}, threads {args.threads}, steps {args.steps}")
    print(f"{'':10s} {'baseline':>12s} {'manicast':>12s} {'ratio':>8s}")
    print(
        f"{'fetch':10s} {fetch['baseline'] * 1e3:10.2f}ms {fetch['manicast'] * 1e3:10.2f}ms "
        f"{fetch['baseline'] / fetch['manicast']:7.1f}x"
    )
    print(
        f"{'step':10s} {step_med['baseline'] * 1e3:10.1f}ms {step_med['manicast'] * 1e3:10.1f}ms "
        f"{step_med['baseline'] / step_med['manicast']:7.2f}x"
    )
    print(
        f"throughput: baseline {args.batch / step_med['baseline']:.0f} windows/s, "
        f"manicast {args.batch / step_med['manicast']:.0f} windows/s"
    )


if __name__ == "__main__":
    main()
