"""What a task declares to the report: :class:`TaskReport`, a field of its ``TaskSpec``.

The report (:mod:`manicast.report`) loops over the registered tasks and reads, from each:

* ``metrics``: the names (row keys) of its planning table, in order;
* ``evidence``: the planning numbers it brings to the paper's observations O1-O5
  (:class:`Evidence`: which metric of which models, and how it is checked), some of them also the
  method's planning claim (``claim``);
* ``sanity``: the sanity rows of its table (lines of text, measured);
* ``transitions``: whether its test windows are annotated with transitions that are not the whole
  episode, so the paired T-metric comparisons are checked on it (O4, O5 and the claims);
* ``risk``: how the conformal stage pools and states its risk-bounded runs (:class:`RiskReport`);
* ``figures``: ``(key, caption)`` of the report's figures of the task, in order (drawn by the
  figures stage, :data:`manicast.reproduce.figures.TASK_FIGURES`: figures read closed-loop
  recordings, a layer above the tasks).

Nothing here imports the report: the declarations are data and small functions of planning tables.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from manicast.tasks.metrics.common import Rate, Summary
from manicast.tasks.metrics.table import PlanningTable

#: The checks an :class:`Evidence` knows: name -> (values of its models, threshold) -> holds.
CHECKS: dict[str, Callable[[Sequence[float], float], bool]] = {
    "positive": lambda v, t: v[0] > 0,
    "above": lambda v, t: v[0] > t,
    "greater": lambda v, t: v[0] > v[1],
    "at_least": lambda v, t: v[0] >= v[1],
    "at_most": lambda v, t: v[0] <= v[1],
}


def cell_value(table: PlanningTable | None, key: str, model: str) -> float | None:
    """A planning cell's number (a rate's value, a summary's mean), or None where there is none."""
    if table is None:
        return None
    try:
        cell = table.row(key).cells.get(model)
    except KeyError:
        return None
    if cell is None:
        return None
    return cell.value if isinstance(cell, Rate) else cell.mean


def summary_cells(table: PlanningTable, key: str, models: Sequence[str]) -> list[Summary]:
    """The ``Summary`` cells of one row for ``models`` (models without one: left out)."""
    row = next((r for r in table.rows if r.key == key), None)
    if row is None:
        return []
    return [c for m in models if isinstance(c := row.cells.get(m), Summary)]


def mean_of(values: Sequence[float]) -> float | None:
    """The mean, or None for no values."""
    return float(sum(values) / len(values)) if values else None


def fmt(value: Any, unit: str = "", digits: int = 1) -> str:
    """A number as the report prints it (``"–"`` for None), ``unit`` after a space."""
    if value is None:
        return "–"
    return f"{value:.{digits}f}{(' ' + unit) if unit else ''}"


@dataclass(frozen=True)
class Evidence:
    """One planning number a task brings to a paper observation, and how it is checked.

    Attributes:
        observation: ``"O1"`` ... ``"O5"``.
        metric: the planning table's row key.
        label: the words before the numbers (``"stirring stop-time gain"``).
        models: the models read: one, or two compared (first against second).
        check: None (quoted only) or one of :data:`CHECKS` (``positive``: the first > 0; ``above``:
            the first > ``threshold``; ``greater``, ``at_least``, ``at_most``: the first against the
            second).
        threshold: the bound of ``above``.
        unit: printed after the numbers (``" ms"``).
        scale: the printed number is the cell's times this (a rate as %: 100).
        claim: also one of the method's planning claims (the report's checks table: ManiCast's
            gain exceeds FineTuned's).
    """

    observation: str
    metric: str
    label: str
    models: tuple[str, ...]
    check: str | None = None
    threshold: float = 0.0
    unit: str = ""
    scale: float = 1.0
    claim: bool = False

    def __post_init__(self) -> None:
        if self.check is not None and self.check not in CHECKS:
            raise ValueError(
                f"Evidence({self.metric}).check: expected one of {sorted(CHECKS)} (got {self.check!r})"
            )
        pairwise = self.check in ("greater", "at_least", "at_most")
        if not self.models or (pairwise and len(self.models) != 2):
            raise ValueError(
                f"Evidence({self.metric}).models: {self.check} compares two models (got {self.models})"
            )

    def values(self, table: PlanningTable | None) -> list[float | None]:
        """The numbers of :attr:`models` in ``table`` (None where missing)."""
        return [cell_value(table, self.metric, m) for m in self.models]

    def holds(self, values: Sequence[float | None]) -> bool | None:
        """The check on ``values``; None when unchecked or a number is missing."""
        if self.check is None or any(v is None for v in values):
            return None
        return CHECKS[self.check]([float(v) for v in values if v is not None], self.threshold)

    def text(self, values: Sequence[float | None], label: Callable[[str], str]) -> str:
        """``"<label> ManiCast 120.0 ms vs FineTuned 80.0 ms"`` (``label`` names a model)."""
        cells = [
            f"{label(m)} {'n/a' if v is None else f'{self.scale * v:.1f}{self.unit}'}"
            for m, v in zip(self.models, values, strict=True)
        ]
        return f"{self.label} " + " vs ".join(cells)


@dataclass(frozen=True)
class RiskReport:
    """How the conformal stage reports a task planned with risk bounds.

    Attributes:
        pool: ``(table, models) -> numbers``: the task's pooled numbers over the runs of ``models``
            (results.json ``conformal.summary``).
        sentence: ``(level key, plain numbers, level's numbers) -> sentence``: what the level costs
            and buys.
        rows: ``(row key, column label)`` of the section's per-model table.
        check: ``(level key, plain numbers, level's numbers) -> {"check", "holds", "why"}`` or None:
            the task's closed-loop criterion per level.
    """

    pool: Callable[[PlanningTable, Sequence[str]], dict[str, Any]]
    sentence: Callable[[str, Mapping[str, Any], Mapping[str, Any]], str]
    rows: tuple[tuple[str, str], ...] = ()
    check: Callable[[str, Mapping[str, Any], Mapping[str, Any]], dict[str, Any]] | None = None


@dataclass(frozen=True)
class TaskReport:
    """What a task declares to the report (see the module docstring); the default declares nothing."""

    metrics: tuple[str, ...] = ()
    evidence: tuple[Evidence, ...] = ()
    sanity: Callable[[PlanningTable], list[str]] | None = None
    transitions: bool = False
    risk: RiskReport | None = None
    figures: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        unknown = [e.metric for e in self.evidence if self.metrics and e.metric not in self.metrics]
        if unknown:
            raise ValueError(
                f"TaskReport.evidence: metric(s) {unknown} are not in its metrics {self.metrics}"
            )
