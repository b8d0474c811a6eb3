# recipes/sweeps/residual-lrdecay-300k.yaml (residual on tuned PATH CACC, shaping dct, gate fixes, CAPS 0.02,
# learning rates decayed to 0) trained on a wider leader distribution: the six NGSIM profiles plus six
# synthetic traces whose mean speed is drawn from 2-26 m/s, with hard brakes (-3 m/s^2) about once a minute,
# so training sees the speeds and brakes the stress leaders test. The road is 2.5 km so a 60 s window at
# up to 30 m/s stays on it (the background traffic is drawn by the channel around the platoon, so the
# channel does not change). Seeds 0-2 at 300k; evaluated like the others (training profiles, test split).
#   dct sweep recipes/sweeps/residual-wide-300k.yaml --jobs 2
name: resid-wide-300k
description: residual-lrdecay-300k on NGSIM + synthetic 2-26 m/s leaders with hard brakes x seeds 0-2, 300k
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
                     brakes_per_minute: 1.0, brake_limit_mps2: 3.0}
