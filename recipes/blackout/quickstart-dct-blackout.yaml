# recipes/quickstart-dct.yaml trained with a blackout mix (issue 31, 2c): 30 % of the training episodes lose
# every V2V packet for a window (onset 5-50 s, 2-15 s long), so the learner meets held samples that age out and
# learns what its age / availability inputs mean. Radar is on: the predecessor's gap and speed stay sensed.
name: quickstart-dct-blackout
seed: 0
platoon:
  radar: true   # agents also sense the predecessor's gap and speed locally, as the classical controllers do
leader:
  source: mixed
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337,
             i80_0400_veh348]
  window_steps: 600
  random_offset: true
  synthetic: {count: 8, duration_s: 70.0}
sim:
  backend: numpy
  envs: 8
channel:
  model: abstract
  max_age_ms: 500
  abstract:
    loss: {kind: gilbert-elliott, p_good_to_bad: 0.05, p_bad_to_good: 0.3, loss_good: 0.0, loss_bad: 1.0}
    delay: {kind: uniform, low_ms: 10, high_ms: 150}
algo:
  name: dct-marl
  gate_fixes: true
  residual: {base: {name: path-cacc, c1: 0.0, degraded: acc}, range_mps2: 1.0}
  own_speed: false        # inputs relative to the vehicle: nothing the policy sees grows with cruising speed
  extrapolate_held: true  # a sample tau old is predicted over tau, not used as if fresh
train:
  total_steps: 100000
  gamma: 0.95  # 2 s horizon: at the paper's 0.99 the critic does not converge in this budget (docs/concepts/methods.md)
  warmup_steps: 4000
  batch_size: 256
  updates_per_step: 1.0
  shaping: dct
  smooth_weight: 0.05  # CAPS; at 0.02 CAV1's RMS jerk was 1.21x PATH CACC's (issue 15's bar: 1.2x)
  blackout: {fraction: 0.3, onset_s: [5.0, 50.0], duration_s: [2.0, 15.0]}
eval:
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337,
             i80_0400_veh348]
  splits: [test]  # and the 42 NGSIM leaders no recipe trains on (metrics.json: splits.test)
  seeds: [0]
record:
  every_step: true
  checkpoint_every_steps: 20000
