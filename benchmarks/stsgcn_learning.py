"""Controlled small runs: why STS-GCN learns slower per step than the residual MLP (issue 21).

Usage::

    python benchmarks/stsgcn_learning.py --data DIR [--steps 600] [--batch 128] [--seed 0] \
        --variant NAME '{"arch": "stsgcn", "lr": 1e-3, "model": {"predict_offsets": true}}' ...

Every variant trains from the same seed on the same windows (``train base --quick``'s windowing of
``DIR``: the corpus at stride 2, validation every 5th window, heading canonical) with the same batches
(one seeded index stream), Adam (weight decay 1e-5, the quick profile's), lr x0.1 for the last quarter
(the quick profile's 4 rounds with a milestone at 3), the training loss of ``train_step``. It prints
one JSON line per variant: the validation all-joints ADE in mm (CUR's too) with the model in eval
mode, and, for STS-GCN, two diagnostics of BatchNorm: ``val_batch_stats`` (the same weights with
BatchNorm on each validation batch's own statistics, dropout off) and ``val_precise_bn`` (running
statistics re-estimated as a plain average over 50 training batches, weights unchanged). If eval mode
is much worse than both, the running averages lag the weights; if all three agree, BatchNorm's
statistics are not the problem.

Measured (issue 21, 2026-12-24, 2-core AMD EPYC under load 14-20, torch 2.13.0, one thread, 800
steps, batch 128, seed 0; val all-joints ADE mm, eval mode / precise BN / batch statistics):

* generated corpus, 0.3 h (``data generate-corpus --hours 0.3``; 11,522 train, 286 val windows, CUR
  168.69): MLP lr 1e-3 / 3e-3 / 1e-2: 97.71 / 92.96 / 91.01. STS-GCN ``predict_offsets``, dropout
  0.1: lr 1e-3 96.00 / 95.74 / 119.86, lr 3e-3 90.83 / 90.82 / 114.23, lr 1e-2 89.06 / 88.72 /
  115.58; dropout 0: lr 1e-3 96.00 / 95.85 / 120.06, lr 1e-2 86.57 / 86.75 / 111.79. The paper's
  STS-GCN (no offsets), lr 1e-2: 108.81 / 108.79 / 173.34.
* CMU subjects 01 + 03 (ASF/AMC, the loader's split: 5,105 train, 360 val windows, CUR 282.05):
  MLP lr 1e-3 / 3e-3: 141.20 / 137.12; STS-GCN ``predict_offsets`` lr 1e-3 / 3e-3: 141.84 / 136.42.

At the quick Base's budget (issue 21 part 4, same corpus, load 12-19): MLP lr 1e-3, 4,000 steps
88.69 (61 CPU s; curve 96.98 / 91.51 / 89.53 at 1,000 / 2,000 / 3,000); STS-GCN ``predict_offsets`` on
about the MLP's CPU time, 700 steps: lr 3e-3 92.37 (51.6 CPU s), lr 1e-2 91.77 (54.8 CPU s);
STS-GCN ``predict_offsets`` lr 3e-3 over the same 4,000 steps: 80.56 (335.0 CPU s; curve 92.29 /
88.25 / 86.37; precise BN 80.87).

Eval mode equals precise BN to 0.4 mm everywhere: the running statistics do not lag. Batch statistics
of a validation batch (128 consecutive windows of one recording) are 20-65 mm worse: eval mode is
the right choice, and no other norm is needed. Per step STS-GCN with ``predict_offsets`` learns as
fast as the MLP at the same lr; both gain from a higher lr than the quick profile's 1e-3.

Variant fields: ``arch`` (``"stsgcn"`` or ``"mlp"``), ``lr``, ``model`` (fields of the architecture's
config), ``decay_last_quarter`` (default true), ``bn_momentum`` (STS-GCN's BatchNorm momentum), ``steps``
(this variant's budget, default ``--steps``: e.g. the STS-GCN steps that cost the MLP's CPU time).
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from typing import Any

import numpy as np
import torch
from torch import nn

from manicast.forecast.checkpoint import get_architecture
from manicast.forecast.training.data import prepare_data
from manicast.forecast.training.loss import joint_weights, weighted_mpjpe
from manicast.forecast.training.recipes import recipe_config


def _ade_mm(model: nn.Module, history: torch.Tensor, future: torch.Tensor, batch: int = 1024) -> float:
    total = 0.0
    with torch.no_grad():
        for i in range(0, len(history), batch):
            pred = model(history[i : i + batch])
            total += float(
                torch.linalg.vector_norm(pred - future[i : i + batch], dim=-1).mean(dim=(1, 2)).sum()
            )
    return 1000.0 * total / len(history)


def _batch_stat_ade(model: nn.Module, history: torch.Tensor, future: torch.Tensor) -> float:
    """Eval-mode dropout, but every BatchNorm on its batch's own statistics (running stats untouched)."""
    probe = copy.deepcopy(model).eval()
    for m in probe.modules():
        if isinstance(m, nn.BatchNorm2d):
            m.train()
            m.momentum = 0.0  # use the batch statistics, leave the running ones
    return _ade_mm(probe, history, future, batch=128)


def _precise_bn_ade(
    model: nn.Module, train_h: torch.Tensor, history: torch.Tensor, future: torch.Tensor, gen
) -> float:
    probe = copy.deepcopy(model)
    norms = [m for m in probe.modules() if isinstance(m, nn.BatchNorm2d)]
    for m in norms:
        m.reset_running_stats()
        m.momentum = None  # cumulative average
    probe.train()
    for m in probe.modules():
        if isinstance(m, nn.Dropout):
            m.eval()
    with torch.no_grad():
        for _ in range(50):
            idx = torch.randint(len(train_h), (128,), generator=gen)
            probe(train_h[idx])
    return _ade_mm(probe.eval(), history, future)


def run_variant(
    spec: dict[str, Any], data: dict[str, torch.Tensor], steps: int, batch: int, seed: int
) -> dict[str, Any]:
    steps = int(spec.get("steps", steps))
    torch.manual_seed(seed)
    arch = get_architecture(spec.get("arch", "stsgcn"))
    model = arch.build(arch.config_from(spec.get("model", {})))
    if "bn_momentum" in spec:
        for m in model.modules():
            if isinstance(m, nn.BatchNorm2d):
                m.momentum = spec["bn_momentum"]
    lr = float(spec.get("lr", 1e-3))
    opt = torch.optim.Adam(model.parameters(), lr=lr, weight_decay=1e-5)
    weights = joint_weights(1.0)
    gen = torch.Generator().manual_seed(seed)
    th, tf = data["train_h"], data["train_f"]
    model.train()
    t0, c0 = time.perf_counter(), time.process_time()
    curve = []
    for step in range(steps):
        if spec.get("decay_last_quarter", True) and step == (3 * steps) // 4:
            for group in opt.param_groups:
                group["lr"] = lr * 0.1
        idx = torch.randint(len(th), (batch,), generator=gen)
        loss = weighted_mpjpe(model(th[idx]), tf[idx], weights)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if (step + 1) % max(1, steps // 4) == 0 and step + 1 < steps:
            curve.append(round(_ade_mm(model.eval(), data["val_h"], data["val_f"]), 2))
            print(f"step {step + 1}: val {curve[-1]} mm", file=sys.stderr, flush=True)  # progress
            model.train()
    seconds, cpu_seconds = time.perf_counter() - t0, time.process_time() - c0
    out: dict[str, Any] = {"val_ade_mm": round(_ade_mm(model.eval(), data["val_h"], data["val_f"]), 2)}
    out["curve_mm"] = curve
    if any(isinstance(m, nn.BatchNorm2d) for m in model.modules()):
        out["val_batch_stats"] = round(_batch_stat_ade(model, data["val_h"], data["val_f"]), 2)
        out["val_precise_bn"] = round(_precise_bn_ade(model, th, data["val_h"], data["val_f"], gen), 2)
    out["train_s"] = round(seconds, 1)
    out["train_cpu_s"] = round(cpu_seconds, 1)  # training steps and the curve's validations
    out["steps"] = steps
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--batch", type=int, default=128)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--variant", nargs=2, action="append", metavar=("NAME", "JSON"), required=True)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    config = recipe_config("base", quick=True, heading="canonical")
    bundle = prepare_data(config, args.data)
    data = {
        "train_h": torch.from_numpy(np.ascontiguousarray(bundle.train.history)),
        "train_f": torch.from_numpy(np.ascontiguousarray(bundle.train.future)),
        "val_h": torch.from_numpy(np.ascontiguousarray(bundle.val.history)),
        "val_f": torch.from_numpy(np.ascontiguousarray(bundle.val.future)),
    }
    cur = data["val_h"][:, -1:].expand_as(data["val_f"])
    cur_mm = 1000.0 * float(torch.linalg.vector_norm(cur - data["val_f"], dim=-1).mean())
    print(
        json.dumps(
            {
                "data": args.data,
                "train_windows": len(data["train_h"]),
                "val_windows": len(data["val_h"]),
                "val_cur_mm": round(cur_mm, 2),
                "steps": args.steps,
                "batch": args.batch,
                "seed": args.seed,
            }
        ),
        flush=True,
    )
    for name, raw in args.variant:
        result = run_variant(json.loads(raw), data, args.steps, args.batch, args.seed)
        print(json.dumps({"variant": name, **result}), flush=True)


if __name__ == "__main__":
    main()
