"""The methods a report knows, in table order, and how it names them (both from the method registry)."""

from __future__ import annotations

from dct.methods import METHOD_LABELS, METHOD_NAMES, label

METHODS = METHOD_NAMES

__all__ = ["METHODS", "METHOD_LABELS", "label", "method_order"]


def method_order(method: str) -> int:
    """Sort key: the known methods in table order, then the rest."""
    return METHODS.index(method) if method in METHODS else len(METHODS)
