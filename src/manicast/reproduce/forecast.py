"""Stage 3, forecast: Table 1 on the test split (and, with ``--real-eval``, on held-out real recordings).

Writes ``OUT/forecast/`` (the ``eval forecast`` files: tables, CSV, horizon plot, per-window
values) and ``OUT/forecast/evaluation.pkl`` (the whole
:class:`~manicast.forecast.evaluate.EvaluationResult`, which the report reads); with
``--real-eval`` also ``OUT/forecast-real/``. Its record is ``OUT/stages/forecast.json``
(:class:`~manicast.reproduce.records.ForecastOutput`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from manicast.reproduce.profile import CONTROLS, FAMILY, GIVEN_PREFIX, ReproduceProfile
from manicast.reproduce.records import ForecastOutput, RunInputs, dump_object

logger = logging.getLogger(__name__)

#: The stage's names in the report's timing table.
TIMING = "evaluate forecasting"
TIMING_REAL = "evaluate real motion"
#: The pickled evaluation, relative to the run directory.
EVALUATION_FILE = "forecast/evaluation.pkl"


def evaluate_forecasts(
    out: Path, checkpoints: dict[str, dict[int, Path]], profile: ReproduceProfile, progress: bool
) -> Any:
    """CUR, FUT, CVM and every checkpoint on the test split; writes ``out/forecast/``; the result."""
    from manicast.forecast.baselines import ConstantVelocity, CurrentPose, RecordedFuture
    from manicast.forecast.evaluate import evaluate, load_eval_set, write_report
    from manicast.forecast.metrics import BootstrapConfig
    from manicast.forecast.protocol import Forecaster

    windows, onsets = load_eval_set(out / "data" / "comad", split="test", stride=profile.eval_stride)
    forecasters: list[Forecaster] = [CurrentPose(), RecordedFuture(windows), ConstantVelocity()]
    forecasters += family_forecasters(checkpoints)  # ours first, then the given Base's family
    result = evaluate(
        forecasters,
        windows,
        dataset="generated CoMaD, test split",
        progress=progress,
        pool=True,
        bootstrap=BootstrapConfig(resamples=profile.bootstrap, seed=profile.seed),
        onsets=onsets,
    )
    write_report(result, out / "forecast")
    return result


def family_forecasters(checkpoints: dict[str, dict[int, Path]]) -> list[Any]:
    """Every checkpoint of the family by model name, all seeds; ours first, then the given Base's."""
    from manicast.forecast.registry import load_forecaster

    rank = [*FAMILY, *CONTROLS]
    order = sorted(
        checkpoints,
        key=lambda n: (
            n.startswith(GIVEN_PREFIX),
            rank.index(n.removeprefix(GIVEN_PREFIX)) if n.removeprefix(GIVEN_PREFIX) in rank else len(rank),
        ),
    )
    return [
        load_forecaster(path, fast=True, name=name) for name in order for path in checkpoints[name].values()
    ]


def evaluate_real(
    out: Path, checkpoints: dict[str, dict[int, Path]], sources: Sequence[str], profile: ReproduceProfile
) -> tuple[str, dict[str, Any]]:
    """The real-motion section: CUR, CVM and the family on held-out real recordings, per regime and recording.

    Writes ``OUT/forecast-real/`` (the ``eval forecast`` files). Seeds of one model are pooled, as in
    the main forecasting table.

    Returns:
        The section's markdown and its ``results.json`` entry.
    """
    from manicast.data.regimes import LOCOMOTION_MIN_SPEED_M_S
    from manicast.forecast.baselines import ConstantVelocity, CurrentPose
    from manicast.forecast.evaluate import (
        REGIME_PREFIX,
        evaluate,
        load_eval_data,
        regime_groups,
        write_report,
    )
    from manicast.forecast.metrics import BootstrapConfig
    from manicast.forecast.regime_report import recordings_markdown, vs_cur, vs_cur_markdown

    data = load_eval_data(list(sources), split="all", stride=profile.eval_stride)
    groups = regime_groups(data.windows, data.episodes)
    result = evaluate(
        [CurrentPose(), ConstantVelocity(), *family_forecasters(checkpoints)],
        data.windows,
        dataset="held-out real recordings: " + ", ".join(sources),
        pool=True,
        bootstrap=BootstrapConfig(resamples=profile.bootstrap, seed=profile.seed),
        groups=groups,
    )
    write_report(result, out / "forecast-real")
    regimes = [g for g in result.groups if g.startswith(REGIME_PREFIX)]
    vs = vs_cur(result, regimes)
    rows = result.by_recording()
    loco = groups[REGIME_PREFIX + "locomotion"]
    for row, e in zip(rows, np.unique(result.episode), strict=True):
        row["locomotion_share"] = round(float(loco[result.episode == e].mean()), 3)
    counts = {g.removeprefix(REGIME_PREFIX): result.counts[g] for g in regimes}
    md = [
        "## Real motion (held-out recordings)",
        "",
        f"Data: {', '.join(sources)}: {len(data.episodes)} recordings, {len(data.windows)} windows (stride "
        f"{profile.eval_stride}); regimes by the partner's waist speed over the window (locomotion from "
        f"{LOCOMOTION_MIN_SPEED_M_S:g} m/s, manicast.data.regimes): "
        + ", ".join(f"{k} {v['windows']} windows in {v['episodes']} recordings" for k, v in counts.items())
        + ". No model of this run trained on these recordings unless they were also given to --corpus.",
        "",
        result.to_markdown(groups=["all", *regimes]),
        vs_cur_markdown(vs, LOCOMOTION_MIN_SPEED_M_S),
        recordings_markdown(rows, result.models),
    ]
    entry = {
        "sources": list(sources),
        "threshold_m_s": LOCOMOTION_MIN_SPEED_M_S,
        "counts": counts,
        "metrics": {g.removeprefix(REGIME_PREFIX): result.summary(g) for g in ["all", *regimes]},
        "vs_cur_all_joints_fde": vs,
        "recordings": rows,
    }
    return "\n".join(md), entry


def run_forecast(
    out: Path, inputs: RunInputs, checkpoints: dict[str, dict[int, Path]], progress: bool = False
) -> ForecastOutput:
    """Evaluate CUR, FUT, CVM and every checkpoint on the test split (and on ``inputs.real.evaluate``).

    Args:
        out: the run directory (its ``data/comad`` is read).
        inputs: the run's profile (stride, bootstrap) and real motion.
        checkpoints: model name -> seed -> checkpoint (the train stage's).
        progress: show progress bars.
    """
    profile, real = inputs.profile, inputs.real
    t0 = time.perf_counter()
    result = evaluate_forecasts(out, checkpoints, profile, progress)
    seconds = {TIMING: time.perf_counter() - t0}
    record = ForecastOutput(dump_object(out, EVALUATION_FILE, result), seconds=seconds, result=result)
    if real.evaluate:
        logger.info("stage %s ...", TIMING_REAL)
        t0 = time.perf_counter()
        record.real_markdown, record.real_entry = evaluate_real(out, checkpoints, real.evaluate, profile)
        seconds[TIMING_REAL] = time.perf_counter() - t0
    return record
