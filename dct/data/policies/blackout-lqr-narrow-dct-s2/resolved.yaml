name: blackout-lqr-narrow-300k-dct-marl
seed: 2
platoon:
  n_vehicles: 6
  dt_s: 0.1
  tau_s: 0.5
  tau_range_s: null
  headway_s: 1.0
  standstill_m: 2.0
  length_m: 4.5
  d_safe_m: 2.0
  accel_min_mps2: -3.0
  accel_max_mps2: 3.0
  speed_max_mps: 30.0
  radar: true
  init_gap_noise_m: 0.0
reward:
  w_gap: 1.0
  w_speed: 1.0
  w_jerk: 0.1
  w_safe: 10.0
safety:
  enabled: true
  min_gap_m: 1.5
  brake_mps2: null
  learner_action: proposed
  learner_penalty: 1.0
leader:
  source: ngsim
  profiles:
  - i80_0400_veh2139
  - i80_0400_veh2441
  - i80_0400_veh368
  - i80_0400_veh232
  - i80_0400_veh2337
  - i80_0400_veh348
  ngsim_vehicle_id: null
  window_steps: 600
  random_offset: true
  synthetic:
    count: 8
    duration_s: 70.0
    mean_speed_mps: 7.0
    wave_amplitude_mps: 3.0
    wave_period_s:
    - 15.0
    - 40.0
    accel_limit_mps2: 2.0
    mean_speed_range_mps: null
    brakes_per_minute: 0.0
    brake_limit_mps2: null
    share: null
sim:
  backend: numpy
  kernel: null
  road_length_m: 1000.0
  envs: 16
  background:
    per_km: 75.0
    lanes: 2
    speed_mps: 8.0
    in_sumo: false
  sumo:
    extra_args: []
    fcd_path: null
channel:
  model: cv2x
  max_age_ms: 500.0
  abstract:
    loss:
      kind: bernoulli
      p: 0.2
      p_good_to_bad: 0.05
      p_bad_to_good: 0.3
      loss_good: 0.0
      loss_bad: 1.0
      outage_from_step: 0
      outage_steps: 0
    delay:
      kind: uniform
      ms: 0.0
      low_ms: 10.0
      high_ms: 100.0
      mean_ms: 0.0
  cv2x:
    tx_power_dbm: 23.0
    antenna_gain_db: 3.0
    bandwidth_mhz: 10.0
    subchannels: 4
    rbs_per_subchannel: 10
    noise_figure_db: 9.0
    packet_bytes: 190
    interval_ms: 100.0
    pathloss_exponent: 2.15
    pathloss_a0_db: 47.86
    shadowing_std_db: 3.0
    shadowing_decorrelation_m: 25.0
    reselection_min: 5
    reselection_max: 15
    keep_probability: 0.8
    candidate_fraction: 0.2
    processing_ms: 2.0
    lane_width_m: 3.5
  impair:
    loss:
      kind: gilbert-elliott
      p: 0.0
      p_good_to_bad: 0.05
      p_bad_to_good: 0.3
      loss_good: 0.0
      loss_bad: 1.0
      outage_from_step: 0
      outage_steps: 0
    delay:
      kind: none
      ms: 0.0
      low_ms: 0.0
      high_ms: 0.0
      mean_ms: 0.0
algo:
  hidden: 128
  share_actor: true
  max_neighbours: 5
  own_speed: false
  extrapolate_held: true
  residual:
    base:
      name: lqr-cacc
      q_spacing: 1.0
      q_speed: 1.0
      q_accel: 0.0
      r_input: 0.03
      pred_accel_decay: 0.9
      max_age_ms: 300.0
      fallback:
        name: acc
        kp: 0.3
        kv: 0.8
      degraded: kalman
      kalman:
        jerk_std_mps3: 8.256
        maneuver_time_s: 12.82
        gap_std_m: 0.0447
        rel_speed_std_mps: 0.02718
    range_mps2: 0.3
  keys: 2
  gumbel_tau: 1.0
  init_alpha: 0.2
  target_entropy_scale: 1.0
  causal_temperature: 1.0
  causal_grid: 11
  causal_samples: 8
  causal_percentile: 60.0
  prior_every_updates: 10
  name: dct-marl
  gate_fixes: true
train:
  total_steps: 300000
  gamma: 0.95
  lr_actor: 0.0003
  lr_critic: 0.00025
  lr_prior: 0.001
  batch_size: 256
  buffer_size: 200000
  warmup_steps: 5000
  update_every_steps: 1
  updates_per_step: 1.0
  lr_final_fraction: 0.0
  polyak: 0.005
  grad_clip: 10.0
  shaping: dct
  reward_knee: 1.0
  crash_reward: -10000.0
  smooth_weight: 0.05
  blackout:
    fraction: 0.3
    onset_s:
    - 5.0
    - 50.0
    duration_s:
    - 2.0
    - 15.0
eval:
  profiles:
  - i80_0400_veh2139
  - i80_0400_veh2441
  - i80_0400_veh368
  - i80_0400_veh232
  - i80_0400_veh2337
  - i80_0400_veh348
  splits:
  - test
  seeds:
  - 0
  - 1
  - 2
  offset_steps: 0
  comfort_norm_mps2: 0.3
record:
  every_step: true
  checkpoint_every_steps: 50000
  scene: null
  scene_envs:
  - 0
