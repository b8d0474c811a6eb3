"""The house rules the code itself can be held to: method identity from the registry only, an import
graph without cycles (imports inside functions counted), and a package map in the docs that matches the
tree."""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from dct.methods import METHODS
from tests.import_graph import import_cycles, import_graph

ROOT = Path(__file__).resolve().parents[1]
REGISTRY = ROOT / "dct" / "methods.py"


def method_name_literals(root: Path, names: set[str]) -> list[str]:
    """`path:line: 'name'` of every string constant (f-string parts too) equal to a method name, in the
    library's modules but the registry."""
    found = []
    for path in sorted((root / "dct").rglob("*.py")):
        if path == root / "dct" / "methods.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in names:
                found.append(f"{path.relative_to(root)}:{node.lineno}: {node.value!r}")
    return found


def test_no_method_name_literal_outside_the_registry():
    """Tables, figures, the demo, the timing table and the tuner ask dct/methods.py (its flags, its config
    classes) which method is which; a name written elsewhere is a second registry."""
    assert REGISTRY.is_file()
    assert method_name_literals(ROOT, set(METHODS)) == []


def test_the_literal_check_sees_a_literal(tmp_path):
    (tmp_path / "dct" / "report").mkdir(parents=True)
    (tmp_path / "dct" / "methods.py").write_text('NAMES = ("dct-marl",)\n')
    (tmp_path / "dct" / "report" / "x.py").write_text('def f(r):\n    return r.method == "dct-marl" or f"{r}" == "acc"\n')
    assert method_name_literals(tmp_path, set(METHODS)) == ["dct/report/x.py:2: 'dct-marl'", "dct/report/x.py:2: 'acc'"]


def test_no_import_cycles_counting_function_level_imports():
    """Every import of a dct module by a dct module, at module level or inside a function: no strongly
    connected group of more than one module (`python -m tests.import_graph` prints them)."""
    graph = import_graph(ROOT / "dct")
    assert len(graph) > 100 and any(graph.values())  # the walk found the package and its imports
    assert import_cycles(graph) == []


def test_the_cycle_count_sees_a_function_level_cycle(tmp_path):
    pkg = tmp_path / "dct"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from dct.sub import b\n")
    (pkg / "sub" / "b.py").write_text("def f():\n    from ..c import g\n    return g\n")
    (pkg / "c.py").write_text("def g():\n    import dct.a\n")
    assert import_cycles(import_graph(pkg)) == [["dct.a", "dct.c", "dct.sub.b"]]


def test_the_wire_contract_names_every_computed_metric():
    """record.schemas lists the EpisodeSummary metrics (below analysis); analysis.metrics computes them."""
    from dct.analysis.metrics import METRICS
    from dct.record.schemas import EPISODE_METRICS

    assert tuple(METRICS) == EPISODE_METRICS


def test_the_layers_contract_holds():
    """pyproject's import-linter `layers` contract (what `make lint` and CI run), here too for `make test`."""
    pytest.importorskip("importlinter")  # dev extra
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent)) or shutil.which("lint-imports")
    if exe is None:
        pytest.skip("lint-imports is not on PATH")
    done = subprocess.run([exe, "--no-cache"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:]
    assert "1 kept, 0 broken" in done.stdout


DEVELOPMENT = ROOT / "docs" / "reference" / "development.md"
ROOT_MODULES_MAX = 4  # besides __init__ and __main__ (issue 29: the root holds the public API only)


def house_tree(package_dir: Path) -> set[str]:
    """`dct/x/` for each package and `dct/x.py` for each module directly under package_dir (the entry
    points __init__ and __main__ aside), as the map of the house names them."""
    out = set()
    for p in package_dir.iterdir():
        if p.is_dir() and (p / "__init__.py").exists():
            out.add(f"dct/{p.name}/")
        elif p.suffix == ".py" and p.stem not in ("__init__", "__main__"):
            out.add(f"dct/{p.name}")
    return out


def house_map(markdown: str) -> set[str]:
    """The `dct/...` entries in the first column of the table under **Map of the house.**"""
    section = markdown.split("**Map of the house.**", 1)[1]
    entries = set()
    for line in section.splitlines():
        if line.startswith("|") and not line.startswith("|---"):
            first = line.split("|")[1]
            entries |= set(re.findall(r"`(dct/[\w/.]+)`", first))
        elif entries and not line.startswith("|"):
            break  # the table ended
    return entries


def test_the_house_map_lists_exactly_the_packages_and_root_modules():
    assert house_map(DEVELOPMENT.read_text(encoding="utf-8")) == house_tree(ROOT / "dct")


def test_the_house_map_check_sees_a_missing_and_a_stale_entry(tmp_path):
    pkg = tmp_path / "dct"
    (pkg / "loops").mkdir(parents=True)
    (pkg / "loops" / "__init__.py").write_text("")
    (pkg / "data").mkdir()  # a folder without __init__ is no package
    for name in ("__init__.py", "__main__.py", "methods.py"):
        (pkg / name).write_text("")
    doc = "**Map of the house.**\n\n| folder | owns |\n|---|---|\n| `dct/methods.py`, `dct/loops/env.py` | x |\n\nafter\n"
    assert house_tree(pkg) == {"dct/loops/", "dct/methods.py"}
    assert house_map(doc) == {"dct/methods.py", "dct/loops/env.py"}


def test_few_modules_sit_at_the_root():
    loose = sorted(p.name for p in (ROOT / "dct").glob("*.py") if p.stem not in ("__init__", "__main__"))
    assert len(loose) <= ROOT_MODULES_MAX, loose
