# The paper's setting (recipes/paper/dct-marl.yaml: SUMO, C-V2X + bursty loss, NGSIM I-80) with dct's
# improvements (README, "Learning methods"; docs/results/residual/): DCT-MARL as a residual policy on the tuned
# PATH CACC, shaping dct, dct's gate, CAPS 0.05, relative and extrapolated inputs, learning rates decayed to 0
# over 300k steps. 3 seeds x 300k (recipes/sweeps/residual-extrap-smooth-300k.yaml): S_i CAV2-5 0.090 / 0.109
# / 0.958 on the training profiles / test split / stress leaders against tuned PATH CACC's 0.091 / 0.110 /
# 0.974, every CAV's RMS jerk <= 1.19x PATH's (mean over seeds), no collision.
# Sensing: the policy network senses V2V only (platoon.radar: false, as in the paper); its PATH base reads the
# radar (dct policies: "V2V + base's radar").
name: paper-dct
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
  name: dct-marl
  gate_fixes: true
  # a residual of +-1 m/s^2 on the dct-tuned PATH CACC (recipes/paper/tuned/path-cacc.yaml)
  residual:
    range_mps2: 1.0
    base: {name: path-cacc, c1: 0.05197, xi: 0.9559, omega_n: 0.6764, max_age_ms: 488.3, degraded: acc,
           fallback: {name: acc, kp: 0.1441, kv: 1.105}}
  own_speed: false        # inputs relative to the vehicle: nothing the policy sees grows with cruising speed
  extrapolate_held: true  # a sample tau old is predicted over tau, not used as if fresh
train:
  total_steps: 300000
  # the paper's 0.99 did not learn within our budgets (quickstart, 40k steps: mean S_i 33.6 at 0.99,
  # 0.84 at 0.95, 0.31 at 0.90); 0.95 is a 2 s horizon, longer than the platoon's closed-loop dynamics
  gamma: 0.95
  lr_actor: 3.0e-4
  lr_critic: 2.5e-4
  batch_size: 256
  lr_final_fraction: 0.0
  shaping: dct
  smooth_weight: 0.05  # CAPS; at 0.02 the rear CAV's RMS jerk on the stress leaders was 1.24x tuned PATH's
eval:
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337,
             i80_0400_veh348]
  splits: [test]  # and the 42 NGSIM leaders no recipe trains on (metrics.json: splits.test)
  seeds: [0, 1, 2]
record:
  every_step: true
  checkpoint_every_steps: 50000
