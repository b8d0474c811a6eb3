"""The report of one or more sweeps: Markdown with the paper's tables and small PNG figures.

Modules: rows (what the sweeps hold), one module per section (budget, tables, figure_sections, curves,
timing, robustness), markdown (tables), paper (the paper's numbers), labels (method names), build.
"""

from dct.report.build import SECTIONS, build_report, header, write_report
from dct.report.curves import CURVE_BINS, reward_band, reward_curves_png, train_summaries
from dct.report.labels import METHOD_LABELS, METHODS
from dct.report.markdown import NOT_RUN, md_table, metric_table
from dct.report.paper import PAPER_DECISION_MS, PAPER_G, PAPER_S, TABLE_II, TABLE_III, paper_table
from dct.report.robustness import grid_point, robustness_grids, robustness_png
from dct.report.rows import ReportInputs, Row, collect_rows, gather, held_in_profile, load_row_metrics
from dct.report.tables import ALL_METRICS, wins_and_losses
from dct.report.timing import decision_time_lines

__all__ = [
    "ALL_METRICS", "CURVE_BINS", "METHODS", "METHOD_LABELS", "NOT_RUN", "PAPER_DECISION_MS", "PAPER_G",
    "PAPER_S", "SECTIONS", "TABLE_II", "TABLE_III", "ReportInputs", "Row", "build_report", "collect_rows",
    "decision_time_lines", "gather", "grid_point", "header", "held_in_profile", "load_row_metrics",
    "md_table", "metric_table", "paper_table", "reward_band", "reward_curves_png", "robustness_grids",
    "robustness_png", "train_summaries", "wins_and_losses", "write_report",
]  # fmt: skip
