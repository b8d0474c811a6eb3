# dwoc tuned by `dct tune` (study run 20261224-194216-regime-headway-0.3-delay-100-300-dwoc-s0-282be0): trial 14 of 16, seeded TPE (study seed 0).
# Objective on the TRAINING profiles x 2 random windows each, recipe channel: mean S_i
#   0.1009 (default 1.1686); no collision; worst CAV RMS jerk 0.286 m/s^3 <= 0.306
#   (1.2 x the default's).
# Tuned with --set algo=dwoc --set name=regime-headway-0.3-delay-100-300-dwoc (applied below: they chose the controller).
# Tuned fields: algo.predecessors, algo.kp, algo.kv, algo.ka, algo.age_scale_ms, algo.loss_window_steps, algo.hop_decay, algo.max_age_ms, algo.kalman.jerk_std_mps3, algo.kalman.maneuver_time_s, algo.kalman.gap_std_m, algo.kalman.rel_speed_std_mps. Everything else is the source recipe's.
# Budget: reduced (PATH's regime studies ran 16 trials x 4 windows per training profile), numpy backend as the recipe says, one job at a time on a loaded 2-core machine:
#   dct tune recipes/regimes/headway-0.3-delay-100-300.yaml --set algo=dwoc --set name=regime-headway-0.3-delay-100-300-dwoc \
#     --trials 16 --episodes-per-profile 2 --time-budget 6m -j 1 --out recipes/regimes/tuned/dwoc/headway-0.3-delay-100-300.yaml
name: regime-headway-0.3-delay-100-300-dwoc-tuned
seed: 0
platoon: {radar: true, headway_s: 0.3, standstill_m: 2.0}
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
    delay: {kind: uniform, low_ms: 100, high_ms: 300}
algo:
  name: dwoc
  kalman: {jerk_std_mps3: 7.826, maneuver_time_s: 0.3095, gap_std_m: 0.2803, rel_speed_std_mps: 0.07733}
  predecessors: 4
  kp: 0.2634
  kv: 0.4325
  ka: 0.8487
  age_scale_ms: 26.5
  loss_window_steps: 6
  hop_decay: 0.4951
  max_age_ms: 336.0
train: {total_steps: 100000, gamma: 0.95, warmup_steps: 4000, batch_size: 256, updates_per_step: 1.0, shaping: dct,
  smooth_weight: 0.05}
eval:
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337, i80_0400_veh348]
  splits: [test]
  seeds: [0]
record: {every_step: true, checkpoint_every_steps: 20000}
