# LQR-CACC at its default weights (the yardstick of docs/results/yardsticks-paper, the best deployable
# method there: all-CAV S_i 0.1166 on the test split with the radio on) in its kalman degraded mode: without
# a fresh V2V sample (older than max_age_ms, or none) it keeps its own gain, a_{i-1} the radar Kalman
# estimate of the predecessor's acceleration (Ploeg et al., IEEE T-ITS 16(1), 2015), not the ACC fallback
# that `degraded: acc`, the method's default, hands it to. Nothing is tuned: the weights and max_age_ms are
# the defaults; the filter is dCACC's tuned settings (recipes/paper/tuned/dcacc.yaml), tuned on radar
# alone, as recipes/paper/tuned/ploeg-cacc-kalman.yaml takes them. Radio on, test split (its eval set, 126
# episodes, --set sim.backend=numpy): all-CAV S_i 0.1155 (0.1166 with `degraded: acc`); in every case of the
# blackout suite 0.69x (test split) / 0.80x (emergency brake) tuned ACC's S_i (docs/results/blackout).
name: paper-lqr-cacc-kalman
seed: 0
platoon: {n_vehicles: 6, dt_s: 0.1, tau_s: 0.5, headway_s: 1.0, standstill_m: 2.0, length_m: 4.5,
          d_safe_m: 2.0, accel_min_mps2: -3.0, accel_max_mps2: 3.0, speed_max_mps: 30.0}
reward: {w_gap: 1.0, w_speed: 1.0, w_jerk: 0.1, w_safe: 10.0}
leader:
  source: ngsim
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337,
             i80_0400_veh348]
  window_steps: 600
  random_offset: true
sim:
  backend: sumo
  road_length_m: 1000
  envs: 16
  background: {per_km: 75}  # drawn by the channel around the platoon (in_sumo: false)
channel:
  model: cv2x
  max_age_ms: 500
  cv2x: {tx_power_dbm: 23, bandwidth_mhz: 10, subchannels: 4, rbs_per_subchannel: 10, packet_bytes: 190,
         interval_ms: 100, pathloss_exponent: 2.15, shadowing_std_db: 3.0}
  # cv2x alone loses ~1 % at platoon spacings even on a dense highway (docs/concepts/channel.md);
  # a bursty Gilbert-Elliott layer brings the loss to the ~15 % regime the paper studies.
  impair:
    loss: {kind: gilbert-elliott, p_good_to_bad: 0.05, p_bad_to_good: 0.3, loss_good: 0.0, loss_bad: 1.0}
algo:
  name: lqr-cacc
  degraded: kalman
  # dCACC's tuned filter (recipes/paper/tuned/dcacc.yaml): see the header
  kalman: {jerk_std_mps3: 8.256, maneuver_time_s: 12.82, gap_std_m: 0.0447, rel_speed_std_mps: 0.02718}
train:
  total_steps: 1000000
  # the paper's 0.99 did not learn within our budgets (quickstart, 40k steps: mean S_i 33.6 at 0.99,
  # 0.84 at 0.95, 0.31 at 0.90); 0.95 is a 2 s horizon, longer than the platoon's closed-loop dynamics
  gamma: 0.95
  lr_actor: 3.0e-4
  lr_critic: 2.5e-4
  batch_size: 256
eval:
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337,
             i80_0400_veh348]
  splits: [test]  # and the 42 NGSIM leaders no recipe trains on (metrics.json: splits.test)
  seeds: [0, 1, 2]
record:
  every_step: true
  checkpoint_every_steps: 50000
