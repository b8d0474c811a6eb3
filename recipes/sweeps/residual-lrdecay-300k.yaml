# recipes/sweeps/residual-300k.yaml (dct's DCT-MARL in the paper setting: residual on tuned PATH CACC, shaping
# dct, gate fixes, CAPS 0.02) with one change: every learning rate decays linearly to 0 over the 300k steps
# (train.lr_final_fraction), so the final checkpoint is not one draw of a policy still moving by a few
# per cent between checkpoints (docs/results/residual/, checkpoint curves). Seeds 0-2 at 300k.
#   dct sweep recipes/sweeps/residual-lrdecay-300k.yaml --jobs 2
name: resid-lrdecay-300k
description: residual-300k with learning rates decayed linearly to 0 x seeds 0-2, 300k
base: ../paper/dct-marl.yaml
axes:
  seed: [0, 1, 2]
set:
  train.total_steps: 300000
  train.lr_final_fraction: 0.0
  train.shaping: dct
  train.smooth_weight: 0.02
  algo.gate_fixes: true
  algo.residual:
    range_mps2: 1.0
    base: {name: path-cacc, c1: 0.05197, xi: 0.9559, omega_n: 0.6764, max_age_ms: 488.3, degraded: acc,
           fallback: {name: acc, kp: 0.1441, kv: 1.105}}
