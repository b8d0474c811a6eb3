# path-cacc tuned by `dct tune` (study run 20261224-002233-regime-headway-0.5-burst-2s-s0-bd4fca): trial 14 of 16, seeded TPE (study seed 0).
# Objective on the TRAINING profiles x 4 random windows each, recipe channel: mean S_i
#   0.0883 (default 0.1260); no collision; worst CAV RMS jerk 0.464 m/s^3 <= 0.648
#   (1.2 x the default's).
# Tuned fields: algo.c1, algo.xi, algo.omega_n, algo.max_age_ms, algo.fallback.kp, algo.fallback.kv. Everything else is the source recipe's.
# Radio weight: 1.709 = S 0.0730 / 0.0427 (perfect channel), all-CAV mean S_i, 42 test-split episodes, with this file's path-cacc gains (`dct regimes weigh`; docs/results/regimes/)
name: regime-headway-0.5-burst-2s-tuned
seed: 0
platoon: {radar: true, headway_s: 0.5}
safety: {enabled: false}
leader:
  source: mixed
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337, i80_0400_veh348]
  window_steps: 600
  random_offset: true
  synthetic: {count: 8, duration_s: 70.0}
sim: {backend: numpy, envs: 8}
channel:
  model: abstract
  max_age_ms: 500
  abstract:
    loss: {kind: gilbert-elliott, p_good_to_bad: 0.02, p_bad_to_good: 0.05, loss_good: 0.0, loss_bad: 1.0}
    delay: {kind: uniform, low_ms: 10, high_ms: 150}
algo:
  name: path-cacc
  degraded: acc  # the degraded mode these gains were tuned (and the weight measured) with
  fallback: {name: acc, kp: 0.1493, kv: 1.689}
  c1: 0.04859
  xi: 0.9376
  omega_n: 1.885
  max_age_ms: 486.7
train: {total_steps: 100000, gamma: 0.95, warmup_steps: 4000, batch_size: 256, updates_per_step: 1.0, shaping: dct,
  smooth_weight: 0.05}
eval:
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337, i80_0400_veh348]
  splits: [test]
  seeds: [0]
record: {every_step: true, checkpoint_every_steps: 20000}
