# acc tuned by `dct tune` (study run 20261224-061855-regime-headway-0.5-acc-s0-35b167): trial 2 of 16, seeded TPE (study seed 0).
# Objective on the TRAINING profiles x 4 random windows each, recipe channel: mean S_i
#   0.3596 (default 1.8294); no collision; worst CAV RMS jerk 0.349 m/s^3 <= 0.424
#   (1.2 x the default's).
# Tuned with --set algo=acc --set name=regime-headway-0.5-acc (applied below: they chose the controller).
# Tuned fields: algo.kp, algo.kv. Everything else is the source recipe's.
name: regime-headway-0.5-acc-tuned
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
    loss: {kind: gilbert-elliott, p_good_to_bad: 0.05, p_bad_to_good: 0.3, loss_good: 0.0, loss_bad: 1.0}
    delay: {kind: uniform, low_ms: 10, high_ms: 150}
algo: {name: acc, kp: 0.3333, kv: 1.307}
train: {total_steps: 100000, gamma: 0.95, warmup_steps: 4000, batch_size: 256, updates_per_step: 1.0, shaping: dct,
  smooth_weight: 0.05}
eval:
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337, i80_0400_veh348]
  splits: [test]
  seeds: [0]
record: {every_step: true, checkpoint_every_steps: 20000}
