name: classical
description: default and tuned PATH CACC x seeds 0-2 in the learners' setting (subset of recipes/sweeps/classical.yaml)
base: ../paper/dct-marl.yaml
algo_files:
  path-cacc-default: ../paper/path-cacc.yaml
  path-cacc-tuned: ../paper/tuned/path-cacc.yaml
axes:
  seed: [0, 1, 2]
  algo: [path-cacc-default, path-cacc-tuned]
