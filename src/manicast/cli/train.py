"""``manicast train RECIPE``: train one forecaster of the paper's family.

Usage::

    manicast data generate-corpus --out data/corpus --hours 0.5      # a motion corpus for pre-training
    manicast data generate --out data/comad                          # CoMaD-format task data
    manicast train base --data data/corpus --out runs/base
    manicast train base --data bandai/dataset-1 bandai/dataset-2 cmu/01 --quick   # several real corpora
    manicast train manicast --data data/comad --init runs/base/best.pt --out runs/manicast
    torchrun --nproc_per_node 2 --no-python manicast train base --data data/corpus   # the same, DDP

``base`` reads any motion corpus the readers know (generated CoMaD-format episodes, CMU ASF/AMC, BVH,
AMASS; BVH in CMU, Bandai Namco, LaFAN1, Mixamo or SMPL naming, detected, or ``--joint-map``); the other
recipes read CoMaD-format task data. Several ``--data`` sources are one corpus: episodes without a split
get one from their recording group (:mod:`manicast.data.sources`), recorded in ``data_sources.json``.
Without ``--out`` a run goes to ``runs/train-<recipe>/<UTC timestamp>/``; an ``--out`` that holds files
is refused (no run overwrites another, :mod:`manicast.rundirs`).
"""

from __future__ import annotations

import argparse
import json
import os
from typing import Any

from manicast.cli import check_device
from manicast.cli.data_options import add_read_options, read_options
from manicast.conventions import canonical_task
from manicast.data.sources import read_sources, split_counts
from manicast.data.windows import HEADINGS, RESAMPLE_METHODS
from manicast.forecast.training import QUICK, RECIPE_NAMES, RECIPES, TRANSITION_SOURCES, recipe_config, train
from manicast.rundirs import check_run_dir

_HELP = {
    "base": "pre-train on a motion corpus (MLE, lr 1e-2, MultiStepLR)",
    "scratch": "train on CoMaD-format data only, from random weights",
    "finetuned": "fine-tune a base checkpoint on CoMaD (MLE)",
    "manicast": "fine-tune a base checkpoint: a P step then a P_T step per iteration (Q = 1/2 P + 1/2 P_T)",
    "manicast-t": "fine-tune a base checkpoint on transition windows only",
    "manicast-w": "ManiCast (the same alternating schedule) with the wrists weighted 5x",
}


def _tasks(text: str) -> tuple[str, ...]:
    try:
        return tuple(canonical_task(t) for t in text.split(",") if t.strip())
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _xyz(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z in metres (got {text!r})")
    return values[0], values[1], values[2]


def _add_recipe(sub: argparse._SubParsersAction, recipe: str) -> None:
    defaults = RECIPES[recipe]
    quick = QUICK[recipe]
    p = sub.add_parser(
        recipe,
        help=_HELP[recipe],
        description=f"{_HELP[recipe]}. Paper defaults: {defaults.epochs} epochs, lr {defaults.lr:g}, "
        f"batch {defaults.batch_size}, schedule {defaults.schedule}. --quick: a budget of "
        f"{quick['max_iterations']} iterations in {quick['epochs']} validation rounds, batch "
        f"{quick['batch_size']}, lr {quick.get('lr', defaults.lr):g}"
        + (", the residual MLP instead of the paper's STS-GCN" if quick.get("architecture") == "mlp" else "")
        + " (made for CoMaD-scale data: `manicast data generate` without --quick).",
    )
    data_help = (
        "motion corpus: a directory of CoMaD-format, CMU ASF/AMC, BVH or AMASS files "
        "(make one with `manicast data generate-corpus`)"
        if defaults.source == "corpus"
        else "CoMaD-format data directory (e.g. from `manicast data generate`)"
    )
    p.add_argument(
        "--data",
        required=True,
        nargs="+",
        metavar="DIR",
        help=data_help + "; several sources are read as one corpus (splits: manicast.data.sources)",
    )
    p.add_argument("--out", metavar="DIR", help="run directory (default runs/train-RECIPE/TIMESTAMP)")
    if defaults.from_base:
        p.add_argument("--init", required=True, metavar="CKPT", help="base checkpoint to fine-tune (best.pt)")
    p.add_argument("--epochs", type=int, metavar="N", help=f"epochs (default {defaults.epochs})")
    p.add_argument(
        "--quick", action="store_true", help="the quick profile: a step budget (the quick reproduction)"
    )
    p.add_argument(
        "--max-iterations",
        type=int,
        metavar="N",
        help="a budget of iterations for the whole run, spread over --epochs rounds of validation",
    )
    p.add_argument("--val-stride", type=int, metavar="N", help="model frames between validation windows")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of init, dropout and batches")
    p.add_argument(
        "--batch-size", type=int, metavar="B", help=f"global batch (default {defaults.batch_size})"
    )
    p.add_argument("--lr", type=float, help=f"learning rate (default {defaults.lr:g})")
    p.add_argument(
        "--heading",
        choices=HEADINGS,
        default="none",
        help="window heading convention (recorded in checkpoints)",
    )
    p.add_argument(
        "--resample",
        choices=RESAMPLE_METHODS,
        default=None,
        help="how recordings reach 25 Hz: nearest frames (default, the paper's protocol) or linear "
        "interpolation at exact 40 ms steps (for 30 fps sources, where the nearest frame steps 33 or 67 ms)",
    )
    p.add_argument(
        "--stride", type=int, metavar="N", help="model frames between training windows (default 1)"
    )
    p.add_argument("--steps-per-epoch", type=int, metavar="N", help="iterations per epoch")
    p.add_argument(
        "--device", type=check_device, default="auto", help="auto (CUDA when present), cpu, cuda or cuda:N"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument(
        "--velocity-weight",
        type=float,
        metavar="W",
        help="weight of the loss's velocity term (frame-to-frame displacement error; default 0: "
        "the paper's MPJPE)",
    )
    p.add_argument(
        "--step-ramp",
        type=float,
        metavar="R",
        help="per-step loss weights 1 + R (2t/(T-1) - 1), R in [-1, 1] (default 0: equal)",
    )
    if defaults.source == "comad":
        p.add_argument(
            "--tasks",
            type=_tasks,
            metavar="LIST",
            help="tasks to train on, e.g. stirring,handover,table_setting (default all)",
        )
        p.add_argument(
            "--transitions",
            choices=TRANSITION_SOURCES,
            default="annotated",
            help="transition windows from annotations, from the C_max >= delta-percentile rule, or a "
            "control: random (a random subset of the same size) or shuffled (annotations moved)",
        )
        p.add_argument(
            "--delta", type=float, metavar="PCT", help="--transitions cost: %% of windows kept (10)"
        )
        p.add_argument(
            "--pot",
            type=_xyz,
            metavar="X,Y,Z",
            help="--transitions cost: pot position (default: generated scene)",
        )
        p.add_argument(
            "--wrist-weight",
            type=float,
            metavar="W",
            help=f"loss weight of each wrist ({defaults.wrist_weight:g})",
        )
    add_read_options(p)
    p.set_defaults(handler=_run, recipe=recipe)


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    """Add ``train base|scratch|finetuned|manicast|manicast-t|manicast-w`` to ``groups["train"]``."""
    for recipe in RECIPE_NAMES:
        _add_recipe(groups["train"], recipe)


def _run(args: argparse.Namespace) -> int:
    config = recipe_config(
        args.recipe,
        quick=args.quick,
        epochs=args.epochs,
        seed=args.seed,
        batch_size=args.batch_size,
        lr=args.lr,
        heading=args.heading,
        resample=args.resample,
        stride=args.stride,
        steps_per_epoch=args.steps_per_epoch,
        max_iterations=args.max_iterations,
        val_stride=args.val_stride,
        device=args.device,
        tasks=getattr(args, "tasks", None),
        transitions=getattr(args, "transitions", None),
        delta_percent=getattr(args, "delta", None),
        pot_position_m=getattr(args, "pot", None),
        wrist_weight=getattr(args, "wrist_weight", None),
        velocity_weight=args.velocity_weight,
        step_ramp=args.step_ramp,
    )
    options = read_options(args)
    if args.out is not None:
        check_run_dir(args.out)  # refused before the data is read: no run overwrites another
    data: Any = args.data[0]
    episodes = None
    if len(args.data) > 1:  # one corpus of several sources, split by recording group
        episodes = read_sources(args.data, splits=True, progress=not args.no_progress, **options)
        data, options = episodes, {}
    result = train(
        config,
        data,
        args.out,
        init=getattr(args, "init", None),
        read_options=options or None,
        progress=not args.no_progress,
    )
    if int(os.environ.get("RANK", "0")) == 0:
        if episodes is not None:
            record = {
                "sources": [str(d) for d in args.data],
                "split_rule": "manicast.data.sources: split of each recording group by SHA-256 (8:1:1)",
                "episodes": split_counts(episodes),
            }
            path = result.best_checkpoint.parent / "data_sources.json"
            path.write_text(json.dumps(record, indent=1), encoding="utf-8")
            print(f"data: {len(episodes)} episodes from {len(args.data)} sources ({path})")
        print(
            f"{config.recipe}: best epoch {result.best_epoch + 1}/{config.epochs}, "
            f"val loss {result.best_val_loss_mm:.1f} mm, {result.num_train_windows} train windows, "
            f"{result.optimizer_steps} optimizer steps ({config.schedule}), {result.seconds:.0f} s"
        )
        print(f"checkpoint: {result.best_checkpoint}")
    return 0
