# path-cacc tuned by `dct tune` (study run 20261224-001250-regime-burst-2s-s0-eed862): trial 3 of 16, seeded TPE (study seed 0).
# Objective on the TRAINING profiles x 4 random windows each, recipe channel: mean S_i
#   0.2568 (default 0.2855); no collision; worst CAV RMS jerk 0.336 m/s^3 <= 0.694
#   (1.2 x the default's).
# Tuned fields: algo.c1, algo.xi, algo.omega_n, algo.max_age_ms, algo.fallback.kp, algo.fallback.kv. Everything else is the source recipe's.
# Radio weight: 1.117 = S 0.1708 / 0.1529 (perfect channel), all-CAV mean S_i, 42 test-split episodes, with this file's path-cacc gains (`dct regimes weigh`; docs/results/regimes/)
name: regime-burst-2s-tuned
seed: 0
platoon: {radar: true}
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
  fallback: {name: acc, kp: 0.1149, kv: 0.8847}
  c1: 0.3697
  xi: 0.6742
  omega_n: 1.347
  max_age_ms: 391.8
train: {total_steps: 100000, gamma: 0.95, warmup_steps: 4000, batch_size: 256, updates_per_step: 1.0, shaping: dct,
  smooth_weight: 0.05}
eval:
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337, i80_0400_veh348]
  splits: [test]
  seeds: [0]
record: {every_step: true, checkpoint_every_steps: 20000}
