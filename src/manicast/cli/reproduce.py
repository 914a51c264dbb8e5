"""``manicast reproduce``: data, the trained family, evaluation, ``report.md`` and ``results.json``.

Usage::

    manicast reproduce --quick --seed 7        # CoMaD-scale data, 3 training seeds, quick training
    manicast reproduce --quick --base base.pt  # fine-tune the family from a given Base as well
    manicast reproduce --out runs/paper        # the paper's settings (hours on a CPU)
    manicast reproduce --quick --set mpc.costs.human_collision.weight=5000   # any closed-loop field
    manicast reproduce --quick --alpha 0.1     # + conformal coverage and risk-bounded planning
    manicast reproduce --quick --corpus bandai/dataset-1 bandai/dataset-2 cmu/01 --real-eval cmu/03
    manicast reproduce --from plan --out OUT   # rerun closed loops, figures, report on OUT's checkpoints

See :mod:`manicast.reproduce` for the stages and what each profile means. ``--set KEY=VALUE``
(repeatable) sets any field of the closed loops' :class:`~manicast.sim.rollout.ClosedLoopConfig`
after the profile's (see :mod:`manicast.config_overrides`); the report lists it as a deviation.
``--alpha 0.1[,0.2,...]`` (off by default) calibrates CUR, CVM and the family's first-seed models
(split conformal on the ``val`` split), adds their coverage on ``test`` and plans table setting and
stirring at each level beside the plain runs (``docs/conformal.md``, "In reproduce");
``--adaptive`` plans with adaptive conformal inference at each level as well.
``--corpus DIR ...`` pre-trains Base on real corpora as they come (BVH in any known convention, CMU
ASF/AMC, AMASS, ...) instead of the generated corpus (``--with-generated``: on both together);
``--real-eval DIR ...`` adds the report's real-motion section on those held-out recordings (per
regime and per recording, CUR and CVM beside the family and, with ``--base``, the given family).
Without them the run is the embedded one, unchanged.
``--from STAGE --out OUT`` reruns an earlier run ``OUT`` from that stage (``data``, ``train``,
``forecast``, ``plan``, ``risk``, ``figures``, ``report``): the stages before it are read back from
``OUT/stages/`` (the profile, ``--base`` and real motion are the run's own; ``--set`` may change
from ``plan`` on, ``--alpha`` from ``risk`` on), the outputs of the stages rerun are moved to
``OUT/superseded/<k>/``, and the report says which stages were reused (``docs/reproduce.md``).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path


def _alphas(text: str) -> tuple[float, ...]:
    from manicast.forecast.conformal import parse_alphas

    try:
        return parse_alphas(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    """Add the top-level ``reproduce`` command."""
    p = groups[""].add_parser(
        "reproduce",
        help="reproduce the paper's tables and figures end to end (data, training, evaluation, report)",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="the quick profile: CoMaD-scale data, quick training, 3 seeds, 128 particles (budget 20 min "
        "on 2 idle cores)",
    )
    p.add_argument("--out", type=Path, default=None, help="output directory (default runs/reproduce/<time>)")
    p.add_argument(
        "--jobs", type=int, default=None, help="parallel training and closed-loop processes (default 2)"
    )
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help="seed of the data, the first training seed and the MPC (default 0)",
    )
    p.add_argument("--seeds", type=int, default=None, help="training seeds per learned model (default 3)")
    p.add_argument(
        "--base",
        type=Path,
        default=None,
        help="a Base checkpoint (ours or an imported release one): the fine-tunes are trained from it as "
        "well as from our Base, and the report shows both families side by side (columns given:...) on "
        "every table; --quick trains the given family with the first seed only",
    )
    p.add_argument("--no-controls", action="store_true", help="leave out the two ManiCast controls")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="set any closed-loop config field, e.g. mpc.costs.human_collision.weight=5000 (repeatable)",
    )
    p.add_argument(
        "--alpha",
        type=_alphas,
        default=(),
        metavar="A[,A...]",
        help="calibrated uncertainty (off by default): calibrate CUR, CVM and the family on val, report "
        "coverage on test and plan table setting and stirring with risk bounds at these miss levels",
    )
    p.add_argument(
        "--adaptive",
        action="store_true",
        help="with --alpha: also plan with adaptive conformal inference (Gibbs & Candes 2021) at each level",
    )
    p.add_argument(
        "--conformal-score",
        choices=("absolute", "normalized"),
        default=None,
        help="with --alpha: the conformal score (default absolute; normalized scales each radius by the "
        "partner's observed motion, docs/conformal.md)",
    )
    p.add_argument(
        "--corpus",
        nargs="+",
        default=[],
        metavar="DIR",
        help="pre-train Base on these real corpora (as they come) instead of the generated corpus",
    )
    p.add_argument(
        "--with-generated",
        action="store_true",
        help="with --corpus: pre-train Base on the real corpora and the generated corpus together",
    )
    p.add_argument(
        "--real-eval",
        nargs="+",
        default=[],
        metavar="DIR",
        help="held-out real recordings: the report's real-motion section (per regime and recording)",
    )
    p.add_argument(
        "--from",
        dest="start",
        choices=("data", "train", "forecast", "plan", "risk", "figures", "report"),
        default=None,
        metavar="STAGE",
        help="rerun the run in --out from this stage (data, train, forecast, plan, risk, figures, report), "
        "reusing the earlier stages' outputs (e.g. --from plan reuses the trained checkpoints)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Run the pipeline; returns the exit code."""
    from manicast.reproduce import PROFILES, RealMotion, reproduce

    if args.start not in (None, "data"):
        return _rerun(args)
    profile = PROFILES["quick" if args.quick else "full"]
    changes = {
        k: v for k, v in (("jobs", args.jobs), ("seed", args.seed), ("seeds", args.seeds)) if v is not None
    }
    for name in ("jobs", "seeds"):
        if changes.get(name, 1) < 1:
            raise ValueError(f"--{name} must be >= 1 (got {changes[name]})")
    if args.no_controls:
        changes["controls"] = False
    if args.conformal_score is not None:
        changes["risk_score"] = args.conformal_score
    profile = dataclasses.replace(profile, **changes)
    from manicast.reproduce import plan_config
    from manicast.rundirs import new_run_dir

    plan_config(profile, args.set)  # a bad --set is an error before the run directory is made
    if (args.adaptive or args.conformal_score) and not args.alpha:
        raise ValueError("--adaptive and --conformal-score need --alpha (the levels to plan with)")
    real = RealMotion(
        corpus=tuple(str(c) for c in args.corpus),
        with_generated=args.with_generated,
        evaluate=tuple(str(c) for c in args.real_eval),
    )
    real.check()  # before the run directory is made

    out = new_run_dir(args.out, "reproduce")
    print(f"manicast reproduce ({profile.describe()}) -> {out}")
    result = reproduce(
        out,
        profile,
        progress=not args.no_progress,
        base=args.base,
        overrides=args.set,
        alphas=args.alpha,
        adaptive=args.adaptive,
        real=real,
    )
    total = sum(result.timings_s.values())
    print(f"report: {result.report}; results: {result.results} ({total / 60:.1f} min)")
    return 0


def _rerun(args: argparse.Namespace) -> int:
    """``--from STAGE``: continue the run in ``--out`` from that stage."""
    from manicast.reproduce import reproduce

    if args.out is None:
        raise ValueError(f"--from {args.start} needs --out: the run directory to rerun")
    fixed = [
        name
        for name in ("quick", "base", "corpus", "with_generated", "real_eval", "no_controls")
        if getattr(args, name)
    ]
    fixed += [
        name for name in ("jobs", "seed", "seeds", "conformal_score") if getattr(args, name) is not None
    ]
    if fixed:
        raise ValueError(
            f"--from {args.start}: --{', --'.join(n.replace('_', '-') for n in fixed)} are the run's own "
            f"(read from {args.out}/stages/inputs.json): leave them out"
        )
    print(f"manicast reproduce --from {args.start} -> {args.out}")
    result = reproduce(
        args.out,
        None,
        progress=not args.no_progress,
        overrides=args.set,
        alphas=args.alpha,
        adaptive=args.adaptive,
        start=args.start,
    )
    total = sum(result.timings_s.values())
    print(
        f"report: {result.report}; results: {result.results} ({total / 60:.1f} min, reused stages included)"
    )
    return 0
