"""A planning table: metrics as rows, forecasters as columns (the layout of the paper's Table 2).

Each task builds its table from its closed-loop recordings (``table.py`` in the task's folder); the
report prints it (:mod:`manicast.report.tables`). The recordings are
:class:`~manicast.sim.recording.Recording` objects; a task's table reads only their arrays and
``meta``. The settings a table reads are those of :class:`TableSettings` (the planning evaluation's
config has them).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from manicast.tasks.metrics.common import Rate, Summary

#: forecaster name -> its recordings, in (episode, segment) order, the same for every forecaster.
Recordings = Mapping[str, Sequence[Any]]


class TableSettings(Protocol):
    """What the tables read of the evaluation settings (:class:`~manicast.sim.evaluate.PlanEvalConfig`).

    Attributes:
        horizon_s: forecast horizon, seconds (cap of the stirring gains, FDR window).
        fdr_tolerance_s: slack of the FDR window, seconds.
        off_circle_m: distance from the stirring circle at which the arm counts as having left it, metres.
        offline_threshold_x: the release's "near the pot" x threshold, metres.
    """

    @property
    def horizon_s(self) -> float: ...  # noqa: D102
    @property
    def fdr_tolerance_s(self) -> float: ...  # noqa: D102
    @property
    def off_circle_m(self) -> float: ...  # noqa: D102
    @property
    def offline_threshold_x(self) -> float: ...  # noqa: D102


Cell = Summary | Rate | None


@dataclass
class MetricRow:
    """One row of a planning table.

    Attributes:
        key: machine name (``stop_time_ms`` ...).
        label: the row's label in the table.
        cells: forecaster name -> its value (None: not applicable).
        better: ``"higher"``, ``"lower"`` or None (which cell to mark as best).
    """

    key: str
    label: str
    cells: dict[str, Cell]
    better: str | None = None


@dataclass
class PlanningTable:
    """Planning metrics of one task (the layout of the paper's Table 2).

    Attributes:
        task: the task's data name.
        models: the forecasters, in column order.
        rows: the metric rows.
        notes: sentences printed under the table (definitions, counts).
    """

    task: str
    models: list[str]
    rows: list[MetricRow]
    notes: list[str] = field(default_factory=list)

    def row(self, key: str) -> MetricRow:
        """The row with ``key``."""
        for r in self.rows:
            if r.key == key:
                return r
        raise KeyError(f"no row {key!r} in the {self.task} table (rows: {[r.key for r in self.rows]})")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form: ``{task, models, rows: {key: {model: cell dict}}, notes}``."""
        rows = {
            r.key: {m: (None if c is None else c.as_dict()) for m, c in r.cells.items()} for r in self.rows
        }
        return {"task": self.task, "models": self.models, "rows": rows, "notes": self.notes}
