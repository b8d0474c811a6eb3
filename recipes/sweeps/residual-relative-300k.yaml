# recipes/sweeps/residual-lrdecay-300k.yaml with one change: the policy does not see its own speed
# (algo.own_speed: false), so every input is relative to the vehicle. The decay variant trained on the NGSIM
# leaders (about 0-15 m/s) and its jerk grew with the stress leader's speed (per CAV up to 1.9x tuned PATH
# CACC's at 20 m/s, 2.3x on the 22-30 m/s highway waves, 2.9x braking from 30 m/s: table.py --stress-profiles);
# the platoon's error dynamics do not depend on the cruising speed, so the policy need not either.
# Seeds 0-2 at 300k; evaluated like the others (training profiles, test split, stress leaders).
#   dct sweep recipes/sweeps/residual-relative-300k.yaml --jobs 3
name: resid-relative-300k
description: residual-lrdecay-300k with speed-relative inputs (algo.own_speed false) x seeds 0-2, 300k
base: ../paper/dct-marl.yaml
axes:
  seed: [0, 1, 2]
set:
  train.total_steps: 300000
  train.lr_final_fraction: 0.0
  train.shaping: dct
  train.smooth_weight: 0.02
  algo.gate_fixes: true
  algo.own_speed: false
  algo.residual:
    range_mps2: 1.0
    base: {name: path-cacc, c1: 0.05197, xi: 0.9559, omega_n: 0.6764, max_age_ms: 488.3, degraded: acc,
           fallback: {name: acc, kp: 0.1441, kv: 1.105}}
