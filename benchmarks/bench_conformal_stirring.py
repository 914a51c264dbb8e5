"""Benchmark: what stirring's inflated trigger costs and gains (stop time, false detections).

Usage::

    python benchmarks/bench_conformal_stirring.py --data DIR --calibration CAL_DIR --alpha 0.1 \
        --split test --particles 32 --out runs/bench_conformal_stirring

Closed-loop reactive stirring (``--segments events``: every reach into the pot, 2.5 s either side)
with each forecaster (``--forecasters``, default ``cur,cvm``) three ways, on the same segments:

* ``plain``: the point forecast, the paper's planner and trigger;
* ``inflated``: capsules inflated by the split-conformal radii at ``--alpha``, trigger on the point
  forecast (the default of risk-bounded planning);
* ``inflated+trigger``: the same, and the trigger reads the inflated wrists
  (``StirringScene(inflated_trigger=True)``: rest once a wrist's calibrated ball reaches the pot).

The mode (rest or stir) depends on the forecast alone, not on the arm, so few particles
(``--particles``) give the same stop and restart times and false detections as the paper's 500.
Prints one planning table per configuration (stop-time gain, restart-time gain, false detection
rate) and writes them to ``--out/tables.json``. ``--only inflated+trigger`` runs the named
configurations alone. A calibration with normalised scores (``manicast calibrate --score normalized``)
gives each forecast its own radii ``q * sigma(history)``, the trigger included.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from manicast.config_overrides import apply_values
from manicast.data.io import read_episodes
from manicast.report.tables import planning_markdown
from manicast.sim.evaluate import PlanEvalConfig, planning_table, run_planning
from manicast.sim.rollout import ClosedLoopConfig
from manicast.tasks.stirring import StirringScene


def configurations(args: argparse.Namespace) -> dict[str, PlanEvalConfig]:
    """The three evaluation configurations (see the module docstring)."""
    base = apply_values(ClosedLoopConfig(threads=1), {"mpc.mppi.num_particles": args.particles})
    risk = dataclasses.replace(base, calibrations=tuple(str(c) for c in args.calibration), alpha=args.alpha)
    trigger = {"reactive_stirring": StirringScene(inflated_trigger=True)}
    common = {"segments": "events", "jobs": args.jobs}
    return {
        "plain": PlanEvalConfig(closed_loop=base, **common),
        "inflated": PlanEvalConfig(closed_loop=risk, **common),
        "inflated+trigger": PlanEvalConfig(closed_loop=risk, scenes=trigger, **common),
    }


def main() -> None:
    """Run the three configurations and print their tables."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, required=True, help="CoMaD-format data directory")
    p.add_argument("--calibration", type=Path, nargs="+", required=True, help="manicast calibrate outputs")
    p.add_argument("--alpha", type=float, default=0.1, help="miss level (0.1)")
    p.add_argument("--split", default="test", help="episodes to replay (test)")
    p.add_argument("--forecasters", default="cur,cvm", help="comma-separated (cur,cvm)")
    p.add_argument("--particles", type=int, default=32, help="MPPI particles (32)")
    p.add_argument("--jobs", type=int, default=1, help="parallel processes (1)")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--only", default=None, help="comma-separated configurations to run (default: all three)")
    args = p.parse_args()
    episodes = [
        e
        for e in read_episodes(args.data)
        if e.task == "reactive_stirring" and e.metadata.get("split") in args.split.split(",")
    ]
    names = [n.strip() for n in args.forecasters.split(",") if n.strip()]
    args.out.mkdir(parents=True, exist_ok=True)
    tables = {}
    chosen = configurations(args)
    if args.only is not None:
        wanted = [c.strip() for c in args.only.split(",") if c.strip()]
        unknown = sorted(set(wanted) - set(chosen))
        if unknown:
            raise SystemExit(f"--only: unknown configurations {unknown} (choose from {sorted(chosen)})")
        chosen = {k: v for k, v in chosen.items() if k in wanted}
    for label, config in chosen.items():
        recordings = run_planning(episodes, "stirring", {n: n for n in names}, config)
        table = planning_table("stirring", recordings, config)
        tables[label] = table.to_dict()
        print(f"## {label} ({len(episodes)} episodes, split {args.split}, {args.particles} particles)")
        print(planning_markdown(table, title=False))
    (args.out / "tables.json").write_text(json.dumps(tables, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
