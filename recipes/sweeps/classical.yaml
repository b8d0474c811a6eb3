# The classical controllers beside the learners, in exactly the learners' setting: the base is the
# learners' recipe (recipes/paper/dct-marl.yaml: SUMO, C-V2X + Gilbert-Elliott loss, the 18 training-profile
# episodes and the 42-leader test split), and only the algo section changes. Each controller twice: its
# default gains (recipes/paper/<m>.yaml) and the gains `dct tune` found (recipes/paper/tuned/<m>.yaml);
# an `algo_files` entry takes just the algo section of that file, so the tables say "default" and "tuned".
# Root seeds 0-2 are the learners' seeds: every cell drives the same channel and traffic draws as the
# learner of that seed (classical controllers have no training; the seed only seeds the evaluation).
#   dct sweep recipes/sweeps/classical.yaml --jobs 2
#   dct report <paper-300k-sweep-id> <classical-sweep-id> --out docs/results/fair
name: classical
description: default and tuned ACC, PATH CACC, Ploeg CACC, DWOC x seeds 0-2 in the learners' setting
base: ../paper/dct-marl.yaml
algo_files:
  acc-default: ../paper/acc.yaml
  acc-tuned: ../paper/tuned/acc.yaml
  path-cacc-default: ../paper/path-cacc.yaml
  path-cacc-tuned: ../paper/tuned/path-cacc.yaml
  ploeg-cacc-default: ../paper/ploeg-cacc.yaml
  ploeg-cacc-tuned: ../paper/tuned/ploeg-cacc.yaml
  dwoc-default: ../paper/dwoc.yaml
  dwoc-tuned: ../paper/tuned/dwoc.yaml
axes:
  seed: [0, 1, 2]
  algo: [acc-default, acc-tuned, path-cacc-default, path-cacc-tuned, ploeg-cacc-default, ploeg-cacc-tuned,
         dwoc-default, dwoc-tuned]
