# ploeg-cacc tuned by `dct tune` (study run 20261224-193953-regime-burst-2s-ploeg-cacc-s0-9b8090): trial 12 of 16, seeded TPE (study seed 0).
# Objective on the TRAINING profiles x 2 random windows each, recipe channel: mean S_i
#   0.2126 (default 0.4727); no collision; worst CAV RMS jerk 0.213 m/s^3 <= 0.277
#   (1.2 x the default's).
# Tuned with --set algo=ploeg-cacc --set name=regime-burst-2s-ploeg-cacc (applied below: they chose the controller).
# Tuned fields: algo.kp, algo.kd, algo.max_age_ms, algo.kalman.jerk_std_mps3, algo.kalman.maneuver_time_s, algo.kalman.gap_std_m, algo.kalman.rel_speed_std_mps. Everything else is the source recipe's.
# Budget: reduced (PATH's regime studies ran 16 trials x 4 windows per training profile), numpy backend as the recipe says, one job at a time on a loaded 2-core machine:
#   dct tune recipes/regimes/burst-2s.yaml --set algo=ploeg-cacc --set name=regime-burst-2s-ploeg-cacc \
#     --trials 16 --episodes-per-profile 2 --time-budget 6m -j 1 --out recipes/regimes/tuned/ploeg-cacc/burst-2s.yaml
name: regime-burst-2s-ploeg-cacc-tuned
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
  name: ploeg-cacc
  kalman: {jerk_std_mps3: 11.41, maneuver_time_s: 0.3221, gap_std_m: 0.02365, rel_speed_std_mps: 0.06676}
  kp: 1.12
  kd: 1.965
  max_age_ms: 202.1
train: {total_steps: 100000, gamma: 0.95, warmup_steps: 4000, batch_size: 256, updates_per_step: 1.0, shaping: dct,
  smooth_weight: 0.05}
eval:
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337, i80_0400_veh348]
  splits: [test]
  seeds: [0]
record: {every_step: true, checkpoint_every_steps: 20000}
