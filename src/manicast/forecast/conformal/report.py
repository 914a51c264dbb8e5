"""Coverage reports of calibrated forecasters: ``eval forecast --coverage`` and ``calibrate --check``.

These run forecasters on evaluation windows and gather the coverage of
:mod:`~manicast.forecast.conformal.coverage` into the dictionaries that results files hold
(:func:`evaluation_coverage`, :func:`check_calibration`) and the markdown table of the evaluation
report (:func:`coverage_markdown`).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

from manicast.conventions import MODEL_RATE_HZ
from manicast.data.windows import WindowSet
from manicast.forecast.conformal.calibration import Calibration
from manicast.forecast.conformal.coverage import adaptive_coverage, coverage_of, coverage_table
from manicast.forecast.conformal.online import check_online
from manicast.forecast.conformal.scores import level_key

logger = logging.getLogger(__name__)


def evaluation_coverage(
    named_forecasters: Sequence[tuple[str, Any]],
    windows: WindowSet,
    calibrations: dict[str, Calibration],
    levels: Sequence[float],
    batch_size: int = 4096,
) -> dict[str, dict[str, dict[str, Any]]]:
    """Empirical coverage of each calibrated model on evaluation windows.

    Args:
        named_forecasters: ``(table name, forecaster)`` pairs; a model is covered when a
            calibration carries its table name or its forecaster name.
        windows: evaluation windows (another split than the calibration's).
        calibrations: from :func:`load_calibrations`.
        levels: miss levels (each must be calibrated).
        batch_size: windows per forecaster call.

    Returns:
        ``model -> level string -> {"mean", "per_step" (T_fut fractions), "whole_horizon",
        "nominal", "windows", "transition": {...}, "calibrated_on": {...}}`` (marginal radii;
        ``whole_horizon`` is the simultaneous variant's share of windows entirely inside).
    """
    from manicast.forecast.evaluate import predict

    out: dict[str, dict[str, dict[str, Any]]] = {}
    for name, forecaster in named_forecasters:
        cal = calibrations.get(name) or calibrations.get(str(getattr(forecaster, "name", "")))
        if cal is None:
            logger.warning("coverage: no calibration of %r (calibrated: %s)", name, sorted(calibrations))
            continue
        scores = cal.scores(predict(forecaster, windows, batch_size), windows.future)
        history = windows.history if cal.score == "normalized" else None
        marginal = coverage_table(scores, cal, levels, "marginal", history=history)
        whole = coverage_table(scores, cal, levels, "whole_horizon", history=history)
        tr = windows.is_transition
        for level, entry in marginal.items():
            entry["whole_horizon"] = whole[level]["whole_horizon"]
            if cal.score != "absolute":
                entry["score"] = cal.score
            if tr.any() and "transition" in cal.groups:
                tr_history = None if history is None else history[tr]
                t = coverage_of(scores[tr], cal.radii(float(level), "marginal", "transition", tr_history))
                entry["transition"] = {"mean": t["mean"], "per_step": t["per_step"], "windows": t["windows"]}
            entry["calibrated_on"] = {
                k: cal.info.get(k) for k in ("data", "split", "forecaster", "windows") if k in cal.info
            }
        out[name] = marginal
    return out


def coverage_markdown(coverage: dict[str, dict[str, dict[str, Any]]], rate_hz: float = MODEL_RATE_HZ) -> str:
    """Coverage table: one row per (model, level), nominal, mean, min/max over steps, 0.2/0.6/1.0 s."""
    lines = [
        "| Model | alpha | nominal | mean | min step | max step | 0.2 s | 0.6 s | 1.0 s | whole horizon |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for model, levels in coverage.items():
        for level, e in levels.items():
            ps = e["per_step"]
            at = [ps[min(len(ps) - 1, max(0, round(s * rate_hz) - 1))] for s in (0.2, 0.6, 1.0)]
            cells = [e["nominal"], e["mean"], min(ps), max(ps), *at, e["whole_horizon"]]
            lines.append(f"| {model} | {level} | " + " | ".join(f"{100 * c:.1f}" for c in cells) + " |")
    return (
        "\n".join(lines)
        + "\n\nCoverage in % of (window, joint) pairs inside the marginal split-conformal radius per "
        "step; whole horizon: % of windows inside the simultaneous radii at every step and joint.\n"
    )


def check_calibration(
    forecaster: Any,
    windows: WindowSet,
    calibration: Calibration,
    gammas: Sequence[float] = (0.005, 0.05),
    variant: str = "marginal",
    batch_size: int = 4096,
    quantile_steps: Sequence[float] = (),
    feedbacks: Sequence[str] = ("horizon",),
) -> dict[str, Any]:
    """Split conformal's and the online methods' coverage of a calibration on other data (e.g. real motion).

    Args:
        forecaster: the calibrated forecaster.
        windows: the data to check on (its windows are replayed in time order per track online).
        calibration: the calibration.
        gammas: ACI step sizes to run.
        variant: ``"marginal"`` or ``"whole_horizon"``.
        batch_size: windows per forecaster call.
        quantile_steps: :class:`QuantileTracker` steps to run (fractions of the scores' range).
        feedbacks: :data:`FEEDBACK` modes to run each method with.

    Returns:
        ``{"windows", "tracks", "levels": {level: {"nominal", "split": {mean, per_step, miss},
        "adaptive": {gamma: {mean, per_step, miss}}, "online": {"METHOD/FEEDBACK/STEP": {mean,
        per_step, miss, truths, bound}}}}}`` (fractions; miss = 1 - coverage; ``adaptive`` is ACI
        with horizon feedback, when ``feedbacks`` holds it; :func:`adaptive_coverage` for the rest).
    """
    from manicast.forecast.evaluate import predict

    for feedback in feedbacks:
        check_online("aci", feedback, variant)
    scores = calibration.scores(predict(forecaster, windows, batch_size), windows.future)
    tracks = {(int(e), str(p)) for e, p in zip(windows.episode, windows.person, strict=True)}
    out: dict[str, Any] = {"windows": len(windows), "tracks": len(tracks), "variant": variant, "levels": {}}
    history = windows.history if calibration.score == "normalized" else None
    runs = [("aci", f, g) for f in feedbacks for g in gammas]
    runs += [("quantile", f, s) for f in feedbacks for s in quantile_steps]
    for alpha in calibration.alphas:
        split = coverage_of(scores, calibration.radii(alpha, variant, history=history))
        split_mean = split["mean"] if variant == "marginal" else split["whole_horizon"]
        entry: dict[str, Any] = {
            "nominal": 1.0 - alpha,
            "split": {"mean": split_mean, "per_step": split["per_step"], "miss": 1.0 - split_mean},
            "adaptive": {},
            "online": {},
        }
        for method, feedback, step in runs:
            a = adaptive_coverage(scores, windows, calibration, alpha, step, variant, "all", feedback, method)
            result = {"mean": a["mean"], "per_step": a["per_step"], "miss": 1 - a["mean"]}
            entry["online"][f"{method}/{feedback}/{step:g}"] = {
                **result,
                "truths": a["truths"],
                "bound": a["bound"],
            }
            if method == "aci" and feedback == "horizon":
                entry["adaptive"][f"{step:g}"] = result
        out["levels"][level_key(alpha)] = entry
    return out
