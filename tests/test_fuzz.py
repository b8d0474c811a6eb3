"""Property tests of issue 12 over hostile inputs: recipe fields, leader CSV contents, run ids and byte damage
to a real log. Whatever the input, the CLI exits 0 or 2 (never 1), prints no traceback, and leaves
nothing half-written in the registry; a refused input prints one red line and nothing else. Bounded: a fixed number of examples each, no deadline."""

from __future__ import annotations

import secrets
import shutil
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.helpers import CACC, SMALL, accepted_or_one_red_line, copy_run, registry_is_whole

SETTINGS = settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture], derandomize=True)

FIELDS = (
    "seed", "platoon.n_vehicles", "platoon.dt_s", "platoon.tau_s", "platoon.headway_s", "platoon.standstill_m",
    "platoon.length_m", "platoon.d_safe_m", "platoon.accel_min_mps2", "platoon.accel_max_mps2",
    "platoon.speed_max_mps", "platoon.init_gap_noise_m", "reward.w_gap", "reward.w_jerk",
    "leader.source", "leader.window_steps", "leader.synthetic.count", "leader.synthetic.duration_s",
    "leader.synthetic.mean_speed_mps", "leader.synthetic.wave_period_s", "leader.synthetic.accel_limit_mps2",
    "sim.envs", "sim.road_length_m", "channel.model", "channel.max_age_ms", "channel.abstract.loss.p",
    "channel.abstract.delay.high_ms", "channel.abstract.delay.low_ms", "channel.impair.delay.mean_ms",
    "channel.cv2x.interval_ms", "channel.cv2x.packet_bytes", "algo", "algo.c1", "algo.max_age_ms", "algo.omega_n", "algo.xi", "algo.kp", "algo.kv",
    "eval.seeds", "eval.offset_steps", "eval.comfort_norm_mps2", "eval.profiles", "name", "nonsense.field",
)  # fmt: skip
VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1e3, max_value=1e3),
    st.integers(min_value=-(10**25), max_value=10**25),
    st.integers(min_value=0, max_value=50),
    st.text(max_size=12),
    st.booleans(),
    st.none(),
    st.lists(st.one_of(st.floats(), st.integers(-5, 10**20)), max_size=3),
    st.sampled_from(["dwoc", "acc", "cv2x", "abstract", "synthetic", "mixed", "[x]", "{a: 1}"]),
)


def yaml_value(value) -> str:
    """A value as the YAML text of one --set (inf and nan as .inf / .nan)."""
    return yaml.safe_dump([value], default_flow_style=True, width=10**6).strip()[1:-1]


def fresh_dir(root: Path) -> Path:
    d = root / secrets.token_hex(4)
    d.mkdir()
    return d


@settings(SETTINGS, max_examples=120)
@given(overrides=st.lists(st.tuples(st.sampled_from(FIELDS), VALUES), min_size=1, max_size=3))
@pytest.mark.slow  # seconds: kept out of the fast subset
def test_any_recipe_override_is_accepted_or_one_red_line(overrides) -> None:
    args = [a for path, value in overrides for a in ("--set", f"{path}={yaml_value(value)}")]
    accepted_or_one_red_line("recipe", "check", CACC, *args)


@pytest.mark.slow  # runs evaluations
@settings(SETTINGS, max_examples=25)
@given(overrides=st.lists(st.tuples(st.sampled_from(FIELDS), VALUES), min_size=1, max_size=2))
def test_any_recipe_override_evaluates_or_is_refused_and_the_registry_stays_whole(tmp_path, overrides) -> None:
    runs_dir = fresh_dir(tmp_path)
    args = [a for path, value in overrides for a in ("--set", f"{path}={yaml_value(value)}")]
    accepted_or_one_red_line("eval", CACC, *SMALL, *args, "-q", "--runs-dir", runs_dir)
    registry_is_whole(runs_dir)


CSV_ROWS = st.lists(
    st.tuples(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=4)),
              st.one_of(st.floats(-5, 40), st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=4)),
              st.one_of(st.floats(-3, 3), st.text(max_size=3), st.just(""))),
    max_size=8,
)  # fmt: skip
HEADERS = st.sampled_from(["t_s,speed_mps,accel_mps2", "t_s,speed_mps", "time,speed", "Vehicle_ID,Frame_ID", ""])


def csv_text(header: str, rows) -> bytes:
    return ("\n".join([header, *(",".join(str(c) for c in row) for row in rows)]) + "\n").encode("utf-8", "replace")


@settings(SETTINGS, max_examples=60)
@given(content=st.one_of(st.binary(max_size=200), st.builds(csv_text, HEADERS, CSV_ROWS)))
@pytest.mark.slow  # seconds: kept out of the fast subset
def test_any_leader_csv_is_used_or_one_red_line(tmp_path, content) -> None:
    runs_dir = fresh_dir(tmp_path)
    csv = runs_dir.parent / f"{runs_dir.name}.csv"
    csv.write_bytes(content)
    accepted_or_one_red_line("eval", CACC, "--set", f"eval.profiles=[{csv}]", "--set", "leader.window_steps=10",
                             "-q", "--runs-dir", runs_dir)  # fmt: skip
    registry_is_whole(runs_dir)


RUN_IDS = st.one_of(
    st.text(max_size=300),
    st.text(alphabet="abcdef0123456789-._/[]", max_size=40),
    st.integers(0, 400).map(lambda n: "a" * n),
    st.sampled_from(["", ".", "..", "../..", "/etc/passwd", "2026", "-", "--help"]),
)


@settings(SETTINGS, max_examples=50)
@given(run_id=RUN_IDS, command=st.sampled_from(["show", "heatmap", "compare", "curves"]))
def test_any_run_id_finds_a_run_or_is_one_red_line(eval_run, run_id, command) -> None:
    accepted_or_one_red_line(command, "--runs-dir", eval_run.parent, "--", run_id)


DAMAGE = st.lists(
    st.tuples(st.sampled_from(["truncate", "flip", "overwrite"]), st.floats(0, 1), st.binary(min_size=1, max_size=64)),
    min_size=1, max_size=3,
)  # fmt: skip


def damage_bytes(data: bytes, damage) -> bytes:
    buf = bytearray(data)
    for op, where, junk in damage:
        at = int(where * max(len(buf) - 1, 0))
        if op == "truncate":
            del buf[at:]
        elif op == "flip" and buf:
            buf[at] ^= junk[0] or 0xFF
        else:
            buf[at : at + len(junk)] = junk
    return bytes(buf)


@pytest.mark.slow  # renders figures
@settings(SETTINGS, max_examples=40)
@given(
    target=st.sampled_from(["log.mcap", "log.mcap", "log.mcap", "run.json", "metrics.json", "resolved.yaml"]),
    damage=DAMAGE,
    command=st.sampled_from(["compare", "heatmap", "show", "runs"]),
)
def test_any_byte_damage_to_a_real_run_is_analysed_with_a_warning_or_one_red_line(
    eval_run, tmp_path, target, damage, command
) -> None:
    runs_dir = fresh_dir(tmp_path)
    run_dir = copy_run(eval_run, runs_dir)
    path = run_dir / target
    path.write_bytes(damage_bytes(path.read_bytes(), damage))
    args = [] if command == "runs" else [run_dir.name]
    res = accepted_or_one_red_line(command, *args, "--runs-dir", runs_dir)
    if res.exit_code == 0 and target == "log.mcap" and command in ("compare", "heatmap"):
        from dct.record.reader import read_run_logs

        if read_run_logs(run_dir, topics=()).recovered:  # damaged but readable: said, once
            assert res.stderr.count("warning:") == 1, res.stderr
    shutil.rmtree(runs_dir)
