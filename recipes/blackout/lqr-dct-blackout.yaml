# recipes/blackout/paper-dct-blackout.yaml (radar on, the 30 % blackout training mix, residual DCT-MARL
# with held samples extrapolated and CAPS 0.05) with one change: the residual's base is LQR-CACC at its
# default weights, in its kalman degraded mode (its own gain on the radar Kalman estimate of the
# predecessor's acceleration when V2V samples age out; the filter dCACC's tuned settings, as in
# recipes/paper/tuned/lqr-cacc-kalman.yaml), instead of tuned PATH CACC. This is the learner's best chance:
# its base is the best deployable yardstick of docs/results/yardsticks-paper (all-CAV S_i 0.1166 on the
# test split with the radio on, against tuned PATH's 0.1218; 0.1155 in its kalman mode, same episodes),
# and in a total blackout that base alone scores 0.69x tuned ACC's S_i on the test split, 0.80x on the
# emergency brake (docs/results/blackout). Trained on the numpy twin.
#   dct train recipes/blackout/lqr-dct-blackout.yaml
name: lqr-dct-blackout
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
    base: {name: lqr-cacc, degraded: kalman,
           kalman: {jerk_std_mps3: 8.256, maneuver_time_s: 12.82, gap_std_m: 0.0447, rel_speed_std_mps: 0.02718}}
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
