"""Benchmark: the STS-GCN training step (forward + backward + Adam), today's against the fast one.

Usage::

    python benchmarks/bench_stsgcn.py [--batch 128] [--steps 40] [--threads 2 1] [--compile] [--fused-adam]
        [--mlp] [--json]

"today" is the forward :class:`~manicast.forecast.stsgcn.STSGCN` had before the fast one (kept in
``benchmarks/_stsgcn_today.py`` as :func:`today_forward`, also the reference of the tests); "fast" is
the module's forward now; ``--compile`` adds "fast+compile", ``torch.compile`` of the fast module
(inductor, C++ on a CPU), and reports its compile time (the first step) separately.

Every variant runs on its own copy of the same initial weights, with the same batch, one step each in
turn, so load from other processes hits all alike. Times are medians in ms over ``--steps`` steps
after 5 warm-up steps, wall clock and this process's CPU time (the latter less sensitive to other
processes on a loaded machine; with several threads it counts each thread's time); ratios are
today / variant (above 1: faster than today). ``--mlp`` adds the quick profile's residual MLP (default
config) for scale. ``--fused-adam`` adds the fast module stepped by ``Adam(fused=True)`` (the
optimizer's one-kernel step; the others use the default, as training does). The loss is the training
loss of :func:`~manicast.forecast.training.steps.train_step` (joint-weighted MPJPE).

Measured (issue 21 part 4, 2026-12-24, 2-core AMD EPYC, torch 2.13.0, batch 128, under shared load
12-19; ms per step, wall (CPU)): 1 thread, ``--steps 25``: today 1109.5 (107.5), fast 712.8 (69.9) =
1.56x (1.54x), fast + fused Adam 660.7 (67.4) = 1.68x (1.60x), residual MLP 130.1 (14.3); 2 threads,
``--steps 8``: today 6852 (1788), fast 4527 (1095) = 1.51x (1.63x), fast + fused Adam 1.25x (1.33x),
MLP 928 (227) (two threads on two oversubscribed cores mostly wait). Not the 4x asked: the fast step's
CPU time at 1 thread is encoder forward 20.5 ms, temporal CNN forward + loss 6.4, backward 37.6, Adam
3.4; its matrix products and convolutions alone (``aten::mm``/``addmm``/``bmm``, mkldnn convolution
forward and backward) take ~44 % of it (torch.profiler), i.e. ~31 ms, above the 27 ms a 4x needs, and
the rest is ~25 elementwise passes over ``(8960, C)`` activations that eager PyTorch cannot fuse. The
temporal CNN's 3x3 convolutions over the ``(3, 7)`` coordinate-joint map measured fastest as they are
(mkldnn, fwd + bwd 1.8 / 3.1 ms for 10 / 25 input frames; as ``unfold`` + matmul 3.6 / 9.3, as one
dense ``(T_in*21, T_out*21)`` operator 2.7 / 5.6, channels-last 1.8 / 2.9). ``torch.compile``
(inductor, g++ present) took 507 s to compile under load 20, then stepped 1.05x faster than today
(the eager fast step 1.17x, same run; an earlier measurement with this file): the compile alone costs
more than a quick Base's whole 4,000-step budget.

Measured again idle (2026-12-24, 09:35-09:37, same machine, load 0.5-0.9, no other job): ``--steps 30
--threads 2 1 --mlp --fused-adam``: 2 threads today 64.0 ms, fast 41.6 = 1.54x, fast + fused Adam 39.6 =
1.62x, MLP 7.7; 1 thread today 95.0, fast 64.4 = 1.48x, fused Adam 60.8 = 1.56x, MLP 12.7. ``--compile
--threads 2``: compile 49 s, then fast + compile 43.8 ms = 1.49x against the eager fast step's 1.53x
(42.8 ms) in the same run: idle, the compile is ten times quicker and still gains nothing.
"""

from __future__ import annotations

import argparse
import copy
import json
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch
from torch import nn

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _stsgcn_today import today_forward  # noqa: E402
from manicast.forecast.mlp import ResidualMLP  # noqa: E402
from manicast.forecast.stsgcn import STSGCN  # noqa: E402
from manicast.forecast.training.loss import joint_weights, weighted_mpjpe  # noqa: E402

Forward = Callable[[torch.Tensor], torch.Tensor]


def _stepper(
    model: nn.Module, forward: Forward, x: torch.Tensor, y: torch.Tensor, fused: bool = False
) -> Callable[[], tuple[float, float]]:
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, weight_decay=1e-5, fused=fused or None)
    weights = joint_weights(1.0)

    def step() -> tuple[float, float]:
        t0, c0 = time.perf_counter(), time.process_time()
        loss = weighted_mpjpe(forward(x), y, weights)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        return time.perf_counter() - t0, time.process_time() - c0

    return step


def compare(
    batch: int,
    steps: int,
    threads: int,
    compile_too: bool = False,
    fused_adam: bool = False,
    seed: int = 0,
    mlp: bool = False,
) -> dict[str, float]:
    """Median train-step times (ms) of today's and the fast forward (and compiled), and the ratios."""
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    fast = STSGCN().train()
    today = copy.deepcopy(fast)
    gen = torch.Generator().manual_seed(seed)
    x = torch.randn(batch, 10, 7, 3, generator=gen) * 0.3
    y = x[:, -1:] + torch.randn(batch, 25, 7, 3, generator=gen) * 0.1
    runs = {
        "today": _stepper(today, lambda h: today_forward(today, h), x, y),
        "fast": _stepper(fast, fast, x, y),
    }
    if fused_adam:
        fused = copy.deepcopy(fast)
        runs["fused"] = _stepper(fused, fused, x, y, fused=True)
    if mlp:
        net = ResidualMLP().train()
        runs["mlp"] = _stepper(net, net, x, y)
    out: dict[str, float] = {"batch": batch, "threads": threads}
    if compile_too:
        compiled = copy.deepcopy(fast)
        runs["compiled"] = _stepper(compiled, torch.compile(compiled), x, y)
        out["compile_s"] = runs["compiled"]()[0]  # the first call compiles forward and backward
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in runs}
    for i in range(steps + 5):
        for name, step in runs.items():
            dt = step()
            if i >= 5:
                times[name].append(dt)
    for name, v in times.items():
        out[f"{name}_ms"] = 1e3 * statistics.median(t[0] for t in v)
        out[f"{name}_cpu_ms"] = 1e3 * statistics.median(t[1] for t in v)
    for name in runs:
        if name not in ("today", "mlp"):
            out[f"ratio_{name}"] = out["today_ms"] / out[f"{name}_ms"]
            out[f"cpu_ratio_{name}"] = out["today_cpu_ms"] / out[f"{name}_cpu_ms"]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--batch", type=int, default=128)
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--threads", type=int, nargs="+", default=[2, 1])
    parser.add_argument("--compile", action="store_true", help="also time torch.compile of the fast module")
    parser.add_argument(
        "--fused-adam", action="store_true", help="also time the fast module with Adam(fused=True)"
    )
    parser.add_argument("--mlp", action="store_true", help="also time the quick profile's residual MLP")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows = [
        compare(args.batch, args.steps, t, args.compile, args.fused_adam, mlp=args.mlp) for t in args.threads
    ]
    if args.json:
        print(json.dumps(rows, indent=1))
        return
    for r in rows:
        line = f"batch {r['batch']}, {r['threads']} thread(s), ms/step wall (CPU): today {_ms(r, 'today')}"
        for name, label in (("fast", "fast"), ("fused", "fast+fused Adam"), ("compiled", "fast+compile")):
            if f"{name}_ms" in r:
                line += f", {label} {_ms(r, name)}"
                line += f" = {r[f'ratio_{name}']:.2f}x ({r[f'cpu_ratio_{name}']:.2f}x)"
        if "mlp_ms" in r:
            line += f"; residual MLP {_ms(r, 'mlp')}"
        if "compile_s" in r:
            line += f"; compile {r['compile_s']:.0f} s"
        print(line)


def _ms(row: dict[str, float], name: str) -> str:
    return f"{row[f'{name}_ms']:.1f} ({row[f'{name}_cpu_ms']:.1f})"


if __name__ == "__main__":
    main()
