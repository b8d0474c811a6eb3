"""Results do not move when the house does: a quickstart eval's metrics.json, bit for bit.

The values were recorded before the package move (issue 29) from tuned PATH CACC on two NGSIM leaders,
200 steps, numpy backend and the quickstart's bursty channel: elementwise numpy only, so they hold on
any x86-64 machine. A refactor that changes one bit of a trajectory changes them.
"""

from __future__ import annotations

import orjson

from tests.helpers import run_cli

RECORDED = {
    "string_stability": ["0x1.6d2cd51542931p-4", "0x1.027645e483016p-4", "0x1.97b2d9f1b0f29p-5",
                         "0x1.4f46e06b7447cp-5", "0x1.43c8d76f3a876p-5"],
    "rms_jerk_mps3": ["0x1.ac96bc210de9cp-2", "0x1.12ac38d44fac9p-2", "0x1.f17b3c5800b47p-3",
                      "0x1.ca7c4aa5a1a76p-3", "0x1.cd960992dd91ap-3"],
    "min_gap_m": ["0x1.b10e60807357ep+2", "0x1.c2bb7521144ccp+2", "0x1.ca7baa9b499d0p+2",
                  "0x1.d1cb31c219eb6p+2", "0x1.d4c649906cca3p+2"],
}  # fmt: skip


def test_a_quickstart_eval_reproduces_the_recorded_metrics_bit_for_bit(runs_dir):
    res = run_cli("eval", "recipes/tuned/quickstart-path-cacc.yaml", "--set",
                  "eval.profiles=[i80_0400_veh2139, i80_0400_veh232]", "--set", "eval.splits=[]", "--set",
                  "leader.window_steps=200", "--runs-dir", runs_dir, "-q")  # fmt: skip
    assert res.exit_code == 0, res.output
    (run,) = [p for p in runs_dir.iterdir() if p.is_dir()]
    metrics = orjson.loads((run / "metrics.json").read_bytes())["metrics"]
    for name, want in RECORDED.items():
        assert [float(x).hex() for x in metrics[name]["mean"]] == want, name
