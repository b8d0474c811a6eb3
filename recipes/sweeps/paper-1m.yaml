# The paper's training budget: the four learners of recipes/paper/ x seeds 0-2 at 1M steps, seed-major so
# that a stopped sweep has every method at the seeds it reached (the classical controllers need no
# training: recipes/sweeps/paper.yaml and recipes/paper/tuned/ evaluate them). About 9 idle core-hours here
# (DCT-MARL ~1 h a cell, D3PG ~35 min); each finished cell's policy ships as paper-1m-<method>-s<seed>.
#   dct sweep recipes/sweeps/paper-1m.yaml --jobs 2;  dct sweep --resume <sweep-id>
name: paper-1m
description: DCT-MARL, DEC-MARL, LEB-MARL, D3PG x seeds 0-2 at 1M steps in the paper's setting
base: ../paper/dct-marl.yaml
axes:
  seed: [0, 1, 2]
  algo: [dct-marl, dec-marl, leb-marl, d3pg]
