"""The fast face: `dct --help`, `dct runs` and tab completion load none of the heavy packages."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# what only training, evaluation, figures, sweeps, tuning or SUMO need
HEAVY = ("torch", "ray", "matplotlib", "pandas", "pyarrow", "optuna", "libsumo", "traci", "sumolib")
# not heavy packages, but each costs a large share of the --help budget (3x `import typer, rich, pydantic`)
SLOW = ("numpy", "dct.core.recipe", "dct.record.reader")
# what listing the commands does not need: the method registry builds the recipe's pydantic models at import
# (dct.core.section), the run registry (which `dct runs` needs) loads YAML, hashing and sockets; dct.cli.common
# reads the choice names of --status and --kind from dct.analysis.names instead. (pydantic.main is typer's own
# business: its completion builds pydantic adapters for the options.)
NOT_FOR_HELP = ("dct.methods", "dct.registry", "dct.core.section", "yaml", "rich.progress")


def imported_modules(args: list[str], tmp_path: Path, env: dict[str, str] | None = None) -> tuple[set[str], str]:
    """The modules `python -X importtime -c <dct's console script> ARGS` imports, and its stdout."""
    script = "import sys; sys.argv[0] = 'dct'; from dct.cli.main import main; main()"
    run_env = {**os.environ, "PYTHONPATH": str(ROOT), "DCT_RUNS_DIR": str(tmp_path / "runs"), **(env or {})}
    done = subprocess.run([sys.executable, "-X", "importtime", "-c", script, *args], capture_output=True,
                          text=True, env=run_env, cwd=tmp_path, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    names = {line.rsplit("|", 1)[1].strip() for line in done.stderr.splitlines() if line.startswith("import time:")}
    return names, done.stdout


def loaded(names: set[str], wanted: tuple[str, ...]) -> list[str]:
    return sorted(w for w in wanted if any(n == w or n.startswith(w + ".") for n in names))


@pytest.mark.slow  # processes
@pytest.mark.parametrize("args", [["--help"], ["runs"], ["runs", "--json"]], ids=" ".join)
def test_cheap_commands_import_no_heavy_package(args, tmp_path):
    names, out = imported_modules(args, tmp_path)
    assert "typer" in names and "dct.cli.main" in names  # the parse saw the imports at all
    assert loaded(names, HEAVY) == []
    assert loaded(names, SLOW) == []
    assert ("Commands" in out) if args == ["--help"] else ("0 run(s)" in out or out.strip() == "[]")
    if args == ["--help"]:
        assert loaded(names, NOT_FOR_HELP) == []


@pytest.mark.slow  # a process
def test_python_dash_m_dct_help_imports_no_heavy_package(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-X", "importtime", "-m", "dct", "--help"], capture_output=True,
                          text=True, env=env, cwd=tmp_path, timeout=120)
    assert done.returncode == 0 and "runs" in done.stdout
    names = {line.rsplit("|", 1)[1].strip() for line in done.stderr.splitlines() if line.startswith("import time:")}
    assert "dct.cli.main" in names
    assert loaded(names, HEAVY) == []


@pytest.mark.slow  # processes
def test_tab_completion_works_and_stays_light(tmp_path):
    names, out = imported_modules([], tmp_path, {"_DCT_COMPLETE": "complete_bash", "COMP_WORDS": "dct ru",
                                                 "COMP_CWORD": "1"})
    assert out.split() == ["runs"]
    assert loaded(names, HEAVY) == [] and loaded(names, SLOW) == [] and loaded(names, NOT_FOR_HELP) == []
    names, out = imported_modules([], tmp_path, {"_DCT_COMPLETE": "complete_bash",
                                                 "COMP_WORDS": "dct compare --stat ", "COMP_CWORD": "3"})
    assert out.split() == ["mean", "iqm"]
    assert loaded(names, HEAVY) == []


@pytest.mark.slow  # a process
def test_recipe_check_imports_no_heavy_package(tmp_path):
    names, out = imported_modules(["recipe", "check", str(ROOT / "recipes" / "quickstart.yaml")], tmp_path)
    assert "algo:" in out
    assert loaded(names, HEAVY) == []


def test_cli_choice_names_are_the_analysis_names():
    from dct.analysis.compare import STATS
    from dct.analysis.metrics import METRICS
    from dct.analysis.names import METRIC_NAMES
    from dct.analysis.names import STATS as CLI_STATS
    from dct.cli.common import MetricName, StatName

    assert tuple(METRICS) == METRIC_NAMES
    assert STATS == CLI_STATS == tuple(s.value for s in StatName)
    assert tuple(m.value for m in MetricName) == tuple(METRICS)


def test_cli_run_status_and_kind_names_are_the_registry_names():
    from typing import get_args

    from dct.cli.common import RunKindName, RunStatus
    from dct.core.run_states import DERIVED_STATUSES, RUN_KINDS
    from dct.registry import STATUSES, RunKind

    assert get_args(RunKind) == RUN_KINDS  # the Literal type cannot be built from the tuple
    assert not set(DERIVED_STATUSES) & set(STATUSES)
    assert tuple(s.value for s in RunStatus) == (*STATUSES, *DERIVED_STATUSES)
    assert tuple(k.value for k in RunKindName) == get_args(RunKind)


def test_stress_leader_names_load_on_demand():
    import dct.loops.stress
    from dct.data.leaders import STRESS_LEADERS
    from dct.loops.stress import STRESS_LEADER_NAMES

    assert tuple(STRESS_LEADERS) == STRESS_LEADER_NAMES and len(STRESS_LEADER_NAMES) >= 5
    with pytest.raises(AttributeError):
        dct.loops.stress.NO_SUCH_NAME  # noqa: B018 - the module's __getattr__ still refuses other names


def test_sweep_with_ray_but_no_ray_installed_is_one_line_naming_the_extra(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from dct.cli.main import app
    from dct.core.errors import DctError
    from dct.sweep.backends import RayBackend

    monkeypatch.setitem(sys.modules, "ray", None)  # as if not installed: importing and looking it up both fail
    runs = tmp_path / "runs"
    result = CliRunner().invoke(app, ["sweep", str(ROOT / "recipes" / "sweeps" / "tiny.yaml"), "--ray", "local",
                                      "--runs-dir", str(runs)])
    assert result.exit_code == 1
    assert result.output.strip().splitlines() == ["error: --ray needs Ray, which a plain install leaves out: "
                                                  "pip install 'dct[ray]'"]
    assert not (runs / "sweeps").exists()  # checked before the sweep is created
    with pytest.raises(DctError, match=r"pip install 'dct\[ray\]'"):
        RayBackend("local", 1)


def test_the_blackout_choice_names_equal_the_suite():
    from dct.analysis.names import BLACKOUT_CASE_NAMES, EPISODE_SET_NAMES
    from dct.loops.blackout import BLACKOUT_CASES, EPISODE_SETS

    assert tuple(BLACKOUT_CASES) == BLACKOUT_CASE_NAMES and tuple(EPISODE_SETS) == EPISODE_SET_NAMES
