# recipes/sweeps/residual-extrap-300k.yaml (relative, fresh inputs) with synthetic leaders in a quarter of the
# training episodes, as residual-mix-300k.yaml. The extrapolated variant meets issue 15's jerk bar on the NGSIM
# leaders (worst CAV 1.14x tuned PATH CACC) but not on the stress leaders (rear CAV 1.24x, most on the
# stop-and-go from standstill), which it never trained near; this asks whether a quarter of 2-26 m/s
# synthetic leaders with hard brakes closes that without giving back the NGSIM result. Seeds 0-2 at 300k.
#   dct sweep recipes/sweeps/residual-extrap-mix-300k.yaml --jobs 3
name: resid-extrap-mix-300k
description: residual-extrap-300k with synthetic leaders in 25 % of the training episodes x seeds 0-2, 300k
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
  sim.road_length_m: 2500
  leader.source: mixed
  leader.synthetic: {count: 6, duration_s: 70.0, mean_speed_range_mps: [2.0, 26.0], wave_amplitude_mps: 3.0,
                     brakes_per_minute: 1.0, brake_limit_mps2: 3.0, share: 0.25}
