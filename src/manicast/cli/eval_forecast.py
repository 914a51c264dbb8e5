"""``manicast eval forecast``: the paper's Table 1 for baselines and trained checkpoints.

Usage::

    manicast eval forecast --data DIR [DIR ...] [--checkpoints CKPT ...] [--baselines cur,cvm] [--out DIR]
        [--ensemble CKPT CKPT ...] [--by recording regime] [--json]

``--data`` is a CoMaD-format directory (its ``test`` split is evaluated, per task) or a motion corpus
(CMU ASF/AMC, AMASS, BVH as it comes; all windows), or several of them read as one. Writes
``table.md``, ``table.csv``, ``results.json``, ``horizon.png`` and ``config.json`` into ``--out``
(default ``runs/eval_forecast/<timestamp>``); an ``--out`` that holds files is refused (no run
overwrites another). ``--by regime`` adds the groups ``regime:locomotion`` and ``regime:in_place``
(the partner's waist speed over the window, :mod:`manicast.data.regimes`) with the same episode-
bootstrap intervals as the pooled rows, and each model's all-joints FDE against CUR per regime
(paired, with its interval); ``--by recording`` adds a row per recording (file or trial; its mean
errors, windows and locomotion share) to ``table.md``, ``recordings.csv`` and ``results.json``.
``--json`` prints ``{model: {metric: mm}}`` of the pooled rows; what was asked beyond them is under
each model: ``"coverage"`` (``--calibration``), ``"regimes"``, ``"vs_cur"`` and ``"recordings"``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from manicast.cli.data_options import add_read_options, read_options
from manicast.data.windows import HEADINGS, WindowConfig
from manicast.rundirs import check_run_dir, new_run_dir


def _names(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    """Add ``eval forecast`` to the ``eval`` group."""
    p = groups["eval"].add_parser(
        "forecast",
        help="forecasting metrics (ADE/FDE, Table 1) of baselines and checkpoints",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument(
        "--data",
        required=True,
        nargs="+",
        type=Path,
        metavar="DIR",
        help="CoMaD-format directory or CMU/AMASS/BVH corpus; several are evaluated as one",
    )
    p.add_argument(
        "--by",
        nargs="+",
        default=[],
        choices=("recording", "regime"),
        help="also per recording (a row per file or trial) and/or per regime (locomotion vs in place)",
    )
    add_read_options(p)
    p.add_argument(
        "--checkpoints", nargs="*", default=[], type=Path, metavar="CKPT", help="trained checkpoints"
    )
    p.add_argument(
        "--ensemble",
        nargs="+",
        action="append",
        default=[],
        type=Path,
        metavar="CKPT",
        help="checkpoints forecasting as one model, their mean (a deep ensemble; repeat for another)",
    )
    p.add_argument(
        "--baselines", default="cur,cvm", type=_names, help="comma-separated: cur, cvm, fut ('' for none)"
    )
    p.add_argument(
        "--out", type=Path, default=None, help="output directory (default runs/eval_forecast/<time>)"
    )
    p.add_argument(
        "--heading",
        choices=HEADINGS,
        default=None,
        help="local frame of the checkpoints (default: each checkpoint's own setting)",
    )
    p.add_argument("--split", default="test", choices=("train", "val", "test", "all"), help="CoMaD split")
    p.add_argument("--tasks", type=_names, default=None, help="tasks to evaluate, e.g. stirring,handover")
    p.add_argument("--stride", type=int, default=1, help="model frames between window starts (default 1)")
    p.add_argument("--fast", action="store_true", help="run checkpoints through the fast inference path")
    p.add_argument("--json", action="store_true", help="print {model: {metric: value_mm}} as one JSON object")
    p.add_argument(
        "--calibration", nargs="+", type=Path, default=None, metavar="DIR", help="manicast calibrate outputs"
    )
    p.add_argument("--coverage", default=None, help="miss levels to check coverage of, e.g. 0.05,0.1,0.2")
    p.add_argument(
        "--bootstrap",
        type=int,
        default=2000,
        help="episode-bootstrap resamples of the 95 %% intervals (0: standard errors only; default 2000)",
    )
    p.add_argument(
        "--pool",
        action="store_true",
        help="checkpoints of the same name (seeds of one recipe) are one model: errors averaged over them",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Evaluate and write the report; returns the exit code."""
    from manicast.forecast.checkpoint import expected_for_windows
    from manicast.forecast.ensemble import load_ensemble
    from manicast.forecast.evaluate import ALL, evaluate, load_eval_data, regime_groups, write_report
    from manicast.forecast.metrics import BootstrapConfig
    from manicast.forecast.registry import load_forecaster, make_forecaster

    if args.stride < 1:
        raise ValueError(f"--stride must be >= 1 (got {args.stride})")
    if args.coverage and not args.calibration:
        raise ValueError("--coverage needs --calibration DIR (a manicast calibrate output)")
    if args.bootstrap < 0:
        raise ValueError(f"--bootstrap must be >= 0 (got {args.bootstrap})")
    if not args.baselines and not args.checkpoints and not args.ensemble:
        raise ValueError("nothing to evaluate: give --baselines and/or --checkpoints")
    if "worst" in args.baselines:
        raise ValueError(
            "--baselines: 'worst' is an occupancy (two arm-length spheres), not a pose forecast; it has no "
            "ADE/FDE (the paper leaves it out of Table 1)"
        )
    if args.out is not None:
        check_run_dir(args.out)
    for ckpt in [*args.checkpoints, *(c for group in args.ensemble for c in group)]:
        if not ckpt.is_file():
            raise FileNotFoundError(f"{ckpt}: no such checkpoint file")
    data = load_eval_data(
        args.data, split=args.split, tasks=args.tasks, stride=args.stride, read_options=read_options(args)
    )
    windows = data.windows
    groups = regime_groups(windows, data.episodes) if args.by else {}
    forecasters = [make_forecaster(b, **({"windows": windows} if b == "fut" else {})) for b in args.baselines]
    expected = expected_for_windows(WindowConfig())
    forecasters += [
        load_forecaster(ckpt, fast=args.fast, heading=args.heading, expected=expected)
        for ckpt in args.checkpoints
    ]
    forecasters += [
        load_ensemble(group, fast=args.fast, heading=args.heading, expected=expected)
        for group in args.ensemble
    ]
    result = evaluate(
        forecasters,
        windows,
        dataset=", ".join(str(d) for d in args.data),
        progress=not args.json,
        pool=args.pool,
        bootstrap=BootstrapConfig(resamples=args.bootstrap),
        groups=groups if "regime" in args.by else None,
    )
    out = new_run_dir(args.out, "eval_forecast")
    paths = write_report(result, out)
    extra = write_breakdowns(result, groups, args.by, paths)
    if args.calibration:
        from manicast.forecast import conformal

        levels = conformal.parse_alphas(args.coverage or "0.05,0.1,0.2")
        cals = conformal.load_calibrations(args.calibration)
        named = (
            [(f.name, f) for f in forecasters]  # pooled seeds: coverage per checkpoint
            if args.pool
            else list(zip(result.models, forecasters, strict=True))
        )
        coverage = conformal.evaluation_coverage(named, windows, cals, levels)
        extra["coverage"] = coverage
        stored = json.loads(paths["json"].read_text(encoding="utf-8"))
        paths["json"].write_text(json.dumps({**stored, "coverage": coverage}, indent=1), encoding="utf-8")
        with paths["markdown"].open("a", encoding="utf-8") as f:
            f.write("\n## Coverage of the conformal radii\n\n" + conformal.coverage_markdown(coverage))
    config = {
        "command": "eval forecast",
        "data": [str(d) for d in args.data],
        "by": args.by,
        "split": args.split,
        "tasks": args.tasks,
        "stride": args.stride,
        "heading_override": args.heading,
        "baselines": args.baselines,
        "checkpoints": [str(c) for c in args.checkpoints],
        "ensembles": [[str(c) for c in group] for group in args.ensemble],
        "headings": {f.name: getattr(f, "heading", "none") for f in forecasters},
        "fast": args.fast,
        "bootstrap_resamples": args.bootstrap,
        "pool": args.pool,
        "windows": len(windows),
        "transition_windows": windows.num_transition,
    }
    (Path(out) / "config.json").write_text(json.dumps(config, indent=1), encoding="utf-8")
    if args.json:
        print(json.dumps(json_summary(result.summary(ALL), extra)))
    else:
        print(result.to_markdown())
        print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0


def json_summary(summary: dict[str, dict[str, Any]], extra: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """``--json``'s object: ``{model: {metric: mm, <key>: extra[key][model], ...}}``.

    ``extra`` maps a key (``"coverage"``, ``"regimes"``, ``"vs_cur"``, ``"recordings"``) to its per-model
    results, as ``results.json`` holds them; a model without results under a key goes without it.
    """
    out: dict[str, Any] = {model: dict(metrics) for model, metrics in summary.items()}
    for key, by_model in extra.items():
        for model, value in by_model.items():
            if model in out:
                out[model][key] = value
    return out


def write_breakdowns(
    result: Any, groups: dict[str, Any], by: list[str], paths: dict[str, Path]
) -> dict[str, dict[str, Any]]:
    """Add the regime and recording breakdowns to ``results.json``, ``table.md`` and ``recordings.csv``.

    Returns:
        Per key (``"regimes"``, ``"vs_cur"``, ``"recordings"``) each model's results, for ``--json``.
    """
    from manicast.data.regimes import LOCOMOTION_MIN_SPEED_M_S
    from manicast.forecast.evaluate import REGIME_PREFIX
    from manicast.forecast.regime_report import recordings_csv, recordings_markdown, vs_cur, vs_cur_markdown

    extra: dict[str, dict[str, Any]] = {}
    stored = json.loads(paths["json"].read_text(encoding="utf-8"))
    md: list[str] = []
    if "regime" in by:
        regimes = [g for g in result.groups if g.startswith(REGIME_PREFIX)]
        extra["regimes"] = {
            m: {g.removeprefix(REGIME_PREFIX): result.summary(g)[m] for g in regimes} for m in result.models
        }
        stored["regimes"] = {
            "threshold_m_s": LOCOMOTION_MIN_SPEED_M_S,
            "speed": "net horizontal waist displacement over the window (history + future) / its duration",
            "provenance": "manicast.data.regimes (valley of the waist-speed distribution of real recordings)",
            "groups": {g.removeprefix(REGIME_PREFIX): result.counts[g] for g in regimes},
        }
        if "cur" in result.models:
            vs = vs_cur(result, regimes)
            extra["vs_cur"] = vs
            stored["vs_cur_all_joints_fde"] = vs
            md.append(vs_cur_markdown(vs, LOCOMOTION_MIN_SPEED_M_S))
    if "recording" in by:
        rows = result.by_recording()
        loco = groups[REGIME_PREFIX + "locomotion"]  # the regime masks are made for any --by
        for row, e in zip(rows, np.unique(result.episode), strict=True):
            row["locomotion_share"] = round(float(np.asarray(loco)[result.episode == e].mean()), 3)
        stored["recordings"] = rows
        extra["recordings"] = {m: {r["recording"]: r[m] for r in rows} for m in result.models}
        paths["recordings"] = paths["json"].parent / "recordings.csv"
        paths["recordings"].write_text(recordings_csv(rows, result.models), encoding="utf-8")
        md.append(recordings_markdown(rows, result.models))
    paths["json"].write_text(json.dumps(stored, indent=1), encoding="utf-8")
    if md:
        with paths["markdown"].open("a", encoding="utf-8") as f:
            f.write("\n" + "\n".join(md))
    return extra
