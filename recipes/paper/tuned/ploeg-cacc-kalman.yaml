# Ploeg CACC tuned in its kalman degraded mode (the gains drive both modes, so they are tuned together).
# recipes/paper/tuned/ploeg-cacc.yaml's gains were tuned on the ACC fallback: k_p / k_d = 0.09 1/s leaves a
# closed-loop mode with a 10.7 s time constant, which a 5 s outage excites (docs/concepts/degradation.md).
# Gains and max_age_ms: the 24-trial study below. The filter: dCACC's tuned settings, since Ploeg's degraded
# mode is dCACC's law at nearly the same gains (k_p 1.415, k_d 1.947); the study's own filter (jerk 18.5,
# manoeuvre time 0.32 s, gap 0.0126, rel. speed 0.0170) was tuned where V2V is mostly on and is worse on
# radar alone (total blackout 1.41x tuned ACC's S_i on the test split, against 0.86x with this one). On the
# study's objective this recipe scores mean S_i 0.1132 (worst CAV RMS jerk 0.283), the study's best 0.1178
# (trial 0 of `dct tune recipes/paper/tuned/ploeg-cacc-kalman.yaml --set sim.backend=numpy --trials 1`).
# ploeg-cacc tuned by `dct tune` (study run 20261224-024815-paper-ploeg-cacc-s0-d0aba6): trial 23 of 24, seeded TPE (study seed 0).
# Objective on the TRAINING profiles x 4 random windows each, recipe channel: mean S_i
#   0.1178 (default 0.3532); no collision; worst CAV RMS jerk 0.283 m/s^3 <= 0.338
#   (1.2 x the default's).
# Tuned with --set algo.degraded=kalman (applied below: they chose the controller).
# Tuned with --set sim.backend=numpy (not applied below).
# Tuned fields: algo.kp, algo.kd, algo.max_age_ms, algo.kalman.jerk_std_mps3, algo.kalman.maneuver_time_s, algo.kalman.gap_std_m, algo.kalman.rel_speed_std_mps. Everything else is the source recipe's
# (but algo.kalman: dCACC's, as above).
name: paper-ploeg-cacc-kalman-tuned
seed: 0
platoon: {n_vehicles: 6, dt_s: 0.1, tau_s: 0.5, headway_s: 1.0, standstill_m: 2.0, length_m: 4.5, d_safe_m: 2.0,
  accel_min_mps2: -3.0, accel_max_mps2: 3.0, speed_max_mps: 30.0}
reward: {w_gap: 1.0, w_speed: 1.0, w_jerk: 0.1, w_safe: 10.0}
leader:
  source: ngsim
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337, i80_0400_veh348]
  window_steps: 600
  random_offset: true
sim:
  backend: sumo
  road_length_m: 1000
  envs: 16
  background: {per_km: 75}
channel:
  model: cv2x
  max_age_ms: 500
  cv2x: {tx_power_dbm: 23, bandwidth_mhz: 10, subchannels: 4, rbs_per_subchannel: 10, packet_bytes: 190, interval_ms: 100,
    pathloss_exponent: 2.15, shadowing_std_db: 3.0}
  impair:
    loss: {kind: gilbert-elliott, p_good_to_bad: 0.05, p_bad_to_good: 0.3, loss_good: 0.0, loss_bad: 1.0}
algo:
  name: ploeg-cacc
  degraded: kalman
  # dCACC's tuned filter (recipes/paper/tuned/dcacc.yaml): see the header
  kalman: {jerk_std_mps3: 8.256, maneuver_time_s: 12.82, gap_std_m: 0.0447, rel_speed_std_mps: 0.02718}
  kp: 1.407
  kd: 2.492
  max_age_ms: 221.5
train: {total_steps: 1000000, gamma: 0.95, lr_actor: 0.0003, lr_critic: 0.00025, batch_size: 256}
eval:
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337, i80_0400_veh348]
  splits: [test]
  seeds: [0, 1, 2]
record: {every_step: true, checkpoint_every_steps: 50000}
