"""``manicast eval plan``: closed-loop planning metrics (the paper's Table 2) for any forecasters.

Usage::

    manicast eval plan --data DIR --task stirring|handover|table_setting
        [--forecasters cur,fut,cvm,worst,runs/manicast/best.pt] [--out DIR] [--particles 500]
        [--segments episode|events] [--jobs 2] [--seed 0] [--json]
        [--calibration DIR ... --alpha 0.1 [--adaptive]]
        [--set mpc.costs.human_collision.weight=5000 --set mpc.mppi.horizon=20 ...]

``--data`` is a CoMaD-format directory; each episode of ``--split`` (default ``test``) is replayed
with the robot in the place of the person standing at its base, once per forecaster. A forecaster
is any name the forecaster registry knows (:func:`manicast.forecast.registry.forecaster_names`:
the baselines ``cur``, ``fut``, ``cvm``, ``worst`` and every registered one), a checkpoint path
(named after its run directory, e.g. ``manicast`` for ``runs/manicast/best.pt``) or
``NAME=SPEC`` with SPEC a registered name or a path. Writes ``table.md``, ``table.csv``,
``results.json``, ``config.json`` (the whole closed-loop config, planner and cost terms included)
and the recordings into ``--out`` (default ``runs/eval_plan/<timestamp>``). ``cur`` is added when
missing: it is the reference of the gains.

``--set KEY=VALUE`` (repeatable) sets any field of the closed-loop config
(:class:`~manicast.sim.rollout.ClosedLoopConfig`) by its dotted path, e.g.
``mpc.costs.human_collision.weight=5000``, ``mpc.mppi.num_particles=64``,
``mpc.costs.self_collision.spheres=coarse``, ``settle_s=0.5`` (see
:mod:`manicast.config_overrides`). ``--particles``, ``--seed``, ``--device``, ``--calibration``,
``--alpha``, ``--adaptive`` and ``--aci-gamma`` set the same fields; ``--set`` is applied last.

Risk-bounded planning: with ``--calibration`` (outputs of ``manicast calibrate``) and ``--alpha``,
every forecaster that a calibration names plans around capsules inflated by its conformal radii at
that level (``--adaptive``: the level adapts online as each forecast's truth arrives 1 s later).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

from manicast.cli import check_device
from manicast.conventions import TASK_CLI_NAMES
from manicast.rundirs import check_run_dir, new_run_dir

if TYPE_CHECKING:
    from manicast.sim.rollout import ClosedLoopConfig


def is_checkpoint_spec(spec: str) -> bool:
    """Whether a forecaster spec is a checkpoint path (a suffix, a folder, or an existing file)."""
    path = Path(spec)
    return bool(path.suffix) or "/" in spec or path.exists()


def parse_forecasters(text: str) -> dict[str, str]:
    """``name -> spec`` from ``cur,cvm,NAME=SPEC,PATH`` (see the module docstring).

    Only the syntax is checked here; :func:`check_forecasters` checks that each spec exists.

    Raises:
        argparse.ArgumentTypeError: for an empty list or a repeated name.
    """
    out: dict[str, str] = {}
    for item in (t.strip() for t in text.split(",")):
        if not item:
            continue
        if "=" in item:
            name, spec = (s.strip() for s in item.split("=", 1))
        elif not is_checkpoint_spec(item):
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


def check_forecasters(forecasters: dict[str, str]) -> None:
    """Every spec is a checkpoint file or a name the forecaster registry knows.

    Raises:
        FileNotFoundError: for a checkpoint path that is no file.
        ValueError: for a name the registry does not know, naming the known ones.
    """
    from manicast.forecast.registry import forecaster_names

    known = forecaster_names()
    for name, spec in forecasters.items():
        if is_checkpoint_spec(spec):
            if not Path(spec).is_file():
                raise FileNotFoundError(f"{spec}: forecaster {name!r}: no such checkpoint file")
        elif spec.lower() not in known:
            raise ValueError(
                f"--forecasters: {name!r}: unknown forecaster {spec!r}; registered: {', '.join(known)} "
                "(or give a checkpoint path)"
            )


def closed_loop_config(args: argparse.Namespace) -> ClosedLoopConfig:
    """The closed-loop config of the flags: the sugar flags first, then every ``--set``.

    Raises:
        ValueError: for an unknown key or a bad value (named).
    """
    from manicast.config_overrides import apply_flags
    from manicast.sim.rollout import ClosedLoopConfig

    sugar = {
        "mpc.mppi.num_particles": args.particles,
        "mpc.mppi.seed": args.seed,
        "mpc.device": args.device,
        "calibrations": tuple(str(c) for c in args.calibration),
        "alpha": args.alpha,
        "adaptive": args.adaptive,
        "aci_gamma": args.aci_gamma,
    }
    return apply_flags(ClosedLoopConfig(), sugar, args.set)


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    """Add ``eval plan`` to the ``eval`` group."""
    p = groups["eval"].add_parser(
        "plan",
        help="closed-loop planning metrics (stop/restart time, goal detection, ..., Table 2)",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument("--data", required=True, type=Path, help="CoMaD-format data directory")
    p.add_argument("--task", required=True, choices=TASK_CLI_NAMES, help="the task")
    p.add_argument(
        "--forecasters",
        type=parse_forecasters,
        default=parse_forecasters("cur,fut,cvm,worst"),
        help="comma-separated registered forecasters (cur, fut, cvm, worst, ...), checkpoint paths or "
        "NAME=SPEC (default cur,fut,cvm,worst)",
    )
    p.add_argument("--out", type=Path, default=None, help="output directory (default runs/eval_plan/<time>)")
    p.add_argument("--split", default="test", choices=("train", "val", "test"), help="episodes to replay")
    p.add_argument(
        "--particles", type=int, default=None, help="MPPI particles (mpc.mppi.num_particles; default 500)"
    )
    p.add_argument(
        "--segments",
        choices=("episode", "events"),
        default="episode",
        help="simulate whole episodes (default) or only around each interaction (faster)",
    )
    p.add_argument("--jobs", type=int, default=1, help="parallel closed-loop processes (default 1)")
    p.add_argument(
        "--seed", type=int, default=None, help="seed of the MPC sampling (mpc.mppi.seed; default 0)"
    )
    p.add_argument(
        "--device",
        default=None,
        type=check_device,
        help="planner device: cpu (default), cuda, cuda:N or auto (mpc.device)",
    )
    p.add_argument(
        "--calibration", nargs="+", type=Path, default=(), metavar="DIR", help="manicast calibrate outputs"
    )
    p.add_argument("--alpha", type=float, default=None, help="miss level of the inflated capsules, e.g. 0.1")
    p.add_argument(
        "--adaptive", action="store_true", help="adaptive conformal inference (Gibbs & Candes 2021)"
    )
    p.add_argument("--aci-gamma", type=float, default=None, help="ACI step size (default 0.05)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="set any closed-loop config field, e.g. mpc.costs.human_collision.weight=5000 (repeatable)",
    )
    p.add_argument("--json", action="store_true", help="print the table as one JSON object")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Run the closed loops, write the table; returns the exit code."""
    from manicast.conventions import canonical_task
    from manicast.data.comad import read_comad_directory
    from manicast.report.tables import planning_csv, planning_markdown
    from manicast.sim.evaluate import PlanEvalConfig, planning_table, run_planning

    task = canonical_task(args.task)
    forecasters = dict(args.forecasters)
    if "cur" not in forecasters:
        forecasters = {"cur": "cur", **forecasters}
    check_forecasters(forecasters)
    if args.alpha is not None and not args.calibration:
        raise ValueError("--alpha needs --calibration DIR (a manicast calibrate output)")
    closed_loop = closed_loop_config(args)
    for path in closed_loop.calibrations:
        if not Path(path).exists():
            raise FileNotFoundError(f"{path}: --calibration: no such directory")
    if args.out is not None:
        check_run_dir(args.out)
    episodes = [e for e in read_comad_directory(args.data, splits=(args.split,), tasks=(task,))]
    config = PlanEvalConfig(closed_loop=closed_loop, segments=args.segments, jobs=args.jobs)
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
        "overrides": list(args.set),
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
