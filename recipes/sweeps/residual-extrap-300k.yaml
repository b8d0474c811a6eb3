# recipes/sweeps/residual-relative-300k.yaml (the decay variant without the own-speed input) with the held V2V
# samples predicted over their age to the current instant (algo.extrapolate_held). Without the speed input
# the relative variant lost S_i (test split 0.122 against the decay variant's 0.107), most on the 22-30 m/s
# highway waves: a sample tau old is off by about v*tau, which the policy cannot correct without v. With the
# prediction every input is relative and fresh, so nothing the policy sees grows with the cruising speed.
# Seeds 0-2 at 300k; evaluated like the others (training profiles, test split, stress leaders).
#   dct sweep recipes/sweeps/residual-extrap-300k.yaml --jobs 3
name: resid-extrap-300k
description: residual-relative-300k with held samples extrapolated over their age x seeds 0-2, 300k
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
  algo.extrapolate_held: true
  algo.residual:
    range_mps2: 1.0
    base: {name: path-cacc, c1: 0.05197, xi: 0.9559, omega_n: 0.6764, max_age_ms: 488.3, degraded: acc,
           fallback: {name: acc, kp: 0.1441, kv: 1.105}}
