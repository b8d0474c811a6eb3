"""dct replay: SUMO inputs made from a run's log, and headless sumo replaying them where the log says."""

import subprocess
import xml.etree.ElementTree as ET

import pytest
from typer.testing import CliRunner

from dct.cli.main import app
from dct.sim.replay import FCD_FILE, sumo_command, sumo_env
from dct.sim.sumo_net import sumo_binary

RUNNER = CliRunner()
SMALL = ["--set", "eval.profiles=[i80_0400_veh2139]", "--set", "eval.seeds=[0, 1]", "--set", "leader.window_steps=60"]


def _positions(fcd_path):
    """(time, vehicle id) -> lane position of a SUMO fcd file."""
    out = {}
    for ts in ET.parse(fcd_path).getroot().iter("timestep"):
        t = round(float(ts.get("time")), 3)
        for v in ts.iter("vehicle"):
            out[(t, v.get("id"))] = (float(v.get("pos")), v.get("lane"))
    return out


@pytest.fixture
def numpy_run(runs_dir):
    res = RUNNER.invoke(app, ["eval", "recipes/demo/path-cacc.yaml", *SMALL, "-q"])
    assert res.exit_code == 0, res.output
    (run_dir,) = runs_dir.iterdir()
    return run_dir


@pytest.mark.slow  # spawns sumo
def test_replay_of_a_numpy_run_is_accepted_by_sumo_and_puts_vehicles_where_the_log_says(numpy_run, tmp_path):
    from dct.analysis.episodes import episodes_from_run

    res = RUNNER.invoke(app, ["replay", numpy_run.name[:24]])
    assert res.exit_code == 0, res.output
    folder = numpy_run / "replay"
    for name in ("replay.sumocfg", "replay.net.xml", "replay.rou.xml", FCD_FILE, "replay.view.xml"):
        assert (folder / name).is_file(), name
    logged = _positions(folder / FCD_FILE)
    traces = episodes_from_run(numpy_run, ())
    assert len(traces) == 2  # two seeds -> two roads, side by side
    first = traces[1]
    t, x = round(float(first.t_s[10]), 3), float(first.position_m[10, 3])
    assert logged[(t, "p1.3")] == (pytest.approx(x, abs=1e-3), "road1_0")

    out_fcd = tmp_path / "out.fcd.xml"
    done = subprocess.run([*sumo_command(folder / "replay.sumocfg", gui=False), "--fcd-output", str(out_fcd)], capture_output=True,
                          text=True, env=sumo_env(), timeout=120)
    assert done.returncode == 0, done.stderr
    assert "Error" not in done.stderr
    replayed = _positions(out_fcd)
    # every logged vehicle-step is simulated, on the logged lane, at the logged position (SUMO writes 2 decimals)
    assert set(logged) <= set(replayed)
    worst = max(abs(replayed[k][0] - p) for k, (p, _) in logged.items())
    assert worst <= 0.006
    assert all(replayed[k][1] == lane for k, (_, lane) in logged.items())


def test_replay_filters_and_gui_without_display(numpy_run, monkeypatch):
    res = RUNNER.invoke(app, ["replay", numpy_run.name, "--episode", "7"])
    assert res.exit_code == 2 and "no episode" in res.output
    res = RUNNER.invoke(app, ["replay", numpy_run.name, "--episode", "1", "--out", str(numpy_run / "r1")])
    assert res.exit_code == 0, res.output
    text = (numpy_run / "r1" / FCD_FILE).read_text()
    assert 'id="p0.0"' in text and 'id="p1.0"' not in text  # one episode: one road
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    res = RUNNER.invoke(app, ["replay", numpy_run.name, "--gui"])
    assert res.exit_code == 2
    assert res.output.count("\n") == 1 and "DISPLAY" in res.output


def test_sumo_gui_ships_with_the_wheel():
    assert sumo_binary("sumo-gui").is_file()
