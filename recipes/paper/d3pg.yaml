# The paper's setting (sec. V-A, Table I): 6 vehicles, NGSIM I-80 leader, SUMO, C-V2X mode 4.
# Every recipe in this folder is identical except `algo` (and the name), so `dct compare` is fair.
# Paper-faithful sensing: the learners sense no radar (platoon.radar: false), so V2V only: blind when it dies
# (dct policies: "V2V only (paper-faithful)"; recipes/blackout/ has radar-equipped learner recipes).
name: paper-d3pg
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
  name: d3pg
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
