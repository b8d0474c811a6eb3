# The four learners of recipes/paper/ x seeds 0-2 at 300k training steps, seed-major so that a stopped
# sweep has every method at the seeds it reached. 300k is the budget the learning targets are stated at
# (seed spread at 300k); the paper's 1M is recipes/sweeps/paper.yaml (about 12 core-hours on 2 CPU cores).
#   dct sweep recipes/sweeps/paper-300k.yaml --jobs 2;  dct sweep --resume <sweep-id>
name: paper-300k
description: DCT-MARL, DEC-MARL, LEB-MARL, D3PG x seeds 0-2 at 300k steps in the paper's setting
base: ../paper/dct-marl.yaml
axes:
  seed: [0, 1, 2]
  algo: [dct-marl, dec-marl, leb-marl, d3pg]
set:
  train.total_steps: 300000
