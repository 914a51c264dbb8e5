"""Planning metrics of the paper's Table 2, as pure functions of recorded signals.

* :mod:`~manicast.tasks.metrics.common`: summaries with standard errors, switch detection.
* :mod:`~manicast.tasks.metrics.stirring`: stop time, restart time, false detection rate.
* :mod:`~manicast.tasks.metrics.handover`: goal detection gain, correct goal rate, path, time.
* :mod:`~manicast.tasks.metrics.table_setting`: minimum distance, contacts, completion time.
* :mod:`~manicast.tasks.metrics.offline`: the released evaluation's offline versions.
"""

from manicast.tasks.metrics.common import Rate, Summary, summarize

__all__ = ["Rate", "Summary", "summarize"]
