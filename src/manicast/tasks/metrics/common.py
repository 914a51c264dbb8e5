"""Shared pieces of the planning metrics: summaries with standard errors, and switch detection.

Every planning metric is computed per *event* (a reach into the pot, a handover, a table-setting
episode) and summarised as the paper's Table 2 does: the mean over events with its standard error
``std(ddof=1) / sqrt(n)``. An event for which a metric is undefined (the model never detected the
reach, the arm never reached the goal) is not averaged in; it is counted in
:attr:`Summary.missing` so the table can say so instead of printing a biased mean.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Summary:
    """Mean and standard error of a metric over events.

    Attributes:
        values: the defined per-event values, in event order.
        missing: number of events for which the metric was undefined.
        unit: unit of the values (``"ms"``, ``"mm"``, ``"s"``, ``"m"``, ``"%"`` ...).
    """

    values: tuple[float, ...]
    missing: int = 0
    unit: str = ""

    @property
    def n(self) -> int:
        """Number of events with a defined value."""
        return len(self.values)

    @property
    def mean(self) -> float | None:
        """Mean over the defined values, or None when there are none."""
        return float(np.mean(self.values)) if self.values else None

    @property
    def stderr(self) -> float | None:
        """Standard error of the mean, ``std(ddof=1) / sqrt(n)``; 0 for one value, None for none."""
        if not self.values:
            return None
        if len(self.values) == 1:
            return 0.0
        return float(np.std(self.values, ddof=1) / math.sqrt(len(self.values)))

    def as_dict(self) -> dict[str, object]:
        """JSON-ready form: mean, stderr, n, missing, unit and the values."""
        return {
            "mean": self.mean,
            "stderr": self.stderr,
            "n": self.n,
            "missing": self.missing,
            "unit": self.unit,
            "values": list(self.values),
        }


def summarize(values: Iterable[float | None], unit: str = "") -> Summary:
    """Summarise per-event values, counting ``None`` entries as missing.

    Raises:
        ValueError: if a value is NaN or infinite (an undefined value must be ``None``).
    """
    kept: list[float] = []
    missing = 0
    for i, v in enumerate(values):
        if v is None:
            missing += 1
            continue
        v = float(v)
        if not math.isfinite(v):
            raise ValueError(f"summarize: value {i} is {v!r}; undefined values must be None")
        kept.append(v)
    return Summary(tuple(kept), missing, unit)


@dataclass(frozen=True)
class Rate:
    """A proportion ``hits / total`` (false detection rate, correct goal rate).

    Attributes:
        hits: number of counted cases.
        total: number of cases.
    """

    hits: int
    total: int

    def __post_init__(self) -> None:
        if self.total < 0 or not 0 <= self.hits <= max(self.total, 0):
            raise ValueError(f"Rate: need 0 <= hits <= total (got hits={self.hits}, total={self.total})")

    @property
    def value(self) -> float | None:
        """``hits / total`` in [0, 1], or None when ``total`` is 0."""
        return self.hits / self.total if self.total else None

    def as_dict(self) -> dict[str, object]:
        """JSON-ready form."""
        return {"hits": self.hits, "total": self.total, "value": self.value}


def check_times(times: np.ndarray, name: str = "times") -> np.ndarray:
    """Validate a strictly increasing ``(N,)`` time axis in seconds and return it as float64."""
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array of seconds (got shape {t.shape})")
    if not np.isfinite(t).all():
        raise ValueError(f"{name} must be finite (got {t[~np.isfinite(t)][:3]!r})")
    if t.size > 1 and not (np.diff(t) > 0).all():
        i = int(np.argmin(np.diff(t) > 0))
        raise ValueError(f"{name} must be strictly increasing (got {t[i]!r} then {t[i + 1]!r})")
    return t


def check_mask(mask: np.ndarray, times: np.ndarray, name: str = "mask") -> np.ndarray:
    """Validate a boolean ``(N,)`` signal aligned with ``times`` and return it as bool."""
    m = np.asarray(mask)
    if m.shape != times.shape:
        raise ValueError(f"{name} must have the shape of times {times.shape} (got {m.shape})")
    if m.dtype != bool:
        if not np.isin(m, (0, 1)).all():
            raise ValueError(f"{name} must be boolean (got values {np.unique(m)[:5]!r})")
        m = m.astype(bool)
    return m


def rising_edges(times: np.ndarray, mask: np.ndarray, initial: bool = False) -> np.ndarray:
    """Times at which a boolean signal switches from False to True.

    Args:
        times: ``(N,)`` seconds, strictly increasing.
        mask: ``(N,)`` bool signal sampled at ``times``.
        initial: the value assumed before the first sample; with ``False`` a signal that is True at
            the first sample switches there.

    Returns:
        ``(E,)`` float64 switch times in seconds (the first sample where the signal is True).
    """
    t = check_times(times)
    m = check_mask(mask, t)
    prev = np.concatenate([[initial], m[:-1]])
    return t[m & ~prev]


def falling_edges(times: np.ndarray, mask: np.ndarray, initial: bool = False) -> np.ndarray:
    """Times at which a boolean signal switches from True to False (first False sample)."""
    t = check_times(times)
    m = check_mask(mask, t)
    prev = np.concatenate([[initial], m[:-1]])
    return t[~m & prev]


def intervals(times: np.ndarray, mask: np.ndarray) -> list[tuple[float, float | None]]:
    """Maximal runs where ``mask`` is True, as ``(start_s, end_s)``.

    ``start_s`` is the first True sample, ``end_s`` the first False sample after it (the switch
    back), or None when the signal is still True at the last sample.
    """
    t = check_times(times)
    m = check_mask(mask, t)
    starts = rising_edges(t, m)
    ends = list(falling_edges(t, m))
    out: list[tuple[float, float | None]] = []
    for s in starts:
        end = next((e for e in ends if e > s), None)
        out.append((float(s), None if end is None else float(end)))
    return out


def value_at(times: np.ndarray, mask: np.ndarray, t: float) -> bool:
    """The signal's value at time ``t`` (the last sample at or before ``t``; False before the first)."""
    idx = int(np.searchsorted(times, t, side="right")) - 1
    return bool(mask[idx]) if idx >= 0 else False


def mean_or_none(values: Sequence[float]) -> float | None:
    """Mean of a sequence, or None when it is empty."""
    return float(np.mean(values)) if len(values) else None
