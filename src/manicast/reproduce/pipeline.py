"""The stages of ``reproduce`` in order, each run or read back from its record (``--from``).

:func:`reproduce` checks every argument before anything runs, then runs the stages of
:data:`~manicast.reproduce.records.STAGES` in order. Each stage's entry function returns a typed
record that is written to ``OUT/stages/<stage>.json``; with ``start`` (``--from``) the stages
before it are read back from those records in an existing run directory instead of run, and the
outputs of the stages rerun are moved aside to ``OUT/superseded/<k>/`` first (nothing a run wrote
is deleted).
"""

from __future__ import annotations

import logging
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from manicast.reproduce.profile import (
    CONTROLS,
    RealMotion,
    ReproduceProfile,
    check_alphas,
    check_base,
    checked_real,
    controls_supported,
    plan_config,
)
from manicast.reproduce.records import (
    RECORDS_DIR,
    STAGES,
    DataOutput,
    FiguresOutput,
    ForecastOutput,
    PlanOutput,
    ReportOutput,
    RiskOutput,
    RunInputs,
    TrainOutput,
    load_object,
    read_inputs,
    read_record,
    write_inputs,
    write_record,
)
from manicast.tasks.metrics.table import PlanningTable

logger = logging.getLogger(__name__)

#: Outputs of each stage moved aside before it is rerun (paths relative to the run directory).
STAGE_OUTPUTS: dict[str, tuple[str, ...]] = {
    "train": ("runs",),
    "forecast": ("forecast", "forecast-real"),
    "plan": ("plan",),
    "risk": ("conformal",),
    "figures": ("figures",),
    "report": ("report.md", "results.json", "timings.json", "config.json", "planning_*.csv"),
}


@dataclass
class ReproduceResult:
    """What a reproduction produced: the report, results.json, the tables and the stage timings (seconds)."""

    report: Path
    planning: dict[str, PlanningTable]
    forecast: dict[str, Any] | None
    timings_s: dict[str, float] = field(default_factory=dict)
    results: Path | None = None


def reproduce(
    out: str | Path,
    profile: ReproduceProfile | None,
    progress: bool = True,
    base: str | Path | None = None,
    overrides: Sequence[str] = (),
    alphas: Sequence[float] = (),
    adaptive: bool = False,
    real: RealMotion | None = None,
    start: str = "data",
) -> ReproduceResult:
    """Run the whole pipeline (see :mod:`manicast.reproduce`) into ``out``, or rerun it from a stage.

    Args:
        out: output directory; it must not already hold a run (no run overwrites another), unless
            ``start`` names a later stage: then it is the run to continue.
        profile: :data:`~manicast.reproduce.profile.PROFILES` ``["quick"]`` or ``["full"]`` (or a
            custom one); with ``start`` after ``"data"``, None (the run's own) or the run's own.
        progress: show progress bars.
        base: a Base checkpoint (ours or an imported release one) to fine-tune the family from
            instead of training Base here.
        overrides: ``KEY=VALUE`` fields of the closed loops' config, applied after the profile's
            (see :func:`~manicast.reproduce.profile.plan_config`); checked before anything runs.
        alphas: miss levels of calibrated uncertainty (issue 14; empty: off): after the plain
            planning, :func:`~manicast.reproduce.risk.run_conformal` calibrates, measures coverage and
            plans at each level; results.json and report.md gain its section.
        adaptive: with ``alphas``, also plan with adaptive conformal inference at each level.
        real: real motion (issue 21): Base pre-trained on real corpora (``real.corpus``, instead of or
            with the generated corpus) and the report's real-motion section on held-out real
            recordings (``real.evaluate``; results.json ``real_motion``). None: neither.
        start: the first stage run (:data:`~manicast.reproduce.records.STAGES`); the earlier ones are
            read back from ``out``'s records. ``overrides`` given replace the run's own from ``plan``
            on, ``alphas`` and ``adaptive`` from ``risk`` on (not given: the run's own); ``base`` and
            ``real`` are the run's own.

    Returns:
        The report and results.json paths, the planning tables, the forecasting results and the timings.

    Raises:
        ValueError: if ``out`` already holds files (a whole run) or holds no run's records (a rerun),
            for a bad override, or for a setting a rerun from ``start`` cannot change.
    """
    if start not in STAGES:
        raise ValueError(f"reproduce: unknown stage {start!r} (--from); expected one of {STAGES}")
    if start == "data":
        out_dir, inputs = _new_run(out, profile, base, overrides, alphas, adaptive, real)
        rerun = None
    else:
        out_dir, inputs = _continued_run(out, profile, base, overrides, alphas, adaptive, real, start)
        rerun = _move_aside(out_dir, start)
    write_inputs(out_dir, inputs)
    return _run_stages(out_dir, inputs, start, progress, rerun)


def _new_run(
    out: str | Path,
    profile: ReproduceProfile | None,
    base: str | Path | None,
    overrides: Sequence[str],
    alphas: Sequence[float],
    adaptive: bool,
    real: RealMotion | None,
) -> tuple[Path, RunInputs]:
    """A new run directory and the run's inputs, every argument checked before anything runs."""
    from manicast.rundirs import check_run_dir, new_run_dir

    if profile is None:
        raise ValueError("reproduce: a whole run needs a profile (PROFILES['quick'] or ['full'])")
    out_dir = check_run_dir(out)  # no run overwrites another (manicast.rundirs)
    plan_config(profile, tuple(overrides))  # a bad --set fails now, not after training
    levels = check_alphas(alphas, adaptive)
    if base is not None:
        check_base(base)
    real = checked_real(real)  # a missing or unreadable source fails now, not after the training
    out_dir = new_run_dir(out_dir, "reproduce")
    supported = controls_supported() if profile.controls else {}
    for name, ok in supported.items():
        if not ok:
            logger.warning(
                "control %s left out: transitions=%r is not a training source", name, CONTROLS[name]
            )
    inputs = RunInputs(
        profile, None if base is None else str(base), tuple(overrides), levels, adaptive, real, supported
    )
    return out_dir, inputs


def _continued_run(
    out: str | Path,
    profile: ReproduceProfile | None,
    base: str | Path | None,
    overrides: Sequence[str],
    alphas: Sequence[float],
    adaptive: bool,
    real: RealMotion | None,
    start: str,
) -> tuple[Path, RunInputs]:
    """The run directory to continue from ``start`` and its inputs with what this rerun may change."""
    import dataclasses

    out_dir = Path(out)
    if not (out_dir / RECORDS_DIR).is_dir():
        raise ValueError(f"--from {start}: {out_dir} holds no reproduce run (no {RECORDS_DIR}/ records)")
    stored = read_inputs(out_dir)
    if profile is not None and profile != stored.profile:
        raise ValueError(f"--from {start}: the profile differs from the run's own ({out_dir / RECORDS_DIR})")
    if base is not None and str(base) != stored.base:
        raise ValueError(f"--from {start}: --base {base} differs from the run's own ({stored.base})")
    if real is not None and real != stored.real:
        raise ValueError(f"--from {start}: the real-motion options differ from the run's own")
    changes: dict[str, Any] = {}
    later = STAGES.index(start)
    for name, value, stage in (
        ("overrides", tuple(overrides), "plan"),
        ("alphas", check_alphas(alphas, adaptive and not stored.alphas), "risk"),
        ("adaptive", adaptive, "risk"),
    ):
        if not value or value == getattr(stored, name):
            continue  # not given (the run's own) or the same
        if later > STAGES.index(stage):
            raise ValueError(
                f"--from {start}: {name} changes stage {stage}, which this rerun reuses: --from {stage}"
            )
        changes[name] = value
    plan_config(stored.profile, changes.get("overrides", stored.overrides))
    return out_dir, dataclasses.replace(stored, **changes)


def _move_aside(out: Path, start: str) -> dict[str, Any]:
    """Move the outputs of ``start`` and the stages after it to ``OUT/superseded/<k>/``; the rerun note."""
    index = STAGES.index(start)
    recomputed = list(STAGES[index:])
    moved: list[str] = []
    k = 1
    while (out / "superseded" / str(k)).exists():
        k += 1
    target = out / "superseded" / str(k)
    for stage in recomputed:
        for rel in STAGE_OUTPUTS.get(stage, ()):
            if stage == "figures" and start == "figures":
                continue  # the risk stage's figures are there too, and reused: redrawn in place
            for src in sorted(out.glob(rel)):
                (target / src.name).parent.mkdir(parents=True, exist_ok=True)
                shutil.move(str(src), str(target / src.name))
                moved.append(src.name)
        record = out / RECORDS_DIR / f"{stage}.json"
        if record.is_file():
            (target / RECORDS_DIR).mkdir(parents=True, exist_ok=True)
            shutil.move(str(record), str(target / RECORDS_DIR / record.name))
    superseded = f"moved to {target.relative_to(out)}/ ({', '.join(moved)})" if moved else ""
    return {"from": start, "reused": list(STAGES[:index]), "recomputed": recomputed, "superseded": superseded}


def _run_stages(
    out: Path, inputs: RunInputs, start: str, progress: bool, rerun: dict[str, Any] | None
) -> ReproduceResult:
    """Run (or read back) every stage in order into ``out``; the report stage last."""
    from manicast.reproduce import data, figures, forecast, plan, report, risk, train

    first = STAGES.index(start)
    timings: dict[str, float] = {}

    def stage(name: str, kind: type, run: Callable[[], Any]) -> Any:
        """The stage's record: run it (and write the record), or read it back from ``out``."""
        record: Any
        if STAGES.index(name) < first:
            record = read_record(out, name, kind)
        else:
            logger.info("stage %s ...", name)
            t0 = time.perf_counter()
            record = run()
            write_record(out, name, record)
            logger.info("stage %s done in %.1f s", name, time.perf_counter() - t0)
        timings.update(record.seconds)
        return record

    d = stage("data", DataOutput, lambda: data.run_data(out, inputs, progress))
    t = stage("train", TrainOutput, lambda: train.run_train(out, inputs, progress))
    checkpoints = t.paths(out)
    f = stage("forecast", ForecastOutput, lambda: forecast.run_forecast(out, inputs, checkpoints, progress))
    evaluation = f.result if f.result is not None else load_object(out, f.evaluation)
    plan_eval = plan_config(inputs.profile, inputs.overrides)
    p = stage("plan", PlanOutput, lambda: plan.run_plan(out, inputs, checkpoints, plan_eval, progress))
    tables, recordings, config = p.loaded if p.loaded is not None else plan.read_back(out, p)
    r = stage(
        "risk", RiskOutput, lambda: risk.run_risk(out, inputs, checkpoints, plan_eval, tables, progress)
    )
    as_dict = evaluation.to_dict()
    g = stage("figures", FiguresOutput, lambda: figures.run_figures(out, inputs, as_dict, recordings, config))
    figs = {k: out / v for k, v in g.figures.items()}
    stages = report.StageResults(d, t, checkpoints, f, evaluation, tables, recordings, config, r, figs)
    written = stage("report", ReportOutput, lambda: report.run_report(out, inputs, stages, timings, rerun))
    return ReproduceResult(out / written.report, tables, as_dict, timings, out / written.results)
