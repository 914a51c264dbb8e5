"""``manicast bench mpc``: time of one full MPC step vs pytorch_kinematics FK and pytorch_mppi.

Usage::

    manicast bench mpc [--json] [--particles 500] [--horizon 30] [--steps 40] [--warmup 10]
        [--no-human] [--no-baselines] [--converge-seconds 4] [--threads 1] [--seed 0]
        [--rollout auto|fused|torch] [--rollout-threads 1] [--no-reference] [--full-gc]

The baselines need pytorch_kinematics, pytorch_mppi and pybullet (the ``bench`` extra, also in
``dev``); on a plain install without them the command says what to install and times ours only.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    """Add ``bench mpc`` to the ``bench`` group."""
    p = groups["bench"].add_parser(
        "mpc",
        help="one full MPC step vs pytorch_kinematics FK and a pytorch_mppi step",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--particles", type=int, default=500, help="K, sampled plans (default 500)")
    p.add_argument("--horizon", type=int, default=30, help="H, steps per plan (default 30)")
    p.add_argument("--steps", type=int, default=40, help="timed steps per controller (default 40)")
    p.add_argument("--warmup", type=int, default=10, help="untimed steps first (default 10)")
    p.add_argument("--no-human", action="store_true", help="leave the human-collision term out")
    p.add_argument("--no-baselines", action="store_true", help="skip pytorch_kinematics and pytorch_mppi")
    p.add_argument(
        "--converge-seconds",
        type=float,
        default=4.0,
        help="simulated-time budget of the convergence runs; 0 skips them (default 4)",
    )
    p.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch CPU threads; 0 keeps torch's default (default 1: on a shared CPU, small "
        "multi-threaded ops time thread contention, not work)",
    )
    p.add_argument("--seed", type=int, default=0, help="sampling seed (default 0)")
    p.add_argument(
        "--rollout",
        choices=("auto", "fused", "torch"),
        default="auto",
        help="our rollout: fused numba kernels, the reference torch one, or auto (fused on the "
        "CPU when numba is installed; default)",
    )
    p.add_argument(
        "--rollout-threads",
        type=int,
        default=1,
        help="threads the fused rollout splits a step's kinematics and costs over (same results; "
        "above 1, one thread is timed beside it; default 1)",
    )
    p.add_argument(
        "--full-gc",
        action="store_true",
        help="time under Python's default garbage collection (default: as the live runtime, the "
        "objects frozen at the start and full collections deferred to the end)",
    )
    p.add_argument(
        "--no-reference",
        action="store_true",
        help="do not also time the reference torch rollout (timed by default when ours is fused)",
    )
    p.set_defaults(handler=run)


def _ms(entry: dict[str, float]) -> str:
    return f"median {entry['median']:8.2f} ms   p99 {entry['p99']:8.2f} ms"


def _reached(entry: dict) -> str:
    if entry["reached_s"] is None:
        return (
            f"not within {entry['budget_s']:.1f} s (final error {entry['final_error_m'] * 100:.1f} "
            f"cm), wall {entry['wall_s']:.1f} s"
        )
    return f"{entry['reached_s']:.2f} s simulated, wall {entry['wall_s']:.1f} s"


#: Import name -> distribution of what the baselines need (the ``bench`` and ``dev`` extras).
BASELINE_PACKAGES: dict[str, str] = {
    "pytorch_kinematics": "pytorch_kinematics",
    "pytorch_mppi": "pytorch_mppi",
    "pybullet_data": "pybullet",
}


def missing_baseline_packages() -> list[str]:
    """Distributions the baselines need that cannot be imported here (empty when all are present)."""
    missing = []
    for module, dist in BASELINE_PACKAGES.items():
        try:
            importlib.import_module(module)
        except ImportError:
            missing.append(dist)
    return missing


def _print_timings(result: dict) -> None:
    """The step timings of a :func:`~manicast.planner.bench.bench_mpc` result, one line each."""
    k, h = result["particles"], result["horizon"]
    print(f"ours: full ArmMPC.command()            {_ms(result['mpc_step_ms'])}")
    if "mpc_step_alone_ms" in result:
        print(f"ours, its own steps in a row           {_ms(result['mpc_step_alone_ms'])}")
    if "mpc_step_serial_ms" in result:
        print(f"ours, one rollout thread               {_ms(result['mpc_step_serial_ms'])}")
        threads = result["rollout_threads"]
        print(f"ratio (median): ours ({threads} rollout threads) / one = {result['ratio_to_serial']:.2f}")
        print(f"one rollout thread, its own steps      {_ms(result['mpc_step_serial_alone_ms'])}")
        print(f"ratio (median), each alone: ours / one = {result['ratio_alone_to_serial']:.2f}")
    if "mpc_step_reference_ms" in result:
        print(f"ours, reference torch rollout          {_ms(result['mpc_step_reference_ms'])}")
        print(f"ratio (median): ours / reference = {result['ratio_to_reference']:.2f}")
    if "pytorch_kinematics_fk_ms" in result:
        print(f"pytorch_kinematics FK alone ({k * h:6d})   {_ms(result['pytorch_kinematics_fk_ms'])}")
        print(f"pytorch_mppi command() + pk FK         {_ms(result['pytorch_mppi_step_ms'])}")
        print(
            f"ratios (median): ours / pk FK = {result['ratio_to_pytorch_kinematics_fk']:.2f}   "
            f"ours / pytorch_mppi = {result['ratio_to_pytorch_mppi']:.2f}"
        )


def run(args: argparse.Namespace) -> int:
    """Run the benchmark and print it; returns the exit code."""
    from manicast.planner.bench import BenchConfig, bench_mpc

    for name in ("particles", "horizon", "steps"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name}={getattr(args, name)}: must be >= 1")
    if not args.no_baselines:
        missing = missing_baseline_packages()
        if missing:
            print(
                f"manicast bench mpc: baselines skipped: {', '.join(missing)} not installed (install "
                f'them with: pip install -c constraints.txt -e ".[bench]", or pip install '
                f"{' '.join(missing)}); timing ours only",
                file=sys.stderr,
            )
            args.no_baselines = True
    config = BenchConfig(
        particles=args.particles,
        horizon=args.horizon,
        steps=args.steps,
        warmup=max(0, args.warmup),
        human=not args.no_human,
        baselines=not args.no_baselines,
        converge_seconds=max(0.0, args.converge_seconds),
        seed=args.seed,
        threads=max(0, args.threads),
        rollout=args.rollout,
        rollout_threads=args.rollout_threads,
        reference=not args.no_reference,
        defer_full_gc=not args.full_gc,
    )
    result = bench_mpc(config)
    if args.json:
        print(json.dumps(result))
        return 0
    k, h = result["particles"], result["horizon"]
    human = "with" if result["human"] else "without"
    print(
        f"MPC step, K={k} particles x H={h} steps = {k * h} configurations, {human} the human "
        f"term, {result['threads']} torch thread(s), {result['rollout_threads']} rollout thread(s), "
        f"{result['device']}, {result['rollout']}"
    )
    _print_timings(result)
    print(
        "profile of one step (median ms): "
        + ", ".join(f"{name} {ms:.2f}" for name, ms in result["profile_ms"].items())
    )
    if "profile_reference_ms" in result:
        print(
            "profile of one reference step (median ms): "
            + ", ".join(f"{name} {ms:.2f}" for name, ms in result["profile_reference_ms"].items())
        )
    if "risk_bounded" in result and "ratio" in result["risk_bounded"]:
        rb = result["risk_bounded"]
        print(
            f"human term, calibrated radii ({rb['capsules'][1]} capsules) / plain ({rb['capsules'][0]}): "
            f"ratio {rb['ratio']:.2f} (median {rb['inflated_ms']['median']:.3f} / "
            f"{rb['plain_ms']['median']:.3f} ms)"
        )
    if "converge" in result:
        conv = result["converge"]
        print(f"reach to 1 cm, ours:         {_reached(conv['ours'])}")
        if "pytorch_mppi" in conv:
            print(f"reach to 1 cm, pytorch_mppi: {_reached(conv['pytorch_mppi'])}")
    return 0
