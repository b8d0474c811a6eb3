"""The README's headline table is read from a generated results page: every number in it must equal the
number in the same row and column of the page it cites, so the front door cannot drift from the results."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
README = ROOT / "README.md"
START, END = "<!-- headline:start -->", "<!-- headline:end -->"
_LINK = re.compile(r"\]\((docs/results/[^)#\s]+\.md)\)")
_NUMBER = re.compile(r"-?\d+(?:\.\d+)?")


def headline_block(readme_text: str) -> str:
    """The text between the headline markers (exactly one pair)."""
    assert readme_text.count(START) == 1 and readme_text.count(END) == 1, "one headline:start/end pair"
    block = readme_text.split(START, 1)[1].split(END, 1)[0]
    return block


def markdown_tables(text: str) -> list[tuple[list[str], list[list[str]]]]:
    """Every pipe table of `text`: (header cells, body rows), cells stripped of bold markers."""
    tables, lines = [], text.splitlines()
    i = 0
    while i < len(lines):
        if lines[i].lstrip().startswith("|") and i + 1 < len(lines) and re.match(r"^\s*\|[\s|:-]+\|\s*$", lines[i + 1]):
            header = _cells(lines[i])
            body, i = [], i + 2
            while i < len(lines) and lines[i].lstrip().startswith("|"):
                body.append(_cells(lines[i]))
                i += 1
            tables.append((header, body))
        else:
            i += 1
    return tables


def _cells(line: str) -> list[str]:
    return [c.strip().replace("**", "") for c in line.strip().strip("|").split("|")]


def _keyed_rows(header: list[str], body: list[list[str]]) -> dict[tuple[str, str], dict[str, str]]:
    """Rows keyed by (Method, Split); a blank Method cell continues the row above (the report's layout)."""
    rows, method = {}, ""
    for cells in body:
        row = dict(zip(header, cells, strict=False))
        method = row.get("Method") or method
        rows.setdefault((method, row.get("Split", "")), row)
    return rows


def headline_mismatches(readme_text: str, root: Path) -> list[str]:
    """Where the README's headline differs from the page it cites (empty: every number agrees)."""
    block = headline_block(readme_text)
    links = _LINK.findall(block)
    assert links, "the headline cites its generated results page (a docs/results/... .md link)"
    page = root / links[0]
    assert page.is_file(), f"the headline's source page {links[0]} exists"
    tables = markdown_tables(block)
    assert len(tables) == 1, "the headline holds one table"
    header, body = tables[0]
    assert "Method" in header and len(body) >= 4
    sources = [
        _keyed_rows(h, b) for h, b in markdown_tables(page.read_text(encoding="utf-8")) if set(header) <= set(h)
    ]
    assert sources, f"{links[0]} has a table with the columns {header}"
    problems = []
    for row in _keyed_rows(header, body).items():
        (method, split), cells = row
        source = next((s[(method, split)] for s in sources if (method, split) in s), None)
        if source is None:
            problems.append(f"{method} / {split}: no such row in {links[0]}")
            continue
        for column in header:
            if column in ("Method", "Split"):
                continue
            mine, theirs = _NUMBER.findall(cells[column]), _NUMBER.findall(source[column])
            if mine != theirs or (not mine and cells[column] != source[column]):  # a text cell: equal text
                problems.append(f"{method} / {split} / {column}: README {cells[column]!r}, page {source[column]!r}")
    return problems


def test_the_readme_headline_equals_its_generated_page() -> None:
    assert headline_mismatches(README.read_text(encoding="utf-8"), ROOT) == []


def test_the_headline_names_the_main_methods_beside_the_bound() -> None:
    header, body = markdown_tables(headline_block(README.read_text(encoding="utf-8")))[0]
    methods = " ".join(cells[0] for cells in body)
    for name in ("DCT-MARL", "PATH CACC", "LQR-CACC", "DMPC-CACC", "preview bound"):
        assert name in methods
    assert any("all CAVs" in h for h in header) and any("gap to bound" in h for h in header)


def test_a_drifted_number_is_caught() -> None:
    text = README.read_text(encoding="utf-8")
    block = headline_block(text)
    row = next(line for line in block.splitlines() if line.startswith("| DCT-MARL"))
    first = _NUMBER.search(row.split("|")[4])  # the all-CAV S_i of the first DCT-MARL row
    drifted_row = row.replace(first.group(0), f"{float(first.group(0)) + 0.001:.4f}", 1)
    drifted_block = block.replace(row, drifted_row, 1)
    assert drifted_block != block
    problems = headline_mismatches(text.replace(block, drifted_block), ROOT)
    assert len(problems) == 1 and "DCT-MARL" in problems[0]


def test_a_row_the_page_does_not_have_is_caught() -> None:
    text = README.read_text(encoding="utf-8")
    block = headline_block(text)
    renamed = block.replace("| PATH CACC: ", "| PATH CACD: ", 1)
    assert renamed != block
    (problem,) = headline_mismatches(text.replace(block, renamed), ROOT)
    assert problem.startswith("PATH CACD: ") and "no such row" in problem


def test_the_readme_fits_one_screenful_of_sections() -> None:
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 220
    headings = [line for line in lines if line.startswith("## ")]
    assert headings == ["## Two commands", "## Headline", "## A tour", "## Performance", "## Where to go next"]


def test_the_readme_performance_figures_are_the_performance_page_figures() -> None:
    """The README quotes the performance page's table (issue 35): every figure in its table is in the
    page's, so the two cannot drift apart."""
    text = README.read_text(encoding="utf-8")
    section = text.split("## Performance", 1)[1].split("\n## ", 1)[0]
    ((header, rows),) = markdown_tables(section)
    page = (ROOT / "docs" / "reference" / "performance.md").read_text(encoding="utf-8")
    page_table = page.split("| what | figure | target | printed by |", 1)[1].split("\n\n", 1)[0]
    page_figures = set(re.findall(r"\d[\d,.]*×", page_table))
    quoted = {f for row in rows for f in re.findall(r"\d[\d,.]*×", row[1])}
    assert header[:2] == ["what", "figure"] and len(quoted) >= 5
    assert quoted <= page_figures, quoted - page_figures


@pytest.mark.parametrize("marker", [START, END])
def test_a_missing_marker_fails(marker: str) -> None:
    with pytest.raises(AssertionError):
        headline_block(README.read_text(encoding="utf-8").replace(marker, ""))
