"""`dct export`: a run's log as tables (parquet/csv) or TensorBoard scalars."""

from __future__ import annotations


def export_command() -> None:
    """placeholder"""
