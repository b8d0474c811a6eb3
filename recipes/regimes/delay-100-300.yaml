# Large delay: every packet is delayed uniformly 100-300 ms (the quickstart's 10-150 ms), with the
# quickstart's bursty loss kept. channel.max_age_ms 500 keeps such samples usable; PATH CACC's own max_age_ms
# (353 ms) drops the oldest and falls back to ACC.
# Radio weight: 0.995 = S 0.1235 / 0.1240 (perfect channel), all-CAV mean S_i, 42 test-split episodes, with this file's path-cacc gains (`dct regimes weigh`; docs/results/regimes/)
name: regime-delay-100-300
seed: 0
platoon: {radar: true}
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
