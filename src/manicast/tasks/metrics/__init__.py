"""What the tasks' planning metrics share (each task's own metrics live in its folder).

* :mod:`~manicast.tasks.metrics.common`: summaries with standard errors, switch detection.
* :mod:`~manicast.tasks.metrics.offline`: the released evaluation's offline versions (stirring,
  handover).
* :mod:`~manicast.tasks.metrics.table`: the planning table (Table 2 layout).
"""

from manicast.tasks.metrics.common import Rate, Summary, summarize

__all__ = ["Rate", "Summary", "summarize"]
