"""Logs open in Foxglove: every message of every topic of a real eval log (the 3D scene, on by default,
included) validates against the schema the viewer uses, documented message paths resolve, and logs
written before schema v2 read as v2 with the same numbers."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from foxglove import messages as fm

from dct.analysis.episodes import episodes_from_messages
from dct.analysis.loaders import load_traces
from dct.analysis.metrics import run_metrics
from dct.controllers.factory import make_controller
from dct.core.recipe import load_recipe
from dct.loops.evaluate import evaluate
from dct.record.foxglove_rules import violations
from dct.record.options import recorder_options, run_start_ns
from dct.record.reader import read_log
from dct.record.scene import error_colors
from dct.record.schemas import SCHEMA_PREFIX, STEP_TOPICS, TOPICS
from dct.record.writer import McapRecorder
from tests.foxglove_check import log_problems
from tests.helpers import make_arrays

FIXTURES = Path(__file__).parent / "fixtures" / "v1"
README = Path(__file__).parents[1] / "docs" / "concepts" / "foxglove.md"  # the page that documents the paths
LAYOUT = Path(__file__).parents[1] / "docs" / "foxglove-layout.json"
STEP_NS = 100_000_000


@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    """The v1 fixture's eval (60 steps, cv2x, 2 seeds) run again by this code; record.scene unset, as
    a user leaves it (the fixture predates the option)."""
    recipe = load_recipe(FIXTURES / "eval-cv2x" / "resolved.yaml", ["record.scene=null"])
    assert recipe.record.scene is None
    return evaluate(recipe, tmp_path_factory.mktemp("runs"), make_controller(recipe))


# ----------------------------------------------------------------------------- the rules
def test_rules_catch_what_the_v1_schemas_had() -> None:
    schemas = read_log(FIXTURES / "synthetic.mcap").schemas
    found = {topic: "; ".join(violations(schema)) for topic, schema in schemas.items()}
    assert "$.gap_m[]" in found["/platoon/state"]  # anyOf [number, null] items
    assert "$.delay_ms[]" in found["/comm/delay"]  # arrays of arrays
    assert "$.losses: object without properties" in found["/train/update"]
    assert "$.metrics: object without properties" in found["/train/episode"]
    assert violations({"type": "object", "properties": {"e": {"oneOf": [{"const": 0}, {"const": 1}]}}}) == []
    assert violations({"type": "object", "properties": {"e": {"type": ["number", "null"]}}})


def test_every_message_of_every_topic_of_an_eval_log_validates_against_the_viewers_schema(real_run) -> None:
    """The scene is on by default in eval logs, and every topic (scene included) passes foxglove_check."""
    counts, problems = log_problems(real_run.log_path)
    assert problems == []
    assert set(counts) == {*TOPICS, "/scene/env0", "/tf"} - {"/train/update"}  # seeds run one after another
    assert counts["/scene/env0"] == counts["/platoon/state"] == counts["/tf"] > 0
    data = read_log(real_run.log_path, ["/platoon/state"])
    names = data.schema_names
    assert names["/platoon/state"] == SCHEMA_PREFIX + "PlatoonState"
    assert names["/scene/env0"] == "foxglove.SceneUpdate" and names["/tf"] == "foxglove.FrameTransforms"
    assert data.binary_schemas["/scene/env0"] == ("protobuf", bytes(fm.SceneUpdate.get_schema().data))
    # log_time: the run's wall-clock start + simulation time (the viewer's clock reads the run's date)
    start_ns = int(data.metadata["log"]["time_base_ns"])
    assert start_ns > 1.7e18
    first_ns, first = data.messages["/platoon/state"][0]
    assert first_ns == start_ns + round(first["t_s"] * 1e9)


def _tiny_log(path: Path, topic: str, name: str, encoding: str, schema: bytes, messages: list[bytes]) -> Path:
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        schema_id = w.register_schema(name=name, encoding=encoding, data=schema)
        channel = w.register_channel(topic=topic, message_encoding=encoding.replace("jsonschema", "json"),
                                     schema_id=schema_id)
        for data in messages:
            w.add_message(channel, 5_000_000_000, data, 0)
        w.finish()
    return path


def test_the_check_rejects_what_the_viewer_cannot_draw(tmp_path: Path) -> None:
    """The scene dct wrote before (JSON, its own partial schema: lines without colors and indices), a
    zero quaternion (protobuf's default orientation), per-point colours that miss points, a stamp off
    the log time and a frame /tf never publishes are each reported."""
    pose = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
    color = {"r": 1.0, "g": 0.0, "b": 0.0, "a": 1.0}
    old_line = {"type": 2, "pose": pose, "thickness": 0.1, "scale_invariant": False,
                "points": [pose["position"]] * 2, "color": color}
    old_entity = {"timestamp": {"sec": 5, "nsec": 0}, "frame_id": "env0", "id": "platoon",
                  "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "lines": [old_line],
                  **{k: [] for k in ("metadata", "arrows", "cubes", "spheres", "cylinders", "triangles", "texts",
                                     "models")}}
    old = _tiny_log(tmp_path / "old.mcap", "/scene/env0", "foxglove.SceneUpdate", "jsonschema", b"{}",
                    [json.dumps({"deletions": [], "entities": [old_entity]}).encode()])
    _, problems = log_problems(old)
    assert any("'colors' is a required property" in p for p in problems)
    assert any("'indices' is a required property" in p for p in problems)

    bad = fm.SceneUpdate(entities=[fm.SceneEntity(
        timestamp=fm.Timestamp(sec=4, nsec=0), frame_id="env7", id="x",
        cubes=[fm.CubePrimitive(pose=fm.Pose(position=fm.Vector3(x=1.0, y=0.0, z=0.0)))],
        lines=[fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineList, points=[fm.Point3(), fm.Point3()],
                                colors=[fm.Color()])],
    )])
    schema = fm.SceneUpdate.get_schema()
    log = _tiny_log(tmp_path / "bad.mcap", "/scene/env0", schema.name, schema.encoding, bytes(schema.data),
                    [bad.encode()])
    _, problems = log_problems(log, max_per_topic=100)
    text = "\n".join(problems)
    assert "not a unit quaternion" in text and "1 colours for 2 points" in text
    assert "logged at 5000000000 ns" in text and "'env7' is published by no /tf" in text
    foreign = _tiny_log(tmp_path / "foreign.mcap", "/scene/env0", schema.name, "protobuf", b"",
                        [fm.SceneUpdate().encode()])
    assert log_problems(foreign)[1] == ["/scene/env0: its schema is not foxglove-sdk's foxglove.SceneUpdate"]


def test_scene_draws_the_road_every_vehicle_its_gap_and_the_links_used(real_run) -> None:
    data = read_log(real_run.log_path, ["/scene/env0", "/comm/adjacency", "/comm/drop", "/platoon/state", "/tf"])
    scene = data.topic("/scene/env0")
    adjacency = [m for m in data.topic("/comm/adjacency") if m["env"] == 0]
    drops = [m for m in data.topic("/comm/drop") if m["env"] == 0]
    state = [m for m in data.topic("/platoon/state") if m["env"] == 0]
    assert len(scene) == len(adjacency) == len(state) == len(data.topic("/tf")) > 0
    n_lost = 0
    for update, adj, drop, st in zip(scene, adjacency, drops, state, strict=True):
        entities = {e["id"]: e for e in update["entities"]}
        assert set(entities) == {"road", "platoon", "gaps", "links"}
        assert entities.pop("road")["frame_id"] == "env0/leader"  # the road moves with the platoon
        assert {e["frame_id"] for e in entities.values()} == {"env0"}
        front = np.array(st["position_m"])
        (road,) = update["entities"][0]["cubes"]  # x from the leader's front bumper
        lo = road["pose"]["position"]["x"] - road["size"]["x"] / 2
        assert lo < front[-1] - 4.5 - front[0] and road["pose"]["position"]["x"] + road["size"]["x"] / 2 > 0
        cubes = entities["platoon"]["cubes"]
        assert len(cubes) == len(front) and {c["size"]["x"] for c in cubes} == {4.5}  # the recipe's length
        centre = [c["pose"]["position"]["x"] for c in cubes]
        assert np.allclose(front - np.array(centre), 4.5 / 2)
        (gaps,) = entities["gaps"]["lines"]
        xs = np.array([p["x"] for p in gaps["points"]]).reshape(-1, 2)
        assert np.allclose(xs[:, 1] - xs[:, 0], st["gap_m"][1:], atol=1e-5)  # front bumper to the rear ahead
        assert len(gaps["colors"]) == len(gaps["points"])
        lines = entities["links"]["lines"]
        assert sum(len(line["points"]) for line in lines) // 4 == len(adj["edges"])
        lost = sum(drop["rows"][e["receiver"]]["dropped"][e["sender"]] for e in adj["edges"])
        red = [line for line in lines if line["color"]["r"] > 0.9]
        assert sum(len(line["points"]) for line in red) // 4 == lost
        n_lost += lost
    assert n_lost > 0, "the cv2x run lost no packet a receiver used: the red links are untested"


# ----------------------------------------------------------------------------- documented paths
_PATH = re.compile(r"`(/[a-z/_0-9]+)(\{env==(\d+)\})?((?:\.[a-z_]+(?:\[\d+\])?)+)`")


def _resolve(msg: dict, fields: str):
    value = msg
    for name, index in re.findall(r"\.([a-z_]+)(?:\[(\d+)\])?", fields):
        value = value[name]
        if index:
            value = value[int(index)]
    return value


def _numbers_at(paths: list[tuple[str, str, str]], messages: dict[str, list[dict]]) -> None:
    for topic, env, fields in paths:
        msgs = [m for m in messages.get(topic, []) if not env or m["env"] == int(env)]
        assert msgs, topic
        value = _resolve(msgs[-1], fields)
        assert isinstance(value, int | float) and not isinstance(value, bool), (topic, fields, value)


def _messages_of_a_run_and_a_training_log(real_run, tmp_path: Path) -> dict[str, list[dict]]:
    """The eval run's topics plus /train/update and /train/episode as a training run writes them."""
    data = read_log(real_run.log_path)
    log = tmp_path / "train.mcap"
    with McapRecorder(log, {}) as rec:
        rec.write("/train/update", {"env_steps": 50, "update": 1, "losses": {"critic": 2.0, "actor": -1.0},
                                    "alpha": 0.1, "prior_accuracy": None, "grad_norms": {"critic": 1.0}}, 0)
        rec.write("/train/episode", data.topic("/train/episode")[0], 0)
    train = read_log(log)
    return {t: data.topic(t) for t in data.messages} | {t: train.topic(t) for t in train.messages}


def test_the_readme_paths_resolve_to_numbers(real_run, tmp_path: Path) -> None:
    paths = [(t, env, f) for t, _, env, f in _PATH.findall(README.read_text())]
    assert len(paths) >= 8, "the Foxglove page documents message paths"
    _numbers_at(paths, _messages_of_a_run_and_a_training_log(real_run, tmp_path))


def test_the_shipped_layout_plots_and_tables_resolve(real_run, tmp_path: Path) -> None:
    layout = json.loads(LAYOUT.read_text())
    panels = layout["configById"]
    plotted = [p["value"] for cfg in panels.values() for p in cfg.get("paths", [])]
    paths = [(t, env, f) for t, _, env, f in _PATH.findall(" ".join(f"`{p}`" for p in plotted))]
    assert len(paths) == len(plotted) == 11  # speed of the 6 vehicles, gap of the 5 CAVs
    messages = _messages_of_a_run_and_a_training_log(real_run, tmp_path)
    _numbers_at(paths, messages)
    tables = sorted(cfg["topicPath"] for cfg in panels.values() if "topicPath" in cfg)
    assert tables == ["/comm/adjacency{env==0}.rows", "/comm/delay{env==0}.rows"]
    for table, column in zip(tables, ("adjacency", "delay_ms"), strict=True):
        topic, env, field = re.fullmatch(r"(/[a-z/]+)\{env==(\d+)\}\.([a-z]+)", table).groups()
        rows = [m for m in messages[topic] if m["env"] == int(env)][-1][field]
        assert len(rows) == 6 and all(len(r[column]) == 6 for r in rows)
    (scene,) = [cfg for cfg in panels.values() if "followTf" in cfg]
    assert scene["followTf"] == "env0/leader" and set(scene["topics"]) <= set(messages)


def test_delay_path_means_receiver_then_sender(real_run) -> None:
    data = read_log(real_run.log_path, ["/comm/delay", "/platoon/state"])
    (trace, *_) = episodes_from_messages(data.messages)
    messages = [m for m in data.topic("/comm/delay") if m["env"] == trace.env and m["episode"] == trace.episode]
    assert len(messages) == len(trace.delay_ms)
    as_logged = np.nan_to_num(trace.delay_ms, nan=-1.0)  # in memory [t][sender][receiver]; -1: nothing held
    # a step and pair whose two directions differ, so the path cannot pass read the wrong way round
    asymmetric = np.argwhere(np.abs(as_logged - as_logged.transpose(0, 2, 1)) > 1.0)
    assert len(asymmetric), "the run has no step where a link's two directions differ"
    for t, sender, receiver in asymmetric[:: max(len(asymmetric) // 20, 1)]:
        path = f".rows[{receiver}].delay_ms[{sender}]"  # what `receiver` holds from `sender`
        assert _resolve(messages[t], path) == pytest.approx(as_logged[t, sender, receiver])
        assert _resolve(messages[t], path) != pytest.approx(as_logged[t, receiver, sender])


# ----------------------------------------------------------------------------- logs before v2
def test_v1_log_reads_as_the_v2_log_of_the_same_arrays(tmp_path: Path) -> None:
    """tests/fixtures/v1/synthetic.mcap was written by main@48a056a from these make_arrays."""
    old = read_log(FIXTURES / "synthetic.mcap")
    assert old.schema_names["/platoon/state"] == "dct.PlatoonState"
    log = tmp_path / "log.mcap"
    with McapRecorder(log, {}) as rec:
        for k in range(6):
            rec.write_step(make_arrays(step=k, seed=k), k * STEP_NS)
    new = read_log(log)
    for topic in STEP_TOPICS:
        assert old.topic(topic) == new.topic(topic), topic
    (update,) = old.topic("/train/update")
    assert update["losses"] == {"actor": 0.5, "critic": 1.25} and "prior_accuracy" not in update
    (episode,) = old.topic("/train/episode")
    assert episode["metrics"]["string_stability"] == {"value": [0.1, 0.0], "defined": [True, False]}


def _same_traces(a, b) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        for name, value in vars(x).items():
            if name == "safety_delta_mps2" and value is None:  # v1 logs predate the safety layer:
                cut = getattr(y, name)  # on by default now, it must never have cut this nominal run
                assert cut is None or not np.any(np.nan_to_num(cut)), "the safety layer changed the run"
                continue
            if isinstance(value, np.ndarray):
                np.testing.assert_array_equal(value, getattr(y, name), err_msg=name)
            else:
                assert value == getattr(y, name), name


def test_v1_eval_log_gives_its_own_metrics_and_those_of_the_v2_log_of_the_same_run(real_run) -> None:
    """The fixture's log and metrics.json were written by main@48a056a; the same recipe run by this code
    (schema v2, scene on) must give identical traces and metrics. A deliberate change of the simulation
    makes the second half fail: regenerate the fixture then (tests/fixtures/v1/make_v1_fixtures.py)."""
    fixture = FIXTURES / "eval-cv2x"
    expected = json.loads((fixture / "metrics.json").read_text())
    v1 = episodes_from_messages(read_log(fixture / "log.mcap").messages)
    recipe = load_recipe(fixture / "resolved.yaml")
    metrics = json.loads(json.dumps(run_metrics(v1, recipe.platoon.dt_s, recipe.eval.comfort_norm_mps2)))
    assert _before_splits(metrics) == expected
    assert metrics["splits"]["train"]["metrics"] == expected["metrics"]  # every episode is a training profile
    v2, _ = load_traces(real_run, topics=STEP_TOPICS[1:])
    _same_traces(v1, v2)
    got = json.loads((real_run.dir / "metrics.json").read_text())
    assert got["log_damage"] is None and got["checkpoint"] is None  # a whole log, a classical controller
    rate = got["metrics"].pop("safety_intervention_rate")
    assert max(rate["mean"]) == 0.0  # the layer (newer than v1) never cut this nominal run
    got["metrics"].pop("safety_mean_delta_mps2")
    for episode in got["per_episode"]:
        for name in [k for k in episode["metrics"] if k.startswith("safety_")]:
            del episode["metrics"][name]
    got = {k: v for k, v in got.items() if k not in ("log_damage", "checkpoint", "undefined")}
    assert _before_splits(got) == expected


def _before_splits(metrics: dict) -> dict:
    """metrics.json without the split fields added after the fixture was written (everything else equal)."""
    out = {k: v for k, v in metrics.items() if k != "splits"}
    out["per_episode"] = [{k: v for k, v in ep.items() if k != "split"} for ep in metrics["per_episode"]]
    return out


def test_the_scene_is_on_for_eval_logs_and_opt_in_for_training_logs() -> None:
    recipe = load_recipe("recipes/quickstart.yaml")
    assert recipe.record.scene is None
    assert recorder_options(recipe, {"kind": "eval"})["scene"] is not None
    assert recorder_options(recipe, {"kind": "train"})["scene"] is None
    for kind in ("eval", "train"):
        assert recorder_options(load_recipe("recipes/quickstart.yaml", ["record.scene=false"]), {"kind": kind})[
            "scene"] is None
        assert recorder_options(load_recipe("recipes/quickstart.yaml", ["record.scene=true"]), {"kind": kind})[
            "scene"] is not None


def test_logging_the_scene_or_not_is_the_same_experiment_and_method() -> None:
    """Shipped policies and older runs resolved record.scene to false; unset (now the default) or true
    must still match them when sweeps reuse trainings and compare groups runs by method."""
    from dct.analysis.compare import method_key
    from dct.core.recipe import recipe_to_yaml
    from dct.sweep import comparable_recipe

    dumps = [load_recipe("recipes/quickstart.yaml", [f"record.scene={v}"]).model_dump(mode="json")
             for v in ("null", "false", "true")]
    dumps.append(load_recipe("recipes/quickstart.yaml", ["record.scene_envs=[0,3]"]).model_dump(mode="json"))
    old = json.loads(json.dumps(dumps[0]))
    del old["record"]["scene_envs"]  # a run resolved before the field existed
    assert method_key(old) == method_key(dumps[0])
    assert len({json.dumps(comparable_recipe(d), sort_keys=True) for d in dumps}) == 1
    assert len({method_key(d) for d in dumps}) == 1
    other = load_recipe("recipes/quickstart.yaml", ["record.every_step=false"]).model_dump(mode="json")
    assert method_key(other) != method_key(dumps[0])  # only the scene is left out
    assert "scene: null" in recipe_to_yaml(load_recipe("recipes/quickstart.yaml"))


def test_the_scene_draws_the_chosen_envs_only_whatever_the_env_count() -> None:
    """At E = 42 the scene costs what it costs at E = 1: env 0 by default, or the envs chosen, each
    only while it logs (active) and where the run has it."""
    from dataclasses import replace

    from dct.record.options import scene_painter
    from dct.record.scene import ScenePainter

    def topics(painter, arrays) -> list[str]:
        return [topic for topic, _, _ in painter.encode(arrays, 0)]

    wide, narrow = make_arrays(n_envs=42), make_arrays(n_envs=1)
    default = scene_painter(load_recipe("recipes/quickstart.yaml"))
    assert default.envs == (0,)
    assert topics(default, wide) == topics(default, narrow) == ["/scene/env0", "/tf"]
    chosen = scene_painter(load_recipe("recipes/quickstart.yaml", ["record.scene_envs=[3,0,3,50]"]))
    assert chosen.envs == (3, 0, 50)
    assert topics(chosen, wide) == ["/scene/env3", "/tf", "/scene/env0", "/tf"]  # no env 50 at E = 42
    active = np.ones(42, dtype=bool)
    active[3] = False
    assert topics(chosen, replace(wide, active=active)) == ["/scene/env0", "/tf"]
    # env 3's messages are those the painter makes of env 3 alone
    one = ScenePainter(length_m=4.0, envs=(3,)).encode(wide, 5)
    alone = ScenePainter(length_m=4.0).env_messages(
        3, wide.position_m[3], wide.spacing_error_m[3], wide.adjacency[3] != 0, wide.dropped[3], 5)
    assert one == alone
    with pytest.raises(Exception, match="scene_envs"):
        load_recipe("recipes/quickstart.yaml", ["record.scene_envs=[]"])


def test_error_colours_run_green_yellow_red_and_the_time_base_is_the_run_start() -> None:
    rgb = error_colors(np.array([0.0, -1.5, 3.0, 10.0]), full_scale_m=3.0)
    np.testing.assert_allclose(rgb, [[0, 1, 0], [1, 1, 0], [1, 0, 0], [1, 0, 0]])
    assert run_start_ns({"created": "2026-12-15T03:58:52.123Z"}) == 1_797_307_132_123_000_000
    assert run_start_ns({}) == 0


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["dct-marl", "dec-marl", "leb-marl", "d3pg"])
def test_training_logs_obey_the_rules_and_a_resumed_run_keeps_its_clock(algo, runs_dir, one_torch_thread) -> None:
    """Every learner's /train/update statistics are declared in the schema (it forbids others)."""
    from dct.registry import find_run, list_runs
    from tests.test_cli import dct
    from tests.test_train import TINY

    dct("train", "recipes/quickstart.yaml", *TINY, "--set", f"algo.name={algo}", "--set", "record.scene=true",
        "--set", "record.scene_envs=[0,1]", "--max-steps", "100", "-q")
    run = find_run(runs_dir, list_runs(runs_dir, kind="train")[0]["id"])
    dct("train", "--resume", run.id, "--max-steps", "200", "-q")
    first, second = read_log(run.dir / "log.mcap"), read_log(run.dir / "log-001.mcap")
    assert first.topic("/train/update") and {"/scene/env0", "/scene/env1"} <= set(first.schema_names)
    for segment in ("log.mcap", "log-001.mcap"):
        assert log_problems(run.dir / segment)[1] == [], segment
    assert first.metadata["log"]["time_base_ns"] == second.metadata["log"]["time_base_ns"]
    assert second.messages["/platoon/state"][0][0] > first.messages["/platoon/state"][-1][0]


def test_dct_scene_draws_a_run_recorded_without_one(tmp_path: Path) -> None:
    """`dct scene` on an eval run recorded with record.scene false: a sidecar the viewer accepts, one
    scene per logged step at its log time, the same boxes as a run that recorded its scene; asked
    again, or of a run that has its scene, one red line and nothing written."""
    from tests.helpers import CACC, SMALL, assert_one_red_line, run_cli

    runs = tmp_path / "runs"
    run_cli("eval", CACC, *SMALL, "--set", "record.scene=false", "-q", "--runs-dir", runs)
    (bare,) = [p for p in runs.iterdir() if p.is_dir()]
    run_cli("eval", CACC, *SMALL, "-q", "--runs-dir", runs)
    # two runs in one second differ only in their hash suffix, so the names do not sort by age
    (drawn,) = [p for p in runs.iterdir() if p.is_dir() and p != bare]
    assert "/scene/env0" not in read_log(bare / "log.mcap", ["/scene/env0"]).schema_names
    res = run_cli("scene", bare.name, "-q", "--runs-dir", runs)
    assert res.exit_code == 0 and "scene: 200 env steps" in res.output
    counts, problems = log_problems(bare / "scene.mcap")
    assert problems == [] and counts == {"/scene/env0": 200, "/tf": 200}
    sidecar = read_log(bare / "scene.mcap")
    state_ns = [ns for ns, _ in read_log(bare / "log.mcap", ["/platoon/state"]).messages["/platoon/state"]]
    assert [ns for ns, _ in sidecar.messages["/scene/env0"]] == state_ns
    recorded = read_log(drawn / "log.mcap", ["/scene/env0"]).topic("/scene/env0")
    for a, b in zip(sidecar.topic("/scene/env0"), recorded, strict=True):
        boxes = [[c["pose"]["position"]["x"] for c in e["cubes"]] for e in (a["entities"][1], b["entities"][1])]
        np.testing.assert_allclose(*boxes, atol=1e-5)  # the log keeps 6 decimals
        assert [len(e["lines"]) for e in a["entities"]] == [len(e["lines"]) for e in b["entities"]]
    before = (bare / "scene.mcap").read_bytes()
    assert_one_red_line(run_cli("scene", bare.name, "--runs-dir", runs))
    assert (bare / "scene.mcap").read_bytes() == before
    assert_one_red_line(run_cli("scene", drawn.name, "--runs-dir", runs))
    assert not (drawn / "scene.mcap").exists() and not (drawn / "scene.mcap.partial").exists()
