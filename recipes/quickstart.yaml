# DCT-MARL in minutes on 2 CPU cores: numpy twin, a lossy and delayed abstract channel, NGSIM + synthetic
# leaders. `dct train recipes/quickstart.yaml`, then `dct eval --run <id>` and `dct heatmap <eval id>`.
name: quickstart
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
train:
  total_steps: 100000
  gamma: 0.95  # 2 s horizon: at the paper's 0.99 the critic does not converge in this budget (docs/concepts/methods.md)
  warmup_steps: 4000
  batch_size: 256
  updates_per_step: 1.0
eval:
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337,
             i80_0400_veh348]
  splits: [test]  # and the 42 NGSIM leaders no recipe trains on (metrics.json: splits.test)
  seeds: [0]
record:
  every_step: true
  checkpoint_every_steps: 20000
