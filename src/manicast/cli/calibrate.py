"""``manicast calibrate``: split-conformal forecast radii of one forecaster on a calibration split.

Usage::

    manicast calibrate --data DIR --forecaster cvm --alpha 0.05,0.1,0.2 --out runs/calibration/cvm
    manicast calibrate --data DIR --forecaster runs/manicast/best.pt --split val --stride 1
    manicast calibrate --data DIR --forecaster cvm --out DIR --check OTHER_DATA_DIR

``--data`` is a CoMaD-format directory (its ``--split``, default ``val``, is the calibration set:
episodes disjoint from the ``test`` split that ``eval forecast`` and ``eval plan`` use) or a motion
corpus without splits (all windows). ``--forecaster`` is ``cur``, ``cvm`` or a checkpoint path.
The two hand tips (wrist + ``--hand-length`` along the forearm, the far ends of the planner's hand
capsules; default the robot's ``HumanBodyConfig.hand_length``) are calibrated after the seven joints
unless ``--no-hand-tips``. ``--score normalized`` divides each error by a scale computed from the
observed history (locally weighted split conformal: radii ``q * sigma(history)``, small while the
partner is still; the default ``absolute`` is the plain L2 error). Writes ``calibration.json`` (what
it was calibrated on, counts, radii
summary), ``radii.npz`` (the arrays, metres) and ``config.json`` into ``--out`` (default
``runs/calibrate/<UTC timestamp>``; an ``--out`` that holds files is refused: no run overwrites
another); see
:mod:`manicast.forecast.conformal` for the method. ``--check DIR ...`` also measures, on each other
data set (e.g. real motion), split conformal's coverage and the online methods' long-run coverage
(windows replayed in time order, each truth arriving 1 s later, or each horizon step's as it exists
with ``--feedback per_step``) into ``check.json``: ACI at each ``--gamma`` and quantile tracking
(conformal PID's P term) at each ``--quantile-step``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
from pathlib import Path
from typing import Any

from manicast.forecast.conformal import FEEDBACK, QUANTILE_STEP, SCORES, Calibration, parse_alphas
from manicast.forecast.protocol import Forecaster
from manicast.rundirs import check_run_dir, new_run_dir


def _alphas(text: str) -> tuple[float, ...]:
    try:
        return parse_alphas(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    """Add the top-level ``calibrate`` command."""
    p = groups[""].add_parser(
        "calibrate",
        help="conformal forecast radii per horizon step and joint (calibrated uncertainty)",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument("--data", required=True, type=Path, help="CoMaD-format directory or motion corpus")
    p.add_argument("--forecaster", required=True, help="cur, cvm or a checkpoint path")
    p.add_argument(
        "--alpha", type=_alphas, default=(0.05, 0.1, 0.2), help="miss levels, e.g. 0.05,0.1,0.2 (default)"
    )
    p.add_argument(
        "--split", default="val", choices=("train", "val", "test", "all"), help="calibration split (val)"
    )
    p.add_argument("--tasks", default=None, help="tasks to calibrate on, e.g. stirring,handover (all)")
    p.add_argument("--stride", type=int, default=1, help="model frames between window starts (default 1)")
    p.add_argument("--out", type=Path, default=None, help="output directory (default runs/calibrate/<time>)")
    p.add_argument(
        "--check", nargs="+", type=Path, default=(), metavar="DIR", help="data to check coverage on"
    )
    p.add_argument(
        "--gamma",
        default="0.005,0.05",
        help="ACI step sizes of --check (default 0.005,0.05: G&C's and faster)",
    )
    p.add_argument(
        "--quantile-step",
        default="",
        help="quantile tracking (conformal PID's P term) steps of --check, fractions of each "
        f"element's largest calibration score, e.g. {QUANTILE_STEP:g} (default: none)",
    )
    p.add_argument(
        "--feedback",
        default="horizon",
        help="how truths reach the online methods of --check: horizon (each forecast's whole truth "
        "1 s late, default), per_step (step h's truth (h+1)/25 s late), or both: horizon,per_step",
    )
    p.add_argument(
        "--hand-length",
        type=float,
        default=None,
        help="hand length of the calibrated hand tips, metres (default: the planner's, 0.12)",
    )
    p.add_argument("--no-hand-tips", action="store_true", help="calibrate the seven joints only")
    p.add_argument(
        "--score",
        choices=SCORES,
        default="absolute",
        help="nonconformity score: absolute (L2 error, default) or normalized (error / sigma(history))",
    )
    p.add_argument("--json", action="store_true", help="print the calibration summary as one JSON object")
    p.set_defaults(handler=run)


def _forecaster(spec: str) -> Forecaster:
    """The forecaster to calibrate: ``cur``, ``cvm`` or a checkpoint path (``--forecaster``)."""
    from manicast.data.windows import WindowConfig
    from manicast.forecast.registry import load_forecaster, make_forecaster

    if spec.lower() in ("fut", "worst"):
        raise ValueError(
            f"--forecaster: {spec!r} cannot be calibrated (FUT is the recorded future, WORST an occupancy)"
        )
    path = Path(spec)
    if path.suffix or path.exists():
        if not path.is_file():
            raise FileNotFoundError(f"{path}: --forecaster: no such checkpoint file")
        from manicast.forecast.checkpoint import expected_for_windows

        return load_forecaster(path, expected=expected_for_windows(WindowConfig()))
    return make_forecaster(spec)


def _hand_length(args: argparse.Namespace) -> float | None:
    """Hand length of the calibrated hand tips in metres, or None (``--no-hand-tips``)."""
    from manicast.robot.human_model import HumanBodyConfig

    if args.no_hand_tips:
        return None
    hand = HumanBodyConfig().hand_length if args.hand_length is None else float(args.hand_length)
    if not hand >= 0:
        raise ValueError(f"--hand-length must be >= 0 metres (got {args.hand_length!r})")
    return hand


def _steps(text: str, flag: str, required: bool) -> list[float]:
    """Step sizes from ``"0.005,0.05"`` (each > 0); ``flag`` names the option in errors."""
    try:
        steps = [float(g) for g in text.split(",") if g.strip()]
    except ValueError:
        raise ValueError(f"{flag}: not a list of numbers (got {text!r})") from None
    if (required and not steps) or (steps and min(steps) <= 0):
        raise ValueError(f"{flag}: step sizes must be > 0 (got {text!r})")
    return steps


def _online_options(args: argparse.Namespace) -> tuple[list[float], list[float], list[str]]:
    """``--gamma``, ``--quantile-step`` and ``--feedback``, checked before any work."""
    gammas = _steps(args.gamma, "--gamma", required=True)
    steps = _steps(args.quantile_step, "--quantile-step", required=False)
    feedbacks = [f.strip() for f in args.feedback.split(",") if f.strip()]
    if not feedbacks or any(f not in FEEDBACK for f in feedbacks):
        raise ValueError(f"--feedback: give one or both of {', '.join(FEEDBACK)} (got {args.feedback!r})")
    return gammas, steps, feedbacks


def _checks(args: argparse.Namespace, forecaster: Forecaster, cal: Calibration, out: Path) -> dict[str, Any]:
    """``--check``: coverage of the calibration on other data sets, written to ``check.json``."""
    from manicast.forecast.conformal import check_calibration
    from manicast.forecast.evaluate import load_windows

    if not args.check:
        return {}
    gammas, steps, feedbacks = _online_options(args)
    checks = {
        str(d): check_calibration(
            forecaster,
            load_windows(d, split="all"),
            cal,
            gammas,
            quantile_steps=steps,
            feedbacks=feedbacks,
        )
        for d in args.check
    }
    (out / "check.json").write_text(json.dumps(checks, indent=1), encoding="utf-8")
    return checks


def _print_summary(
    args: argparse.Namespace, cal: Calibration, checks: dict[str, Any], paths: dict[str, Path]
) -> None:
    """The human-readable summary of a calibration and its checks."""
    from manicast.forecast.conformal import level_key

    g = cal.groups["all"]
    what = "windows" if cal.score == "absolute" else "windows (the quantile half; normalized scores)"
    print(
        f"calibrated {cal.forecaster} on {g.windows} {what} from {g.episodes} episodes "
        f"({args.data}, split {args.split}; {g.independent_windows} non-overlapping)"
    )
    for i, a in enumerate(cal.alphas):
        marginal, whole = g.mean_radii(i), g.mean_radii(i, "whole_horizon")
        tips = f", hand tips {marginal[-1, 7:].mean() * 100:.1f} cm" if cal.hand_length is not None else ""
        print(
            f"  alpha {level_key(a):>5}: radius at 1 s (mean over joints) "
            f"{marginal[-1, :7].mean() * 100:6.1f} cm marginal, "
            f"{whole[-1, :7].mean() * 100:6.1f} cm whole-horizon{tips}"
        )
    for data, check in checks.items():
        print(f"check on {data} ({check['windows']} windows, {check['tracks']} tracks): coverage %")
        for level, e in check["levels"].items():
            ada = ", ".join(f"ACI gamma {g} {100 * a['mean']:.1f}" for g, a in e["adaptive"].items())
            print(
                f"  alpha {level:>5}: nominal {100 * e['nominal']:.1f}, "
                f"split {100 * e['split']['mean']:.1f}" + (f", {ada}" if ada else "")
            )
            for name, o in e["online"].items():
                if not name.startswith("aci/horizon/"):  # printed above
                    bound = "none" if o["bound"] is None else f"{o['bound']:.3g}"
                    print(f"    {name}: {100 * o['mean']:.1f} ({o['truths']} truths, bound {bound})")
    print("wrote " + ", ".join(str(p) for p in paths.values()))


def run(args: argparse.Namespace) -> int:
    """Calibrate and write the files; returns the exit code."""
    from manicast.forecast.conformal import calibrate, level_key
    from manicast.forecast.evaluate import load_windows

    if args.stride < 1:
        raise ValueError(f"--stride must be >= 1 (got {args.stride})")
    hand = _hand_length(args)
    _online_options(args)  # bad step sizes or feedback are refused before any work
    spec = str(args.forecaster).strip()
    forecaster = _forecaster(spec)
    if args.out is not None:
        check_run_dir(args.out)  # refused before any work: no run overwrites another
    tasks = None if args.tasks is None else [t for t in args.tasks.split(",") if t.strip()]
    windows = load_windows(args.data, split=args.split, tasks=tasks, stride=args.stride)
    info = {
        "data": str(args.data),
        "split": args.split,
        "tasks": tasks,
        "forecaster_spec": spec,
        "created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
    }
    cal = calibrate(forecaster, windows, args.alpha, info, hand_length=hand, score=args.score)
    out = new_run_dir(args.out, "calibrate")
    paths = cal.save(out)
    config = {
        "command": "calibrate",
        **info,
        "alpha": [level_key(a) for a in args.alpha],
        "stride": args.stride,
        "hand_length_m": hand,
        "score": args.score,
    }
    (out / "config.json").write_text(json.dumps(config, indent=1), encoding="utf-8")
    checks = _checks(args, forecaster, cal, out)
    if args.json:
        summary = json.loads(paths["json"].read_text(encoding="utf-8"))
        print(json.dumps({**{k: v for k, v in summary.items() if k != "episodes"}, "check": checks}))
        return 0
    _print_summary(args, cal, checks, paths)
    return 0
