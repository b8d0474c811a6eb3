"""Issue 37, item 2: every input of the issue's list ends in exit 2 and one red line naming the file and
the field, nothing written under the runs dir; and the faults of item 4 (damaged weights, records)."""

from __future__ import annotations

import io
import os
import shutil
import struct
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from dct.core.errors import PolicyError, RecipeError
from dct.core.safeload import MAX_DEPTH, MAX_YAML_CHARS, load_json, load_yaml
from dct.policies.bundle import META_FILE, RECIPE_FILE, SUMS_FILE, WEIGHTS_FILE, sha256
from dct.policies.catalog import shipped_root
from tests.helpers import CACC, refused, run_cli

BASE = "name: x\nalgo: {name: path-cacc}\n"
POLICY = "quickstart-dct-marl-s0"
ONE_EPISODE = ["--set", "eval.profiles=[i80_0400_veh2139]", "--set", "eval.splits=[]", "--set", "eval.seeds=[0]",
               "--set", "leader.window_steps=20"]  # fmt: skip


def recipe(tmp_path: Path, text: str, name: str = "recipe.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def nothing_written(runs_dir: Path) -> None:
    assert not runs_dir.exists() or not any(runs_dir.iterdir()), list(runs_dir.iterdir())


# --------------------------------------------------------------------------- nesting and size
@pytest.mark.parametrize("levels", [101, 800, 5000])
def test_a_deeply_nested_recipe_is_refused_by_every_command(tmp_path, levels) -> None:
    flow = recipe(tmp_path, BASE + "eval: {profiles: " + "[" * levels + "]" * levels + "}\n", "flow.yaml")
    indent = min(levels, 800)  # 5,000 indented levels are 12 MB: the size cap answers first
    block = recipe(tmp_path, BASE + "".join(f"{' ' * i}k{i}:\n" for i in range(indent)) + " " * indent + "x: 1\n",
                   "block.yaml")  # fmt: skip
    runs_dir = tmp_path / "runs"
    for path in (flow, block):
        for command in (["recipe", "check"], ["train", "--runs-dir", runs_dir], ["eval", "--runs-dir", runs_dir]):
            refused(*command, path, match=f"{path.name}: nested deeper than {MAX_DEPTH} levels")
    deep = "[" * levels + "]" * levels
    refused("recipe", "check", CACC, "--set", f"eval.seeds={deep}", match="override eval.seeds: nested deeper than")
    refused("train", CACC, "--set", f"leader.profiles={deep}", "--runs-dir", runs_dir, match="nested deeper")
    sweep = recipe(tmp_path, f"name: s\nbase: {CACC}\naxes:\n  seed: {deep}\n", "sweep.yaml")
    refused("sweep", sweep, "--runs-dir", runs_dir, match=f"{sweep.name}: nested deeper than {MAX_DEPTH} levels")
    nothing_written(runs_dir)


def test_nesting_up_to_the_limit_still_reads() -> None:
    assert load_yaml("a: " + "[" * (MAX_DEPTH - 1) + "]" * (MAX_DEPTH - 1), "doc", RecipeError) == {
        "a": eval("[" * (MAX_DEPTH - 1) + "]" * (MAX_DEPTH - 1))
    }
    with pytest.raises(RecipeError, match="doc: nested deeper than 100 levels"):
        load_yaml("a: " + "[" * MAX_DEPTH + "]" * MAX_DEPTH, "doc", RecipeError)


def test_aliases_cannot_nest_deeper_loop_or_multiply() -> None:
    with pytest.raises(RecipeError, match="nested deeper than 100 levels"):
        load_yaml("a: &a [*a]", "doc", RecipeError)  # a list that holds itself
    chain = "".join(f"l{i}: &l{i} [{'*l' + str(i - 1) if i else 1}]\n" for i in range(MAX_DEPTH + 2))
    with pytest.raises(RecipeError, match="nested deeper than 100 levels"):
        load_yaml(chain, "doc", RecipeError)
    laughs = "a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]\n" for i in range(1, 9))
    t0 = time.monotonic()
    with pytest.raises(RecipeError, match="more than 1,000,000 values once its aliases are expanded"):
        load_yaml(laughs, "doc", RecipeError)
    assert time.monotonic() - t0 < 5


def test_a_recipe_over_the_size_cap_is_refused_at_once(tmp_path) -> None:
    big = recipe(tmp_path, BASE + "# " + "x" * (50 * 1024 * 1024) + "\n")
    t0 = time.monotonic()
    refused("recipe", "check", big, match=f"the limit is {MAX_YAML_CHARS:,}")
    refused("recipe", "check", CACC, "--set", f"name={'x' * (MAX_YAML_CHARS + 1)}", match="characters of YAML, at most")
    assert time.monotonic() - t0 < 10


def test_an_unhashable_mapping_key_is_refused(tmp_path) -> None:
    path = recipe(tmp_path, BASE + "? [1, 2]\n: x\n")
    refused("recipe", "check", path, match=f"{path}: line 3: a mapping key must be a plain value, not a list")
    refused("recipe", "check", CACC, "--set", "eval={? {a: 1} : 2}", match="a mapping key must be a plain value")


# --------------------------------------------------------------------------- integers and booleans
def test_integers_of_thousands_of_digits_are_refused_naming_the_field(tmp_path) -> None:
    path = recipe(tmp_path, BASE + "seed: " + "9" * 5001 + "\n")
    refused("recipe", "check", path, match=f"{path}: seed: an integer of 5,001 digits (at most 100)")
    refused("recipe", "check", CACC, "--set", "seed=" + "9" * 100_000, match="override seed: an integer of 100,000 digits")
    refused("recipe", "check", CACC, "--set", "eval.seeds=[0, 0x" + "f" * 200 + "]",
            match="override eval.seeds[1]: an integer of 202 digits")  # fmt: skip
    # long but below the cap: the schema's own bound says why
    refused("recipe", "check", CACC, "--set", "seed=" + "9" * 90, match="seed: Input should be less than or equal to")


def test_booleans_are_refused_where_a_number_is_meant(tmp_path) -> None:
    path = recipe(tmp_path, BASE + "seed: true\n")
    refused("recipe", "check", path, match=f"{path}: seed: true is a boolean, not an integer")
    refused("recipe", "check", CACC, "--set", "eval.seeds=[true, false]",
            match="eval.seeds: item 0: true is a boolean, not an integer")  # fmt: skip
    refused("recipe", "check", CACC, "--set", "seed=true", match="seed: true is a boolean, not an integer")
    refused("recipe", "check", CACC, "--set", "platoon.dt_s=false", match="platoon.dt_s: false is a boolean, not a number")
    refused("recipe", "check", CACC, "--set", "leader.synthetic.wave_period_s=[1, true]",
            match="leader.synthetic.wave_period_s: item 1: true is a boolean")  # fmt: skip
    refused("recipe", "check", CACC, "--set", "algo.c1=true", match="algo.c1: true is a boolean, not a number")
    # booleans where booleans are meant still read, and numbers where numbers are
    assert run_cli("recipe", "check", CACC, "--set", "platoon.radar=true", "--set", "seed=3").exit_code == 0


# --------------------------------------------------------------------------- leaders and registry
def test_empty_leader_profiles_are_refused_at_validation(tmp_path) -> None:
    runs_dir = tmp_path / "runs"
    for command in (["recipe", "check"], ["train", "--runs-dir", runs_dir]):
        refused(*command, "recipes/paper-dct.yaml", "--set", "leader.profiles=[]",
                match="leader.profiles is empty: leader.source ngsim draws every training episode")  # fmt: skip
    nothing_written(runs_dir)
    # synthetic and mixed leaders need no recorded profile
    assert run_cli("recipe", "check", "recipes/quickstart.yaml", "--set", "leader.profiles=[]").exit_code == 0


def test_a_leader_csv_with_absurd_speeds_is_refused(tmp_path) -> None:
    runs_dir = tmp_path / "runs"
    for column, value in (("speed_mps", "1e300"), ("speed_mps", "250"), ("accel_mps2", "-1e9")):
        rows = "".join(f"{i / 10:.1f},{value if column == 'speed_mps' and i == 50 else 10},"
                       f"{value if column == 'accel_mps2' and i == 50 else 0}\n" for i in range(400))  # fmt: skip
        csv = tmp_path / f"fast-{column}.csv"
        csv.write_text("t_s,speed_mps,accel_mps2\n" + rows)
        refused("eval", CACC, "--set", f"eval.profiles=[{csv}]", "--set", "leader.window_steps=100", "-q",
                "--runs-dir", runs_dir, match=f"fast-{column}: {column} is")  # fmt: skip
    nothing_written(runs_dir)


def test_a_runs_dir_that_is_a_file_is_an_error(tmp_path) -> None:
    afile = tmp_path / "afile"
    afile.write_text("not a registry")
    for command in (["runs"], ["show", "abc"], ["eval", CACC, *ONE_EPISODE, "-q"]):
        refused(*command, env={"DCT_RUNS_DIR": str(afile)}, match=f"the registry {afile} cannot hold runs: it is not a folder")
    assert afile.read_text() == "not a registry"


# --------------------------------------------------------------------------- the terminal
def _dct(*args, env=None, stdout=subprocess.PIPE) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dct", *map(str, args)], stdout=stdout, stderr=subprocess.PIPE,
                          env={**os.environ, **(env or {})}, timeout=120, text=True)  # fmt: skip


@pytest.mark.slow  # subprocesses
def test_an_ascii_terminal_and_a_full_stdout_do_not_end_in_a_traceback(tmp_path) -> None:
    runs_dir = tmp_path / "runs"
    res = _dct("eval", CACC, *ONE_EPISODE, "--runs-dir", runs_dir, env={"PYTHONIOENCODING": "ascii"})
    assert res.returncode == 0 and "Traceback" not in res.stderr, res.stderr
    assert "S_i" in res.stdout or "string" in res.stdout.lower(), res.stdout  # the metrics table came out
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full on this system")
    for args in (["recipe", "check", CACC], ["runs", "--runs-dir", runs_dir]):
        with open("/dev/full", "w") as full:
            res = _dct(*args, stdout=full)
        assert res.returncode == 2, res.stderr
        assert res.stderr.strip() == "error: cannot write the output to stdout: No space left on device", res.stderr


# --------------------------------------------------------------------------- policy metadata and weights
def _policy_copy(tmp_path: Path) -> Path:
    folder = tmp_path / "pol" / POLICY
    shutil.copytree(shipped_root() / POLICY, folder)
    return folder


def _set_meta(folder: Path, **fields) -> None:
    import orjson

    meta = orjson.loads((folder / META_FILE).read_bytes())
    meta.update(fields)
    (folder / META_FILE).write_bytes(orjson.dumps(meta))


@pytest.mark.parametrize(("fields", "match"), [
    ({"env_steps": "100000"}, "env_steps is str, expected an integer"),
    ({"seed": True}, "seed is bool, expected an integer"),
    ({"eval": [1, 2]}, "eval is list, expected a mapping or null"),
    ({"training": {"wall_s": "long"}}, "training.wall_s is str, expected a number or null"),
    ({"eval": {"eval_run": "x", "mean_string_stability": {}}}, "eval.mean_string_stability is dict"),
    ({"sha256": "abc"}, "sha256 is not 64 hex digits"),
    ({"env_steps": -5}, "env_steps is -5"),
])  # fmt: skip
def test_malformed_policy_metadata_is_a_clear_policy_error(tmp_path, fields, match) -> None:
    folder = _policy_copy(tmp_path)
    _set_meta(folder, **fields)
    refused("eval", "--policy", folder, *ONE_EPISODE, "--runs-dir", tmp_path / "runs", match=f"{META_FILE}: {match}")
    refused("policies", "--dir", folder.parent, match=match)
    nothing_written(tmp_path / "runs")


def test_a_policy_whose_recipe_or_metadata_nests_too_deep_is_a_policy_error(tmp_path) -> None:
    folder = _policy_copy(tmp_path)
    text = (folder / RECIPE_FILE).read_text()
    (folder / RECIPE_FILE).write_text(text + "extra: " + "[" * 1000 + "]" * 1000 + "\n")
    refused("eval", "--policy", folder, *ONE_EPISODE, "--runs-dir", tmp_path / "runs",
            match=f"policy {POLICY}: {folder / RECIPE_FILE}: nested deeper than 100 levels")  # fmt: skip
    (folder / META_FILE).write_text('{"a": ' + "[" * 5000 + "]" * 5000 + "}")
    refused("policies", "--dir", folder.parent, match=f"{folder / META_FILE}: nested deeper than 100 levels")


def _rewrite_member(data: bytes, suffix: str, flip_at: int) -> bytes:
    """The archive with one byte of a member whose name ends with `suffix` flipped, every header (and
    the member's recorded CRC) left as it was: what altering weights in place does."""
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        info = next(i for i in archive.infolist() if i.filename.endswith(suffix) and i.file_size > flip_at)
    assert info.compress_type == zipfile.ZIP_STORED  # torch stores members uncompressed
    name_len, extra_len = struct.unpack_from("<HH", data, info.header_offset + 26)  # the local header's own
    start = info.header_offset + 30 + name_len + extra_len
    out = bytearray(data)
    out[start + flip_at] ^= 0x01
    return bytes(out)


def test_weights_altered_with_a_recomputed_sha256_are_refused(tmp_path) -> None:
    folder = _policy_copy(tmp_path)
    data = (folder / WEIGHTS_FILE).read_bytes()
    altered = _rewrite_member(data, "/data/0", 7)
    (folder / WEIGHTS_FILE).write_bytes(altered)
    _set_meta(folder, sha256=sha256(altered), bytes=len(altered))
    refused("eval", "--policy", folder, *ONE_EPISODE, "--runs-dir", tmp_path / "runs",
            match=f"policy {POLICY}: {WEIGHTS_FILE} is damaged (member")  # fmt: skip
    nothing_written(tmp_path / "runs")


def test_a_shipped_policy_must_match_the_package_hash_list(tmp_path) -> None:
    """A policy in a folder that keeps a SHA256SUMS (the package's) must have the listed weights, so
    even a consistent archive (CRCs rewritten too) with its meta.json recomputed is refused."""
    import torch

    from dct.policies.bundle import load_nets, read_policy

    folder = _policy_copy(tmp_path)
    shutil.copy(shipped_root() / SUMS_FILE, folder.parent / SUMS_FILE)
    payload = torch.load(folder / WEIGHTS_FILE, weights_only=True)
    first = next(iter(payload["nets"].values()))
    next(iter(first.values())).add_(1.0)
    buf = io.BytesIO()
    torch.save(payload, buf)
    (folder / WEIGHTS_FILE).write_bytes(buf.getvalue())
    _set_meta(folder, sha256=sha256(buf.getvalue()), bytes=len(buf.getvalue()))
    with pytest.raises(PolicyError, match=f"not the one the package lists in {SUMS_FILE}"):
        load_nets(read_policy(folder))
    (folder.parent / SUMS_FILE).unlink()  # a user's own folder, no list: the archive's CRCs are sound
    assert load_nets(read_policy(folder))


def test_every_shipped_policy_is_listed_and_loads(tmp_path) -> None:
    from dct.policies.bundle import listed_sha256, zip_problem
    from dct.policies.catalog import shipped_policies

    for policy in shipped_policies():
        assert listed_sha256(policy) == policy.meta["sha256"], policy.name
        assert zip_problem(policy.weights_path.read_bytes()) is None, policy.name


def test_a_malicious_pickle_never_executes(tmp_path) -> None:
    import pickle

    folder = _policy_copy(tmp_path)
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (Path.touch, (marker,))

    import torch

    buf = io.BytesIO()
    torch.save({"format": 1, "algo": "dct-marl", "nets": {"actor": Evil()}}, buf, pickle_module=pickle)
    (folder / WEIGHTS_FILE).write_bytes(buf.getvalue())
    _set_meta(folder, sha256=sha256(buf.getvalue()))
    refused("eval", "--policy", folder, *ONE_EPISODE, "--runs-dir", tmp_path / "runs", match="refused")
    assert not marker.exists()


# --------------------------------------------------------------------------- JSON records
def test_json_records_are_bounded_in_depth_and_size() -> None:
    assert load_json(b'{"a": [1, 2.5, NaN]}', "r.json", ValueError)["a"][:2] == [1, 2.5]
    with pytest.raises(ValueError, match="r.json: nested deeper than 100 levels"):
        load_json("[" * 101 + "]" * 101, "r.json", ValueError)
    with pytest.raises(ValueError, match="r.json: nested deeper than 100 levels"):
        load_json("[" * 100_000 + "]" * 100_000, "r.json", ValueError)  # beyond Python's recursion limit
    with pytest.raises(ValueError, match="r.json is not JSON"):
        load_json("9" * 5001, "r.json", ValueError)
    with pytest.raises(ValueError, match="bytes of JSON, at most"):
        load_json(b" " * (11 << 20), "r.json", ValueError)


def test_a_run_record_nested_too_deep_is_listed_as_corrupt(tmp_path) -> None:
    import json

    runs_dir = tmp_path / "runs"
    run_cli("eval", CACC, *ONE_EPISODE, "-q", "--runs-dir", runs_dir)
    (run_dir,) = runs_dir.iterdir()
    info = json.loads((run_dir / "run.json").read_text())
    (run_dir / "run.json").write_text(json.dumps(info)[:-1] + ', "deep": ' + "[" * 5000 + "]" * 5000 + "}")
    res = run_cli("runs", "--runs-dir", runs_dir, "--json")
    (row,) = json.loads(res.stdout)
    assert row["status"] == "corrupt" and "nested deeper than 100 levels" in row["error"], row


# --------------------------------------------------------------------------- Ray token authentication
def test_a_ray_cluster_address_without_a_token_is_one_line_before_anything_is_written(tmp_path, monkeypatch) -> None:
    pytest.importorskip("ray")
    from ray._raylet import AuthenticationMode, get_authentication_mode

    monkeypatch.setenv("HOME", str(tmp_path / "home"))  # no ~/.ray/auth_token
    monkeypatch.delenv("RAY_AUTH_TOKEN", raising=False)
    monkeypatch.delenv("RAY_AUTH_TOKEN_PATH", raising=False)
    monkeypatch.delenv("RAY_AUTH_MODE", raising=False)
    if get_authentication_mode() != AuthenticationMode.TOKEN:
        pytest.skip("this Ray does not turn token authentication on by default")
    runs_dir = tmp_path / "runs"
    refused("sweep", "recipes/sweeps/classical.yaml", "--ray", "127.0.0.1:6399", "--runs-dir", runs_dir,
            match="--ray 127.0.0.1:6399: Ray's token authentication is on and no token was found "
                  "(looked in ~/.ray/auth_token); copy the cluster's token")  # fmt: skip
    monkeypatch.setenv("RAY_AUTH_TOKEN_PATH", str(tmp_path / "missing-token"))
    refused("sweep", "recipes/sweeps/classical.yaml", "--ray", "127.0.0.1:6399", "--runs-dir", runs_dir,
            match=f"(looked in $RAY_AUTH_TOKEN_PATH ({tmp_path / 'missing-token'}))")
    nothing_written(runs_dir)
