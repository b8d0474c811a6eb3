# Demo: DWOC behind a real NGSIM I-80 leader over a lossy, delayed V2V channel.
name: demo-dwoc
seed: 0
leader:
  source: ngsim
  profiles: [i80_0400_veh2139]
  window_steps: 600
sim:
  backend: numpy
channel:
  model: abstract
  max_age_ms: 500
  abstract:
    loss: {kind: gilbert-elliott, p_good_to_bad: 0.1, p_bad_to_good: 0.4, loss_good: 0.05, loss_bad: 0.9}
    delay: {kind: uniform, low_ms: 10, high_ms: 150}
algo:
  name: dwoc
eval:
  profiles: [i80_0400_veh2139, i80_0400_veh368]
  seeds: [0, 1]
