"""Every results page says how to regenerate it, with relative paths and the default runs dir, and a page
written by `dct report` has the shape `dct report` writes today (run here on the tiny sweep)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
RESULTS = ROOT / "docs" / "results"
PAGES = sorted(p for p in RESULTS.rglob("README.md") if p != RESULTS / "README.md")
_FENCE = re.compile(r"```[^\n]*\n(.*?)```", re.S)
_COMMAND = re.compile(r"^\s*(?:[A-Z_]+=\S+\s+)*(?:dct|python)\s", re.M)


def _commands(text: str) -> list[str]:
    """Command lines of the page's code blocks (fenced or indented by four spaces)."""
    blocks = _FENCE.findall(text) + re.findall(r"((?:^    \S.*\n)+)", text, re.M)
    return [line.strip() for block in blocks for line in block.splitlines() if _COMMAND.match(line)]


def _generated_by_report(text: str) -> bool:
    return "## The fair comparison" in text and "Produced by these commands" in text


# pages written by an earlier `dct report` layout whose registries are not kept: each says so at its top
# (STALE_NOTE) until its commands are rerun; a page that goes stale without the note, or keeps the note
# once regenerated, fails below
STALE_NOTE = "**Stale layout:**"
STALE = {"paper-1m-sweep/README.md", "fair/README.md", "residual/report/README.md"}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(RESULTS)))
def test_every_results_page_names_the_commands_that_regenerate_it(page: Path) -> None:
    commands = _commands(page.read_text(encoding="utf-8"))
    assert commands, "a command block (dct ... / python ...) that regenerates the page"
    assert not [c for c in commands if "--runs-dir" in c], "the default runs dir: no --runs-dir"


def test_the_index_links_every_results_page() -> None:
    index = (RESULTS / "README.md").read_text(encoding="utf-8")
    linked = {(RESULTS / target).resolve() for target in re.findall(r"\]\(([^)#]+\.md)\)", index)}
    missing = [str(p.relative_to(RESULTS)) for p in PAGES if p.resolve() not in linked]
    assert missing == []


def _shape(md: str) -> tuple[list[str], str]:
    """Section titles (a profile name in a title aside) and the fair comparison's header row."""
    titles = [re.sub(r" \(profile [^)]*\)$", "", line) for line in md.splitlines() if line.startswith("## ")]
    fair = md.split("## The fair comparison", 1)[1]
    header = next(line for line in fair.splitlines() if line.startswith("| Method"))
    return titles, header


@pytest.mark.slow  # the tiny fixture runs a sweep: spawned cell processes
def test_a_report_of_the_tiny_sweep_has_the_shape_of_every_generated_page(tiny, tmp_path):
    from dct.report import build_report

    runs_dir, sweep_id = tiny
    md, _ = build_report([sweep_id], runs_dir, tmp_path / "out", command="dct report X --out Y")
    generated = [p for p in PAGES if _generated_by_report(p.read_text(encoding="utf-8"))]
    assert {p.relative_to(RESULTS).as_posix() for p in generated} >= {"paper-1m-sweep/README.md", "fair/README.md"}
    for page in generated:
        name, text = page.relative_to(RESULTS).as_posix(), page.read_text(encoding="utf-8")
        if name in STALE:
            assert STALE_NOTE in text.split("\n## ", 1)[0], name
            assert _shape(text) != _shape(md), f"{name} has today's shape: drop its stale note and its STALE entry"
        else:
            assert STALE_NOTE not in text, name
            assert _shape(text) == _shape(md), name
