"""Benchmark: STS-GCN training step (forward + backward + Adam) against the previous implementation.

Usage::

    python benchmarks/bench_stsgcn.py [--batch 128] [--steps 40] [--threads 1 2] [--json]

:func:`reference_forward` is the implementation :class:`~manicast.forecast.stsgcn.STSGCN` had before
(kept here as the baseline of the ratio, and by ``tests/forecast/test_forecast_stsgcn.py`` as the reference of
its outputs and gradients): the ``(B, C, T, J)`` layout with the graph convolution as one
``(B*C, T*J) @ (T*J, T*J)`` product (``two_einsum=True``: the release's two einsums) and the 1x1
convolutions, BatchNorm and dropout as ``nn`` modules. The current forward runs the same modules in a
``(T*J, B, C)`` layout (see :class:`~manicast.forecast.stsgcn.STGCNLayer`).

Both run on copies with the same weights and the same batches, alternating step by step, so load from
other processes hits both alike; each step re-seeds torch identically for both, so their dropout masks
are the same. Times are medians in ms; the ratio is reference / current (above 1: current is faster).
"""

from __future__ import annotations

import argparse
import copy
import json
import statistics
import time

import torch

from manicast.forecast.stsgcn import STSGCN, STGCNLayer


def _graph_nchw(layer: STGCNLayer, x: torch.Tensor, two_einsum: bool) -> torch.Tensor:
    """The previous graph convolution: ``(B, C, T, J)`` -> ``(B, C, T, J)``."""
    if two_einsum:
        x = torch.einsum("bctj,jts->bcsj", x, layer.graph.temporal)
        return torch.einsum("bctj,tjk->bctk", x, layer.graph.spatial)
    b, c, t, j = x.shape
    return (x.reshape(b, c, t * j) @ layer.graph.operator()).reshape(b, c, t, j)


def reference_forward(model: STSGCN, history: torch.Tensor, two_einsum: bool = False) -> torch.Tensor:
    """The previous STS-GCN forward with ``model``'s modules.

    ``(B, T_hist, J, 3)`` -> ``(B, T_fut, J, 3)``, metres.
    """
    x = history.permute(0, 3, 1, 2)  # (B, T, J, C) -> (B, C, T, J)
    for layer in model.encoder:
        x = layer.act(layer.mix(_graph_nchw(layer, x, two_einsum)) + layer.residual(x))
    x = x.permute(0, 2, 1, 3)  # (B, C, T, J) -> (B, T, C, J)
    x = model.decoder[0](x)
    for layer in model.decoder[1:]:
        x = layer(x) + x
    future = x.permute(0, 1, 3, 2)
    if model.config.predict_offsets:
        future = future + history[:, -1:]
    return future


class ReferenceSTSGCN(STSGCN):
    """:class:`STSGCN` whose forward is :func:`reference_forward` (set ``two_einsum`` on an instance)."""

    two_einsum = False

    def forward(self, history: torch.Tensor) -> torch.Tensor:
        return reference_forward(self, history, self.two_einsum)


def _stepper(model: STSGCN, forward, x: torch.Tensor, y: torch.Tensor):
    opt = torch.optim.Adam(model.parameters(), lr=3e-4)

    def step() -> float:
        opt.zero_grad(set_to_none=True)
        t0 = time.perf_counter()
        loss = (forward(model, x) - y).norm(dim=-1).mean()
        loss.backward()
        opt.step()
        return time.perf_counter() - t0

    return step


def compare(batch: int, steps: int, threads: int, seed: int = 0) -> dict[str, float]:
    """Median train-step time (ms) of the reference and the current forward, and their ratio."""
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    current = STSGCN().train()
    reference = copy.deepcopy(current)
    gen = torch.Generator().manual_seed(seed)
    x = torch.randn(batch, 10, 7, 3, generator=gen) * 0.3
    y = torch.randn(batch, 25, 7, 3, generator=gen) * 0.3
    runs = {
        "reference": _stepper(reference, reference_forward, x, y),
        "current": _stepper(current, lambda m, h: m(h), x, y),
    }
    times: dict[str, list[float]] = {name: [] for name in runs}
    for i in range(steps + 5):
        for name, step in runs.items():
            torch.manual_seed(seed + i)  # the same dropout masks for both
            dt = step()
            if i >= 5:
                times[name].append(dt)
    ms = {name: 1e3 * statistics.median(v) for name, v in times.items()}
    with torch.no_grad():
        pairs = zip(reference.parameters(), current.parameters(), strict=True)
        drift = max(float((a - b).abs().max()) for a, b in pairs)
    return {
        "batch": batch,
        "threads": threads,
        "reference_ms": ms["reference"],
        "current_ms": ms["current"],
        "ratio": ms["reference"] / ms["current"],
        "max_weight_difference": drift,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--batch", type=int, default=128)
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows = [compare(args.batch, args.steps, t) for t in args.threads]
    if args.json:
        print(json.dumps(rows, indent=1))
        return
    for r in rows:
        print(
            f"batch {r['batch']}, {r['threads']} thread(s): reference {r['reference_ms']:.1f} ms/step, "
            f"current {r['current_ms']:.1f} ms/step, ratio {r['ratio']:.2f}x "
            f"(weights after {args.steps + 5} steps differ by at most {r['max_weight_difference']:.1e})"
        )


if __name__ == "__main__":
    main()
