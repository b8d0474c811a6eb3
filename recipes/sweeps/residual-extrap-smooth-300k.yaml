# recipes/sweeps/residual-extrap-300k.yaml (the shipped paper-setting variant) with the CAPS temporal
# smoothness weight 0.05 instead of 0.02. The extrapolated variant misses one issue-15 target: the rear CAV's
# RMS jerk on the stress leaders is 1.24x tuned PATH CACC's (bar 1.2x). On the quickstart the same change
# (0.02 -> 0.05) took the worst per-CAV jerk ratio from 1.21x to 1.16x at an unchanged S_i; this asks whether
# it does the same in the paper setting, without training on synthetic leaders (which cost the NGSIM result).
# Seeds 0-2 at 300k; evaluated like the others (training profiles, test split, stress leaders).
#   dct sweep recipes/sweeps/residual-extrap-smooth-300k.yaml --jobs 3
name: resid-extrap-smooth-300k
description: residual-extrap-300k with CAPS weight 0.05 x seeds 0-2, 300k
base: ../paper/dct-marl.yaml
axes:
  seed: [0, 1, 2]
set:
  train.total_steps: 300000
  train.lr_final_fraction: 0.0
  train.shaping: dct
  train.smooth_weight: 0.05
  algo.gate_fixes: true
  algo.own_speed: false
  algo.extrapolate_held: true
  algo.residual:
    range_mps2: 1.0
    base: {name: path-cacc, c1: 0.05197, xi: 0.9559, omega_n: 0.6764, max_age_ms: 488.3, degraded: acc,
           fallback: {name: acc, kp: 0.1441, kv: 1.105}}
