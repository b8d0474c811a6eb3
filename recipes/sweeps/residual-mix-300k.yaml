# recipes/sweeps/residual-wide-300k.yaml with the NGSIM profiles weighted up: a quarter of the training
# episodes (not half) draw one of the six synthetic 2-26 m/s traces with hard brakes. The decay variant
# (NGSIM only) was smooth on NGSIM and rough on the stress leaders, the wide one the other way round; this
# asks whether a smaller synthetic share keeps both. Seeds 0-2 at 300k; evaluated like the others.
#   dct sweep recipes/sweeps/residual-mix-300k.yaml --jobs 3
name: resid-mix-300k
description: residual-wide-300k with synthetic leaders in 25 % of the training episodes x seeds 0-2, 300k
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
  sim.road_length_m: 2500
  leader.source: mixed
  leader.synthetic: {count: 6, duration_s: 70.0, mean_speed_range_mps: [2.0, 26.0], wave_amplitude_mps: 3.0,
                     brakes_per_minute: 1.0, brake_limit_mps2: 3.0, share: 0.25}
