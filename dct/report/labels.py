"""The methods a report knows, in table order, and how it names them."""

from __future__ import annotations

# derived from dct.methods after merge: the method registry owns the names and labels
METHODS = ("dct-marl", "dec-marl", "leb-marl", "d3pg", "dwoc", "acc", "path-cacc", "ploeg-cacc")
METHOD_LABELS = {
    "dct-marl": "DCT-MARL", "dec-marl": "DEC-MARL", "leb-marl": "LEB-MARL", "d3pg": "D3PG", "dwoc": "DWOC",
    "acc": "ACC", "path-cacc": "PATH CACC", "ploeg-cacc": "Ploeg CACC",
}  # fmt: skip


def label(method: str) -> str:
    """The method's label, or its name for a method the report does not know."""
    return METHOD_LABELS.get(method, method)


def method_order(method: str) -> int:
    """Sort key: the known methods in table order, then the rest."""
    return METHODS.index(method) if method in METHODS else len(METHODS)
