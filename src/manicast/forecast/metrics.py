"""Forecast errors as the paper reports them (Sec. 5, Table 1), in millimetres.

* **ADE**: Euclidean error averaged over the ``T_fut = 25`` forecast frames (and the joints).
* **FDE**: the same at the last forecast frame only.
* Over **all joints** (the 7 of :data:`~manicast.skeleton.FORECAST_JOINTS`) and over the **wrists**
  (:data:`~manicast.skeleton.WRIST_INDICES`).
* **T-** variants: the same over transition windows only (``WindowSet.is_transition``).

Each metric is a mean over windows with its standard error ``std / sqrt(n)`` (population std, as the
authors' evaluation script computes it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from manicast.skeleton import WRIST_INDICES

#: Metric names of one window set, in table order (the ``t_`` ones are added for transition windows).
BASE_METRICS: tuple[str, ...] = ("all_joints_ade", "all_joints_fde", "wrists_ade", "wrists_fde")
TRANSITION_PREFIX = "t_"
#: Every metric name, in table order.
METRICS: tuple[str, ...] = (*BASE_METRICS, *(TRANSITION_PREFIX + m for m in BASE_METRICS))
#: Row labels of the paper's Table 1.
METRIC_LABELS: dict[str, str] = {
    "all_joints_ade": "All Joints ADE",
    "all_joints_fde": "All Joints FDE",
    "wrists_ade": "Wrists ADE",
    "wrists_fde": "Wrists FDE",
    **{
        TRANSITION_PREFIX + m: "T-" + label
        for m, label in {
            "all_joints_ade": "All Joints ADE",
            "all_joints_fde": "All Joints FDE",
            "wrists_ade": "Wrists ADE",
            "wrists_fde": "Wrists FDE",
        }.items()
    },
}
#: Joint subsets of the metrics: name -> indices into the ``J`` axis (``None``: all joints).
JOINT_SUBSETS: dict[str, tuple[int, ...] | None] = {"all_joints": None, "wrists": WRIST_INDICES}


@dataclass(frozen=True)
class MetricValue:
    """One metric over a set of windows.

    Attributes:
        mean_mm: mean over windows, millimetres.
        se_mm: standard error of the mean, millimetres.
        count: number of windows.
    """

    mean_mm: float
    se_mm: float
    count: int


def displacement_errors(forecast: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Euclidean error per window, frame and joint.

    Args:
        forecast: ``(N, T_fut, J, 3)`` forecast positions in metres.
        target: ``(N, T_fut, J, 3)`` recorded positions in metres (same frame).

    Returns:
        ``(N, T_fut, J)`` float64 errors in metres.

    Raises:
        ValueError: if the shapes differ or an entry is not finite.
    """
    forecast = np.asarray(forecast, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    if forecast.shape != target.shape or forecast.ndim != 4 or forecast.shape[-1] != 3:
        raise ValueError(
            f"forecast and target must both be (N, T_fut, J, 3) (got {forecast.shape} and {target.shape})"
        )
    errors = np.linalg.norm(forecast - target, axis=-1)
    if not np.isfinite(errors).all():
        where = tuple(int(i) for i in np.argwhere(~np.isfinite(errors))[0])
        raise ValueError(f"non-finite forecast or target at (window, frame, joint) {where}")
    return errors


def _subset(errors: np.ndarray, joints: tuple[int, ...] | None) -> np.ndarray:
    return errors if joints is None else errors[:, :, list(joints)]


def per_window(errors: np.ndarray, metric: str) -> np.ndarray:
    """``(N,)`` values in metres of a base metric (e.g. ``"wrists_fde"``) for each window.

    Args:
        errors: ``(N, T_fut, J)`` from :func:`displacement_errors`.
        metric: one of :data:`BASE_METRICS`.
    """
    if metric not in BASE_METRICS:
        raise ValueError(f"metric must be one of {BASE_METRICS} (got {metric!r})")
    subset, kind = metric.rsplit("_", 1)
    e = _subset(errors, JOINT_SUBSETS[subset])
    return e.mean(axis=(1, 2)) if kind == "ade" else e[:, -1].mean(axis=1)


def _summary(values_m: np.ndarray) -> MetricValue:
    n = int(values_m.size)
    mean = float(values_m.mean()) * 1000.0
    se = float(values_m.std() / np.sqrt(n)) * 1000.0
    return MetricValue(mean, se, n)


def summarize(errors: np.ndarray, is_transition: np.ndarray | None = None) -> dict[str, MetricValue]:
    """The Table-1 metrics of one set of windows.

    Args:
        errors: ``(N, T_fut, J)`` from :func:`displacement_errors`, ``N >= 1``.
        is_transition: ``(N,)`` bool; when given and some are True, the ``t_`` metrics are added.

    Returns:
        metric name -> :class:`MetricValue` (mm), in :data:`METRICS` order.
    """
    errors = np.asarray(errors)
    if errors.ndim != 3 or errors.shape[0] == 0:
        raise ValueError(f"errors must be (N >= 1, T_fut, J) (got {errors.shape})")
    out = {m: _summary(per_window(errors, m)) for m in BASE_METRICS}
    if is_transition is not None:
        mask = np.asarray(is_transition, dtype=bool)
        if mask.shape != (errors.shape[0],):
            raise ValueError(f"is_transition must be ({errors.shape[0]},) (got {mask.shape})")
        if mask.any():
            out.update({TRANSITION_PREFIX + m: _summary(per_window(errors[mask], m)) for m in BASE_METRICS})
    return out


def horizon_curve(errors: np.ndarray, joints: Sequence[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Error as a function of the forecast horizon.

    Args:
        errors: ``(N, T_fut, J)`` from :func:`displacement_errors`.
        joints: joint indices to average over (default: all).

    Returns:
        ``(mean_mm, se_mm)``, each ``(T_fut,)``: per forecast frame, the mean over windows of the
        joint-averaged error, and its standard error, in millimetres.
    """
    e = _subset(np.asarray(errors), None if joints is None else tuple(joints)).mean(axis=2)  # (N, T)
    n = e.shape[0]
    if n == 0:
        raise ValueError("horizon_curve needs at least one window")
    return e.mean(axis=0) * 1000.0, e.std(axis=0) / np.sqrt(n) * 1000.0
