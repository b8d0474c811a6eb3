# lqr-cacc tuned by `dct tune` (study run 20261224-233958-regime-headway-0.3-lqr-cacc-s0-fc4d9b): trial 47 of 48, seeded TPE (study seed 0).
# Objective on the TRAINING profiles x 4 random windows each, recipe channel: mean S_i
#   0.0223 (default 0.0230); no collision; worst CAV RMS jerk 0.347 m/s^3 <= 0.513
#   (1.2 x the default's).
# Tuned with --set algo=lqr-cacc --set name=regime-headway-0.3-lqr-cacc --set algo.degraded=kalman --set algo.kalman.jerk_std_mps3=8.256 --set algo.kalman.maneuver_time_s=12.82 --set algo.kalman.gap_std_m=0.0447 --set algo.kalman.rel_speed_std_mps=0.02718 (applied below: they chose the controller).
# Tuned fields: algo.q_speed, algo.q_accel, algo.r_input, algo.pred_accel_decay, algo.max_age_ms, algo.kalman.jerk_std_mps3, algo.kalman.maneuver_time_s, algo.kalman.gap_std_m, algo.kalman.rel_speed_std_mps. Everything else is the source recipe's.
# Budget: 48 trials x 4 windows per training profile (PATH's regime studies ran 16 x 4), numpy backend as the
#   recipe says, one job at a time on a 2-core machine (9 min). The earlier 16 x 2 study's gains are its
#   trial 11 (0.0224 on this objective); this study's best is below them:
#   dct tune recipes/regimes/headway-0.3.yaml --set algo=lqr-cacc --set name=regime-headway-0.3-lqr-cacc \
#     --set algo.degraded=kalman --set algo.kalman.jerk_std_mps3=8.256 --set algo.kalman.maneuver_time_s=12.82 \
#     --set algo.kalman.gap_std_m=0.0447 --set algo.kalman.rel_speed_std_mps=0.02718 \
#     --trials 48 --episodes-per-profile 4 --time-budget 22m -j 1 --out recipes/regimes/tuned/lqr-cacc/headway-0.3.yaml
name: regime-headway-0.3-lqr-cacc-tuned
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
    delay: {kind: uniform, low_ms: 10, high_ms: 150}
algo:
  name: lqr-cacc
  degraded: kalman
  kalman: {jerk_std_mps3: 15.64, maneuver_time_s: 7.898, gap_std_m: 0.01538, rel_speed_std_mps: 0.1602}
  q_speed: 4.578
  q_accel: 0.371
  r_input: 0.01086
  pred_accel_decay: 0.6343
  max_age_ms: 315.0
train: {total_steps: 100000, gamma: 0.95, warmup_steps: 4000, batch_size: 256, updates_per_step: 1.0, shaping: dct,
  smooth_weight: 0.05}
eval:
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337, i80_0400_veh348]
  splits: [test]
  seeds: [0]
record: {every_step: true, checkpoint_every_steps: 20000}
