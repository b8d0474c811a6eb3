# The shipped paper-dct recipe (recipes/paper-dct.yaml: residual DCT-MARL on tuned PATH CACC, held samples
# extrapolated, CAPS 0.05) with the same sensors as every classical controller and a blackout training mix
# (issue 31): radar on, 30 % of the training episodes lose every V2V packet for a window (onset 5-50 s,
# 2-15 s long), and the residual's base degrades to Ploeg's Kalman estimate from radar when its samples
# age out, not to ACC. Trained on the numpy twin of the SUMO road (same dynamics, ~10x faster).
#   dct train recipes/blackout/paper-dct-blackout.yaml
name: paper-dct-blackout
seed: 0
platoon: {n_vehicles: 6, dt_s: 0.1, tau_s: 0.5, headway_s: 1.0, standstill_m: 2.0, length_m: 4.5,
          d_safe_m: 2.0, accel_min_mps2: -3.0, accel_max_mps2: 3.0, speed_max_mps: 30.0,
          radar: true}
reward: {w_gap: 1.0, w_speed: 1.0, w_jerk: 0.1, w_safe: 10.0}
leader:
  source: ngsim
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337,
             i80_0400_veh348]
  window_steps: 600
  random_offset: true
sim:
  backend: numpy
  envs: 16
  background: {per_km: 75}
channel:
  model: cv2x
  max_age_ms: 500
  cv2x: {tx_power_dbm: 23, bandwidth_mhz: 10, subchannels: 4, rbs_per_subchannel: 10, packet_bytes: 190,
         interval_ms: 100, pathloss_exponent: 2.15, shadowing_std_db: 3.0}
  impair:
    loss: {kind: gilbert-elliott, p_good_to_bad: 0.05, p_bad_to_good: 0.3, loss_good: 0.0, loss_bad: 1.0}
algo:
  name: dct-marl
  gate_fixes: true
  own_speed: false
  extrapolate_held: true
  residual:
    range_mps2: 1.0
    base: {name: path-cacc, c1: 0.05197, xi: 0.9559, omega_n: 0.6764, max_age_ms: 488.3, degraded: kalman,
           fallback: {name: acc, kp: 0.1441, kv: 1.105}}
train:
  total_steps: 300000
  gamma: 0.95
  lr_actor: 3.0e-4
  lr_critic: 2.5e-4
  batch_size: 256
  lr_final_fraction: 0.0
  shaping: dct
  smooth_weight: 0.05
  blackout: {fraction: 0.3, onset_s: [5.0, 50.0], duration_s: [2.0, 15.0]}
eval:
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337,
             i80_0400_veh348]
  splits: [test]
  seeds: [0, 1, 2]
record:
  every_step: true
  checkpoint_every_steps: 50000
