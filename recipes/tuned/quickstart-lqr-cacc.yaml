# lqr-cacc tuned by `dct tune` (study run 20261223-233826-quickstart-lqr-cacc-s0-36774b): trial 13 of 32, seeded TPE (study seed 0).
# Objective on the TRAINING profiles x 4 random windows each, recipe channel: mean S_i
#   0.1846 (default 0.1852); no collision; worst CAV RMS jerk 0.218 m/s^3 <= 0.353
#   (1.2 x the default's).
# Tuned with --set algo=lqr-cacc --set name=quickstart-lqr-cacc (applied below: they chose the controller).
# Tuned fields: algo.q_speed, algo.q_accel, algo.r_input, algo.pred_accel_decay, algo.max_age_ms, algo.fallback.kp, algo.fallback.kv. Everything else is the source recipe's.
name: quickstart-lqr-cacc-tuned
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
    loss: {kind: gilbert-elliott, p_good_to_bad: 0.05, p_bad_to_good: 0.3, loss_good: 0.0, loss_bad: 1.0}
    delay: {kind: uniform, low_ms: 10, high_ms: 150}
algo:
  name: lqr-cacc
  fallback: {name: acc, kp: 1.236, kv: 1.308}
  q_speed: 0.8886
  q_accel: 0.01366
  r_input: 0.154
  pred_accel_decay: 0.8518
  max_age_ms: 372.8
train: {total_steps: 100000, gamma: 0.95, warmup_steps: 4000, batch_size: 256, updates_per_step: 1.0, shaping: dct,
  smooth_weight: 0.05}
eval:
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337, i80_0400_veh348]
  splits: [test]
  seeds: [0]
record: {every_step: true, checkpoint_every_steps: 20000}
