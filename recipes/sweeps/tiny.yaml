# A 2 x 2 grid of tiny classical cells (numpy backend, 100-step windows, one eval episode each), used by
# tests/test_sweep.py and tests/test_report.py:  dct sweep recipes/sweeps/tiny.yaml --jobs 2
name: tiny
description: 2 methods x 2 seeds of tiny classical cells (test grid)
base: ../paper/dwoc.yaml
axes:
  algo: [path-cacc, dwoc]
  seed: [0, 1]
set:
  sim.backend: numpy
  sim.envs: 1
  leader.window_steps: 100
  eval.profiles: [i80_0400_veh2139]
  eval.seeds: [0]
  # the abstract channel with Bernoulli loss and constant delay: the cells also land on the robustness grid
  channel.model: abstract
  channel.abstract.loss: {kind: bernoulli, p: 0.1}
  channel.abstract.delay: {kind: constant, ms: 100}
  channel.impair.loss.kind: none
