"""The report's figures are the analysis figures: one off-screen Figure factory for both."""

from __future__ import annotations

from dct.analysis.figures import new_figure

__all__ = ["new_figure"]
