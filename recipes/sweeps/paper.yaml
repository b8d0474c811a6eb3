# The paper's evidence (Tables II and III, reward curves, traces, heatmap, decision time): every method
# of recipes/paper/ x seeds 0, 1, 2 in the paper's setting (SUMO, C-V2X mode 4, NGSIM I-80 leaders).
#   dct sweep recipes/sweeps/paper.yaml                      # local processes, --jobs = cores
#   dct sweep recipes/sweeps/paper.yaml --ray auto           # a Ray cluster (runs dir on shared storage)
#   dct sweep recipes/sweeps/paper.yaml --set train.total_steps=200000   # a smaller training budget
#   dct sweep --resume <sweep-id>;  dct report <sweep-id> --out docs/results/paper
# The recipes of recipes/paper/ are identical except `algo: {name: X}`, so the base plus the `algo` axis
# (a method name replaces the algo section whole) gives exactly those recipes (tests/test_sweep.py checks).
name: paper
description: every method of recipes/paper/ x seeds 0-2 in the paper's setting (SUMO, C-V2X, NGSIM I-80)
base: ../paper/dct-marl.yaml
axes:
  algo: [dct-marl, dec-marl, leb-marl, d3pg, dwoc, acc, path-cacc, ploeg-cacc]
  seed: [0, 1, 2]
