# dmpc-cacc tuned by `dct tune` (study run 20261224-124807-regime-headway-0.3-delay-100-300-dmpc-cacc-s0-9e0797): trial 18 of 24, seeded TPE (study seed 0).
# Objective on the TRAINING profiles x 1 random windows each, recipe channel: mean S_i
#   0.0321 (default 0.0384); no collision; worst CAV RMS jerk 1.137 m/s^3 <= 1.423
#   (1.2 x the default's).
# Tuned with --set algo=dmpc-cacc --set name=regime-headway-0.3-delay-100-300-dmpc-cacc (applied below: they chose the controller).
# Tuned fields: algo.horizon_steps, algo.q_speed, algo.r_input, algo.r_delta, algo.pred_accel_decay, algo.max_age_ms, algo.fallback.kp, algo.fallback.kv. Everything else is the source recipe's.
# Budget: reduced (PATH's regime studies ran 16 trials x 4 windows per training profile), numpy backend as the recipe says, one job at a time on a loaded 2-core machine:
#   dct tune recipes/regimes/headway-0.3-delay-100-300.yaml --set algo=dmpc-cacc --set name=regime-headway-0.3-delay-100-300-dmpc-cacc \
#     --trials 16 --episodes-per-profile 1 --time-budget 8m -j 1 --out recipes/regimes/tuned/dmpc-cacc/headway-0.3-delay-100-300.yaml
#   (its best was trial 0, the default: the 10 random start-up trials found nothing better), then
#   dct tune --resume 20261224-124807-regime-headway-0.3-delay-100-300-dmpc-cacc-s0-9e0797 --trials 24 --time-budget 4m -j 1 --out recipes/regimes/tuned/dmpc-cacc/headway-0.3-delay-100-300.yaml
name: regime-headway-0.3-delay-100-300-dmpc-cacc-tuned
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
  name: dmpc-cacc
  fallback: {name: acc, kp: 0.1515, kv: 1.248}
  horizon_steps: 18
  q_speed: 0.4913
  r_input: 0.009319
  r_delta: 0.01371
  pred_accel_decay: 0.9348
  max_age_ms: 475.8
train: {total_steps: 100000, gamma: 0.95, warmup_steps: 4000, batch_size: 256, updates_per_step: 1.0, shaping: dct,
  smooth_weight: 0.05}
eval:
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337, i80_0400_veh348]
  splits: [test]
  seeds: [0]
record: {every_step: true, checkpoint_every_steps: 20000}
