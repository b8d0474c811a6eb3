"""One look per method, the same in every figure: a colour and a line style (bars: a hatch).

A method's slot is its place in the registry (`dct.methods.METHOD_NAMES`): slot k has colour
COLOURS[k % 12] and line style DASHES[k // 12 % 4], so the first twelve methods differ by colour alone
and a longer registry goes on with dashed lines. A name the registry does not know (a plugin, a recipe
slug) gets a slot from a hash of its name, stable across runs and figures. Within one figure no two
series share colour and style: a series whose look is taken (two runs of one method, a hash that lands
on a registered method's slot) moves to the next free style of its colour, then to the next colour.
"""

from __future__ import annotations

import re
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

# tab10 and two more far from all of them (near-black, navy): twelve colours told apart in print
COLOURS = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
    "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#222222", "#00008b",
)  # fmt: skip
DASHES = ("-", "--", ":", "-.")
HATCHES = ("", "//", "..", "xx")  # the bar equivalent of DASHES
N_LOOKS = len(COLOURS) * len(DASHES)


@dataclass(frozen=True)
class Look:
    """How one series is drawn."""

    color: str
    linestyle: str
    hatch: str

    def line(self) -> dict:
        """Keyword arguments of Axes.plot."""
        return {"color": self.color, "linestyle": self.linestyle}

    def bar(self) -> dict:
        """Keyword arguments of Axes.bar (the hatch drawn in a darker edge colour)."""
        return {"color": self.color, "hatch": self.hatch, "edgecolor": "#333333" if self.hatch else self.color}


def _registry() -> tuple[tuple[str, ...], dict[str, str]]:
    from dct.methods import METHOD_LABELS, METHOD_NAMES

    return METHOD_NAMES, METHOD_LABELS


def method_of(label: str) -> str | None:
    """The registered method a series label names: its name or printed label, exactly or as a word of
    the label (`demo-path-cacc·3f2a1c`, `DCT-MARL (seed 0)`); the longest such wins; None if none."""
    names, labels = _registry()
    text = label.strip().lower()
    best: tuple[int, str] | None = None
    for name in names:
        for word in {name.lower(), labels.get(name, name).lower()}:
            if re.search(rf"(?<![a-z0-9]){re.escape(word)}(?![a-z0-9])", text) and (best is None or len(word) > best[0]):
                best = (len(word), name)
    return None if best is None else best[1]


def slot(label: str) -> int:
    """The label's method's registry index, or a stable hash of the label for an unregistered name."""
    names, _ = _registry()
    name = method_of(label)
    if name is not None:
        return names.index(name)
    return zlib.crc32(label.strip().lower().encode()) % N_LOOKS


def _look(k: int) -> Look:
    dash = k // len(COLOURS) % len(DASHES)
    return Look(COLOURS[k % len(COLOURS)], DASHES[dash], HATCHES[dash])


def method_look(label: str) -> Look:
    """The look of one label taken alone (a figure with several series uses looks())."""
    return _look(slot(label))


def looks(labels: Sequence[str]) -> list[Look]:
    """The looks of a figure's series, in order: each its method's unless already taken in this figure."""
    taken: set[int] = set()
    out = []
    for label in labels:
        k = slot(label) % N_LOOKS
        # its own look, the other styles of its colour, then every other look in turn
        candidates = [k + j * len(COLOURS) for j in range(len(DASHES))] + [k + j for j in range(1, N_LOOKS)]
        k = next((c % N_LOOKS for c in candidates if c % N_LOOKS not in taken), k)
        taken.add(k)
        out.append(_look(k))
    return out
