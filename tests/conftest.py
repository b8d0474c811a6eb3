"""Shared fixtures (helpers live in tests/helpers.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from tests.helpers import CACC, SMALL, constant_leader, make_recipe, run_cli  # noqa: F401  (re-exported for older imports)

_TERMINAL = pytest.MonkeyPatch()


def pytest_configure(config):
    """No terminal size in the environment while the tests run: rich fixes a console's width for good when
    COLUMNS is set as it is made, and dct's console is made when a test module imports the CLI, so a test
    that sets COLUMNS for one call (`env=` or monkeypatch) would get the import-time width instead. A shell
    rarely exports COLUMNS, but pytest-xdist's workers inherit COLUMNS=80 and LINES=24 from the controller
    (its readline sets them), which broke every width-dependent test there and only there."""
    for name in ("COLUMNS", "LINES"):
        _TERMINAL.delenv(name, raising=False)


def pytest_unconfigure(config):
    _TERMINAL.undo()


@pytest.hookimpl(wrapper=True)
def pytest_collection_modifyitems(config, items):
    """xdist_group, made to work. Before the other hooks: the tests of the `tiny` sweep share one group (a
    session fixture is made once per worker, and the sweep's spawned cells cost more than spreading those
    tests saves). After them, in a worker under --dist loadgroup: each grouped test's id gets the
    `@group` suffix the controller schedules by. pytest-xdist 3.8 adds it to `item._nodeid`, which
    pytest 9.2 no longer reads (the id is `item._id`), so without this every group was ignored and two
    Ray clusters could start at once."""
    for item in items:
        if "tiny" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group("tiny"))
    result = yield
    if getattr(config.option, "loadgroup", False):  # set in xdist workers only
        for item in items:
            groups = sorted({str(m.args[0] if m.args else m.kwargs.get("name", "default"))
                             for m in item.iter_markers("xdist_group")})  # fmt: skip
            if groups and "@" not in item.nodeid:
                try:
                    from _pytest.nodeid import NodeId  # pytest 9.2's; an older pytest took xdist's suffix
                except ImportError:  # a pytest with neither: the groups are lost, every test still runs
                    break
                item._id = NodeId.parse(f"{item.nodeid}@{'_'.join(groups)}")
    return result


@pytest.fixture(autouse=True)
def no_yardstick_rows(monkeypatch):
    """`dct eval` adds two yardstick evaluations to every table it prints: the suite's many evals are about
    other things, so they skip them (DCT_YARDSTICK=0); tests/test_eval_tables.py turns them back on."""
    monkeypatch.setenv("DCT_YARDSTICK", "0")


@pytest.fixture(scope="session", autouse=True)
def _dct_click_command_built_once():
    """typer's CliRunner.invoke rebuilds the click command of `dct` from every command's signature on each
    call (~40 ms, most of a cheap command's cost, and the suite makes well over a thousand calls); the app
    does not change while the tests run, so the command is built once (again if a command is added)."""
    import typer.main
    import typer.testing

    build, built = typer.main.get_command, {}

    def get_command(app):
        main = sys.modules.get("dct.cli.main")
        if main is None or app is not main.app:
            return build(app)  # a test's own Typer app: as typer does it
        key = (len(app.registered_commands), len(app.registered_groups))
        if key not in built:
            built.clear()
            built[key] = build(app)
        return built[key]

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(typer.testing, "_get_command", get_command)
        yield


@pytest.fixture(scope="session", autouse=True)
def _provenance_read_once():
    """A new run records the git state (two git processes) and the package versions (a metadata file
    each): ~30 ms a run, over a thousand runs in the suite. Neither changes while the tests run, so
    create_run gets a copy of one real answer each (test_registry checks both functions themselves)."""
    import copy
    import functools

    import dct.registry.runs as runs

    with pytest.MonkeyPatch.context() as mp:
        for name in ("git_state", "package_versions"):
            once = functools.cache(getattr(runs, name))
            mp.setattr(runs, name, lambda once=once: copy.deepcopy(once()))
        yield


@pytest.fixture
def runs_dir(tmp_path, monkeypatch):
    d = tmp_path / "runs"
    monkeypatch.setenv("DCT_RUNS_DIR", str(d))
    return d


@pytest.fixture
def one_torch_thread():
    """Small nets: intra-op threads only add contention (orders of magnitude on a loaded 2-core box)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def eval_run(tmp_path_factory):
    """One real classical eval run folder (2 episodes of 100 steps); tests copy it before damaging it."""
    import dct.loops.evaluate

    runs = tmp_path_factory.mktemp("runs")
    options = dct.loops.evaluate.recorder_options
    with pytest.MonkeyPatch.context() as mp:
        # small chunks (a long run's log has many): a cut then leaves whole episodes and a fragment
        mp.setattr(dct.loops.evaluate, "recorder_options", lambda r, i: {**options(r, i), "chunk_size": 1 << 14})
        run_cli("eval", CACC, *SMALL, "-q", "--runs-dir", runs)
    (run_dir,) = [p for p in runs.iterdir() if p.is_dir()]
    return run_dir


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    """recipes/sweeps/tiny.yaml run once (spawned cell processes) for every report test that reads it:
    (runs_dir, sweep id). Tests that alter its sweep.json put it back or work on a copy."""
    from dct.sweep import create_sweep, run_sweep

    runs_dir = tmp_path_factory.mktemp("tiny") / "runs"
    spec = Path(__file__).resolve().parents[1] / "recipes" / "sweeps" / "tiny.yaml"
    state = run_sweep(create_sweep(spec, runs_dir), runs_dir, jobs=2)
    assert state.data["status"] == "done"
    return runs_dir, state.id
