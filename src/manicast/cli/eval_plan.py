"""``manicast eval plan``: closed-loop planning metrics (the paper's Table 2) for any forecasters.

Usage::

    manicast eval plan --data DIR --task stirring|handover|table_setting
        [--forecasters cur,fut,cvm,worst,runs/manicast/best.pt] [--out DIR] [--particles 500]
        [--segments episode|events] [--jobs 2] [--seed 0] [--json]
        [--calibration DIR ... --alpha 0.1 [--adaptive]]

``--data`` is a CoMaD-format directory; each episode of ``--split`` (default ``test``) is replayed
with the robot in the place of the person standing at its base, once per forecaster. A forecaster
is a baseline name (``cur``, ``fut``, ``cvm``, ``worst``), a checkpoint path (named after its run
directory, e.g. ``manicast`` for ``runs/manicast/best.pt``) or ``NAME=PATH``. Writes ``table.md``,
``table.csv``, ``results.json``, ``config.json`` and the recordings into ``--out`` (default
``runs/eval_plan/<timestamp>``). ``cur`` is added when missing: it is the reference of the gains.

Risk-bounded planning: with ``--calibration`` (outputs of ``manicast calibrate``) and ``--alpha``,
every forecaster that a calibration names plans around capsules inflated by its conformal radii at
that level (``--adaptive``: the level adapts online as each forecast's truth arrives 1 s later).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path

from manicast.cli import check_device
from manicast.conventions import TASK_CLI_NAMES
from manicast.rundirs import check_run_dir, new_run_dir

BASELINE_NAMES = ("cur", "fut", "cvm", "worst")


def parse_forecasters(text: str) -> dict[str, str]:
    """``name -> spec`` from ``cur,fut,NAME=PATH,PATH`` (see the module docstring).

    Raises:
        argparse.ArgumentTypeError: for an empty list or a repeated name.
    """
    out: dict[str, str] = {}
    for item in (t.strip() for t in text.split(",")):
        if not item:
            continue
        if "=" in item:
            name, spec = (s.strip() for s in item.split("=", 1))
        elif item.lower() in BASELINE_NAMES:
            name = spec = item.lower()
        else:
            path = Path(item)
            name = path.parent.name if path.stem in ("best", "last") and path.parent.name else path.stem
            spec = item
        if not name or name in out:
            raise argparse.ArgumentTypeError(f"forecaster names must be unique and non-empty (got {name!r})")
        out[name] = spec
    if not out:
        raise argparse.ArgumentTypeError("--forecasters: give at least one forecaster")
    return out


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    """Add ``eval plan`` to the ``eval`` group."""
    p = groups["eval"].add_parser(
        "plan",
        help="closed-loop planning metrics (stop/restart time, goal detection, ..., Table 2)",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument("--data", required=True, type=Path, help="CoMaD-format data directory")
    p.add_argument(
        "--task", required=True, choices=TASK_CLI_NAMES, help="the task"
    )
    p.add_argument(
        "--forecasters",
        type=parse_forecasters,
        default=parse_forecasters("cur,fut,cvm,worst"),
        help="comma-separated baselines, checkpoint paths or NAME=PATH (default cur,fut,cvm,worst)",
    )
    p.add_argument("--out", type=Path, default=None, help="output directory (default runs/eval_plan/<time>)")
    p.add_argument("--split", default="test", choices=("train", "val", "test"), help="episodes to replay")
    p.add_argument("--particles", type=int, default=500, help="MPPI particles (default 500, the paper's)")
    p.add_argument(
        "--segments",
        choices=("episode", "events"),
        default="episode",
        help="simulate whole episodes (default) or only around each interaction (faster)",
    )
    p.add_argument("--jobs", type=int, default=1, help="parallel closed-loop processes (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the MPC sampling")
    p.add_argument(
        "--device", default="cpu", type=check_device, help="planner device: cpu, cuda, cuda:N or auto"
    )
    p.add_argument(
        "--calibration", nargs="+", type=Path, default=(), metavar="DIR", help="manicast calibrate outputs"
    )
    p.add_argument("--alpha", type=float, default=None, help="miss level of the inflated capsules, e.g. 0.1")
    p.add_argument(
        "--adaptive", action="store_true", help="adaptive conformal inference (Gibbs & Candes 2021)"
    )
    p.add_argument("--aci-gamma", type=float, default=0.005, help="ACI step size (default 0.005)")
    p.add_argument("--json", action="store_true", help="print the table as one JSON object")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Run the closed loops, write the table; returns the exit code."""
    from manicast.conventions import canonical_task
    from manicast.data.comad import read_comad_directory
    from manicast.report.tables import planning_csv, planning_markdown
    from manicast.sim.evaluate import PlanEvalConfig, planning_table, run_planning
    from manicast.sim.rollout import ClosedLoopConfig

    task = canonical_task(args.task)
    forecasters = dict(args.forecasters)
    if "cur" not in forecasters:
        forecasters = {"cur": "cur", **forecasters}
    for name, spec in forecasters.items():
        if spec not in BASELINE_NAMES and not Path(spec).is_file():
            raise FileNotFoundError(f"{spec}: forecaster {name!r}: no such checkpoint file")
    if args.out is not None:
        check_run_dir(args.out)
    episodes = [e for e in read_comad_directory(args.data, splits=(args.split,), tasks=(task,))]
    if args.alpha is not None and not args.calibration:
        raise ValueError("--alpha needs --calibration DIR (a manicast calibrate output)")
    for path in args.calibration:
        if not Path(path).exists():
            raise FileNotFoundError(f"{path}: --calibration: no such directory")
    config = PlanEvalConfig(
        closed_loop=ClosedLoopConfig(
            num_particles=args.particles,
            seed=args.seed,
            device=args.device,
            calibrations=tuple(str(c) for c in args.calibration),
            alpha=args.alpha,
            adaptive=args.adaptive,
            aci_gamma=args.aci_gamma,
        ),
        segments=args.segments,
        jobs=args.jobs,
    )
    out = new_run_dir(args.out, "eval_plan")
    recordings = run_planning(
        episodes, task, forecasters, config, out=out / "recordings", progress=not args.no_progress
    )
    table = planning_table(task, recordings, config)
    (out / "table.md").write_text(planning_markdown(table), encoding="utf-8")
    (out / "table.csv").write_text(planning_csv(table), encoding="utf-8")
    (out / "results.json").write_text(json.dumps(table.to_dict(), indent=1), encoding="utf-8")
    settings = {
        "data": str(args.data),
        "task": task,
        "split": args.split,
        "forecasters": forecasters,
        "episodes": [e.name for e in episodes],
        "closed_loop": asdict(config.closed_loop),
        "segments": config.segments,
        "jobs": config.jobs,
    }
    (out / "config.json").write_text(json.dumps(settings, indent=1, default=str), encoding="utf-8")
    if args.json:
        print(json.dumps(table.to_dict()))
    else:
        print(planning_markdown(table))
        print(f"written to {out}")
    return 0
