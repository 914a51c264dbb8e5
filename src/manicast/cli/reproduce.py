"""``manicast reproduce``: generate the data, train the family, evaluate, and write ``report.md``.

Usage::

    manicast reproduce --quick                 # about 6 minutes on an idle 2-core CPU
    manicast reproduce --out runs/paper        # the paper's settings (hours on a CPU)

See :mod:`manicast.reproduce` for the stages and what each profile means.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
from pathlib import Path


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    """Add the top-level ``reproduce`` command."""
    p = groups[""].add_parser(
        "reproduce",
        help="reproduce the paper's tables and figures end to end (data, training, evaluation, report)",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument("--quick", action="store_true", help="the quick profile (about 6 min on 2 idle cores)")
    p.add_argument("--out", type=Path, default=None, help="output directory (default runs/reproduce/<time>)")
    p.add_argument(
        "--jobs", type=int, default=None, help="parallel closed-loop processes (profile default 2)"
    )
    p.add_argument("--seed", type=int, default=None, help="seed of data, training and MPC (default 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Run the pipeline; returns the exit code."""
    from manicast.reproduce import PROFILES, reproduce

    profile = PROFILES["quick" if args.quick else "full"]
    changes = {k: v for k, v in (("jobs", args.jobs), ("seed", args.seed)) if v is not None}
    if changes.get("jobs", 1) < 1:
        raise ValueError(f"--jobs must be >= 1 (got {args.jobs})")
    profile = dataclasses.replace(profile, **changes)
    out = args.out or Path("runs") / "reproduce" / dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    print(f"manicast reproduce ({profile.describe()}) -> {out}")
    result = reproduce(out, profile, progress=not args.no_progress)
    total = sum(result.timings_s.values())
    print(f"report: {result.report} ({total / 60:.1f} min)")
    return 0
