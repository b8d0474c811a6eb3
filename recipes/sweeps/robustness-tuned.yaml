# The loss x delay grid of robustness.yaml for the classical controllers with the gains `dct tune` found
# (recipes/paper/tuned/), so the report's robustness section has tuned and default rows, as every table.
# Same channel conditions and evaluation set; nothing trains.
#   dct sweep recipes/sweeps/robustness-tuned.yaml --jobs 1
#   dct report <paper-sweep-id> <robustness-sweep-id> <this-sweep-id> --out docs/results/...
name: robust-tuned
description: tuned ACC, PATH CACC, Ploeg CACC, DWOC on the abstract channel, loss 0-60 % x delay 0-300 ms
role: robustness
base: ../paper/dct-marl.yaml
algo_files:
  acc-tuned: ../paper/tuned/acc.yaml
  path-cacc-tuned: ../paper/tuned/path-cacc.yaml
  ploeg-cacc-tuned: ../paper/tuned/ploeg-cacc.yaml
  dwoc-tuned: ../paper/tuned/dwoc.yaml
axes:
  algo: [acc-tuned, path-cacc-tuned, ploeg-cacc-tuned, dwoc-tuned]
  seed: [0]
eval_axes:
  channel.abstract.loss.p: [0.0, 0.2, 0.4, 0.6]
  channel.abstract.delay.ms: [0, 100, 200, 300]
eval_overrides:  # as robustness.yaml's (see there why)
  channel.model: abstract
  channel.abstract.loss.kind: bernoulli
  channel.abstract.delay.kind: constant
  channel.impair.loss.kind: none
  channel.impair.delay.kind: none
  eval.splits: []
  sim.backend: numpy
