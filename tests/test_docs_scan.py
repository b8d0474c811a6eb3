"""README.md and docs/ state what is true now, for a reader with only a clone: no absolute paths of the
machine that wrote them, no links leaving the repository, no history narration (CHANGELOG.md holds the
history and is not scanned)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]

# an absolute path on some machine: a filesystem root a reader's clone does not have
_ABSOLUTE = re.compile(
    r"(?<![\w.~:/<>-])/(?:work|tmp|home|Users|root|mnt|opt|var|usr|etc|srv|private|scratch|data)/"
    r"|\b[A-Z]:\\[A-Za-z]"
)
# paths that are the same on every machine that has them (the Ray cluster image's home directory)
_ABSOLUTE_ALLOWED = ("/home/ray/",)
_URL = re.compile(r"\bhttps?://", re.IGNORECASE)
_SHARED = re.compile(r"\.\./shared\b")
_MD_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
_NARRATION = re.compile(r"\bsessions?\b|\bearlier machine\b|\blast time\b|\bre-?measured\b", re.IGNORECASE)
# real uses of the word "session": what a tool calls a session
_SESSION_ALLOWED = re.compile(r"\b(?:tmux|ssh|shell|terminal|login|browser|ray|python|interactive)\s+sessions?\b",
                              re.IGNORECASE)


def scanned_files(root: Path = ROOT) -> list[Path]:
    """README.md and every Markdown page under docs/."""
    return [root / "README.md", *sorted((root / "docs").rglob("*.md"))]


def violations(text: str, where: Path, root: Path = ROOT) -> list[str]:
    """Every forbidden pattern in `text` (a file at `where`), as 'line N: kind: excerpt'."""
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        for m in _ABSOLUTE.finditer(line):
            if not any(line.startswith(ok, m.start()) for ok in _ABSOLUTE_ALLOWED):
                out.append(f"line {n}: absolute path: {line[m.start():m.start() + 40]}")
        if _URL.search(line):
            out.append(f"line {n}: link leaving the repository: {line.strip()[:80]}")
        if _SHARED.search(line):
            out.append(f"line {n}: link leaving the repository (../shared): {line.strip()[:80]}")
        for m in _MD_LINK.finditer(line):
            target = m.group(1).split("#", 1)[0]
            if not target or _URL.match(target) or target.startswith("mailto:"):
                continue
            resolved = (where.parent / target).resolve()
            if not resolved.is_relative_to(root.resolve()):
                out.append(f"line {n}: link leaving the repository: {m.group(1)}")
        allowed = {a.span() for a in _SESSION_ALLOWED.finditer(line)}
        for m in _NARRATION.finditer(line):
            if not any(a <= m.start() < b for a, b in allowed):
                out.append(f"line {n}: history narration ({m.group(0)!r}; CHANGELOG.md holds history): "
                           f"{line.strip()[:80]}")
    return out


@pytest.mark.parametrize("path", scanned_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_the_docs_state_what_is_true_now(path: Path) -> None:
    assert violations(path.read_text(encoding="utf-8"), path) == []


def test_the_scan_covers_the_readme_and_the_site() -> None:
    names = {p.relative_to(ROOT).as_posix() for p in scanned_files()}
    assert {"README.md", "docs/index.md", "docs/model-choices.md", "docs/results/README.md"} <= names
    assert "CHANGELOG.md" not in names


PAGE = ROOT / "docs" / "how-to" / "page.md"


@pytest.mark.parametrize(
    ("text", "kind"),
    [
        ("dct report ID --runs-dir /work/runs8", "absolute path"),
        ("the registry at `/tmp/abl/runs`", "absolute path"),
        ("see /home/alice/dct/recipes", "absolute path"),
        ("stored in C:\\Users\\me", "absolute path"),
        ("the paper is at https://example.org/paper.pdf", "link leaving the repository"),
        ("[the site](http://example.com)", "link leaving the repository"),
        ("[design](../shared/DESIGN.md)", "link leaving the repository"),
        ("[elsewhere](../../../outside.md)", "link leaving the repository"),
        ("measured in the fifth session", "history narration"),
        ("as in earlier sessions", "history narration"),
        ("on the earlier machine it took 18 min", "history narration"),
        ("faster than last time", "history narration"),
        ("re-measured on a clean clone", "history narration"),
        ("Remeasured with the layer on", "history narration"),
    ],
)
def test_the_scan_fails_on_each_forbidden_pattern(text: str, kind: str) -> None:
    found = violations(f"Some text.\n{text}\n", PAGE)
    assert len(found) == 1 and found[0].startswith(f"line 2: {kind}"), found


@pytest.mark.parametrize(
    "text",
    [
        "`ray attach docs/ray/cluster.yaml --tmux` opens the driver's tmux session",
        "the runs land on the head, in `/home/ray/dct/runs`",
        "MCAP topics such as `/platoon/state` and `/comm/delay`",
        "files under `dct/data/ngsim/` and `runs/<id>/log.mcap`",
        "[the channel](../concepts/channel.md) and [results](../results/README.md#results)",
        "the registry's `.lock` holds the writer's pid, host and since",
    ],
)
def test_the_scan_lets_real_uses_through(text: str) -> None:
    assert violations(text, PAGE) == []


def test_every_link_of_the_readme_resolves() -> None:
    # the site's links are checked by `mkdocs build --strict`; the README is not part of the site
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    targets = [m.group(1).split("#", 1)[0] for m in _MD_LINK.finditer(text)]
    assert targets, "the README links into the site"
    assert [t for t in targets if not (ROOT / t).exists()] == []


# a document a reader's clone does not have: the maintainers' design and style notes beside the repository
_OUTSIDE_DOC = re.compile(r"\bDESIGN\b|\bSTYLE\.md\b|\.\./shared\b")


def _rendered_sources(root: Path = ROOT) -> list[Path]:
    """The source files whose docstrings docs/reference/api.md renders into the site (`::: dotted.name`)."""
    out = []
    for name in re.findall(r"^::: ([\w.]+)", (root / "docs" / "reference" / "api.md").read_text(), re.M):
        parts = name.split(".")
        while parts:
            base = root.joinpath(*parts)
            found = next((p for p in (base.with_suffix(".py"), base / "__init__.py") if p.is_file()), None)
            if found:
                out.append(found)
                break
            parts.pop()  # a member of a module: its module's file
    return out


def user_material(root: Path = ROOT) -> list[Path]:
    """What a user reads besides the pages: the rendered sources, the recipes, pyproject.toml."""
    return [*_rendered_sources(root), *sorted((root / "recipes").rglob("*.yaml")), root / "pyproject.toml"]


def test_the_api_page_renders_the_sources_the_scan_reads() -> None:
    names = {p.relative_to(ROOT).as_posix() for p in _rendered_sources()}
    assert {"dct/interop/pettingzoo.py", "dct/analysis/metrics.py", "dct/core/errors.py"} <= names


@pytest.mark.parametrize("path", user_material(), ids=lambda p: str(p.relative_to(ROOT)))
def test_user_material_names_no_document_outside_the_repository(path: Path) -> None:
    lines = path.read_text(encoding="utf-8").splitlines()
    assert [f"line {n}: {line.strip()[:80]}" for n, line in enumerate(lines, 1) if _OUTSIDE_DOC.search(line)] == []


@pytest.mark.parametrize("text", ["metrics of DESIGN section 6", "see ../shared/notes", "as STYLE.md says"])
def test_the_outside_document_pattern_catches_each_form(text: str) -> None:
    assert _OUTSIDE_DOC.search(text)
