# path-cacc tuned by `dct tune` (study run 20261215-041356-paper-path-cacc-s0-188395): trial 31 of 32, seeded TPE (study seed 0).
# Objective on the TRAINING profiles x 4 random windows each, recipe channel: mean S_i
#   0.0942 (default 0.1612); no collision; worst CAV RMS jerk 0.280 m/s^3 <= 0.373
#   (1.2 x the default's).
# Tuned with --set sim.backend=numpy (not applied below).
# Tuned fields: algo.c1, algo.xi, algo.omega_n, algo.max_age_ms, algo.fallback.kp, algo.fallback.kv. Everything else is the source recipe's.
name: paper-path-cacc-tuned
seed: 0
platoon: {n_vehicles: 6, dt_s: 0.1, tau_s: 0.5, headway_s: 1.0, standstill_m: 2.0, length_m: 4.5, d_safe_m: 2.0,
  accel_min_mps2: -3.0, accel_max_mps2: 3.0, speed_max_mps: 30.0}
reward: {w_gap: 1.0, w_speed: 1.0, w_jerk: 0.1, w_safe: 10.0}
leader:
  source: ngsim
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337, i80_0400_veh348]
  window_steps: 600
  random_offset: true
sim: {backend: sumo, road_length_m: 1000, envs: 16, background: {per_km: 75}}
channel:
  model: cv2x
  max_age_ms: 500
  cv2x: {tx_power_dbm: 23, bandwidth_mhz: 10, subchannels: 4, rbs_per_subchannel: 10, packet_bytes: 190, interval_ms: 100,
    pathloss_exponent: 2.15, shadowing_std_db: 3.0}
  impair:
    loss: {kind: gilbert-elliott, p_good_to_bad: 0.05, p_bad_to_good: 0.3, loss_good: 0.0, loss_bad: 1.0}
algo:
  name: path-cacc
  fallback: {name: acc, kp: 0.1441, kv: 1.105}
  c1: 0.05197
  xi: 0.9559
  omega_n: 0.6764
  max_age_ms: 488.3
  degraded: acc  # the degraded mode these gains were tuned with
train: {total_steps: 1000000, gamma: 0.95, lr_actor: 0.0003, lr_critic: 0.00025, batch_size: 256}
eval:
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337, i80_0400_veh348]
  seeds: [0, 1, 2]
  splits: [test]  # and the 42 NGSIM leaders no recipe trains on (metrics.json: splits.test)
record: {every_step: true, checkpoint_every_steps: 50000}
