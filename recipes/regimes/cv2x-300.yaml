# A congested radio: C-V2X mode 4 with the paper's link parameters and 300 background vehicles/km on each of
# the two neighbouring lanes (drawn by the channel around the platoon), no extra impairment layer: every loss
# is the model's own (SPS collisions and half-duplex misses that grow with density, path loss, shadowing).
# Radio weight: 1.020 = S 0.1265 / 0.1240 (perfect channel), all-CAV mean S_i, 42 test-split episodes, with this file's path-cacc gains (`dct regimes weigh`; docs/results/regimes/)
name: regime-cv2x-300
seed: 0
platoon: {radar: true}
leader:
  source: mixed
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337, i80_0400_veh348]
  window_steps: 600
  random_offset: true
  synthetic: {count: 8, duration_s: 70.0}
sim: {backend: numpy, envs: 8, background: {per_km: 300}}  # drawn by the channel
channel:
  model: cv2x
  max_age_ms: 500
  cv2x: {tx_power_dbm: 23, bandwidth_mhz: 10, subchannels: 4, rbs_per_subchannel: 10, packet_bytes: 190,
         interval_ms: 100, pathloss_exponent: 2.15, shadowing_std_db: 3.0}
algo:  # PATH CACC with the gains `dct tune` found for the quickstart (recipes/tuned/quickstart-path-cacc.yaml)
  name: path-cacc
  degraded: acc  # the degraded mode these gains were tuned (and the weight measured) with
  fallback: {name: acc, kp: 0.07487, kv: 1.511}
  c1: 0.005125
  xi: 1.073
  omega_n: 1.843
  max_age_ms: 353.3
train: {total_steps: 100000, gamma: 0.95, warmup_steps: 4000, batch_size: 256, updates_per_step: 1.0, shaping: dct,
  smooth_weight: 0.05}
eval:
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337, i80_0400_veh348]
  splits: [test]
  seeds: [0]
record: {every_step: true, checkpoint_every_steps: 20000}
