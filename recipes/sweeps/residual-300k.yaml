# dct's DCT-MARL in the paper's setting (recipes/paper/dct-marl.yaml: SUMO, C-V2X + Gilbert-Elliott loss,
# NGSIM I-80), with every improvement of docs/concepts/methods.md, "Learning methods", on: a residual policy on the tuned PATH
# CACC (recipes/paper/tuned/path-cacc.yaml's gains, correction within ±1 m/s^2), shaping dct, dct's gate,
# CAPS smoothness 0.02. Seeds 0-2 at 300k steps, the budget the learning targets are stated at.
#   dct sweep recipes/sweeps/residual-300k.yaml --jobs 2
#   dct report <this sweep> <classical sweep> --out docs/results/residual
name: resid-300k
description: DCT-MARL with dct's improvements (residual on tuned PATH CACC, shaping dct, gate fixes, CAPS) x seeds 0-2, 300k
base: ../paper/dct-marl.yaml
axes:
  seed: [0, 1, 2]
set:
  train.total_steps: 300000
  train.shaping: dct
  train.smooth_weight: 0.02
  algo.gate_fixes: true
  algo.residual:
    range_mps2: 1.0
    base: {name: path-cacc, c1: 0.05197, xi: 0.9559, omega_n: 0.6764, max_age_ms: 488.3, degraded: acc,
           fallback: {name: acc, kp: 0.1441, kv: 1.105}}
