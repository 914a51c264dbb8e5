"""What a reader looks at: planning tables (markdown, CSV), figures, an animation, ``report.md``.

* :mod:`~manicast.report.tables`: the Table 2 layout.
* :mod:`~manicast.report.figures`: Fig. 3-5 style plots and the table-setting distance plot.
* :mod:`~manicast.report.animation`: a GIF of one closed-loop run.
* :mod:`~manicast.report.observations`: sanity rows and the paper's O1-O5, measured.
* :mod:`~manicast.report.builder`: ``report.md``.
"""

from manicast.report.builder import ReportInputs, build_report
from manicast.report.tables import planning_csv, planning_markdown

__all__ = ["ReportInputs", "build_report", "planning_csv", "planning_markdown"]
