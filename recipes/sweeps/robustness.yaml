# Robustness grid of the report: every method evaluated on the abstract channel, Bernoulli packet loss
# 0-60 % x constant delay 0-300 ms. Learning methods train once per seed in the paper's setting (cv2x)
# and their policy is evaluated on all 16 channel conditions (eval_axes share one training run).
# Reuse the paper sweep's trainings instead of training again:
#   dct sweep recipes/sweeps/robustness.yaml --trained-from <paper-sweep-id>   (or --trained-from policies)
#   dct report <paper-sweep-id> <robustness-sweep-id> --out docs/results/paper
# Its classical controllers run with their default gains; robustness-tuned.yaml adds the tuned ones.
name: robust
description: every method on the abstract channel, loss 0-60 % x delay 0-300 ms (CAV5's S_i, collisions)
role: robustness
base: ../paper/dct-marl.yaml
axes:
  algo: [dct-marl, dec-marl, leb-marl, d3pg, dwoc, acc, path-cacc, ploeg-cacc]
  seed: [0]
eval_axes:
  channel.abstract.loss.p: [0.0, 0.2, 0.4, 0.6]
  channel.abstract.delay.ms: [0, 100, 200, 300]
eval_overrides:
  channel.model: abstract
  channel.abstract.loss.kind: bernoulli
  channel.abstract.delay.kind: constant
  # the paper recipes layer Gilbert-Elliott loss on top of cv2x: the grid's loss is the only loss
  channel.impair.loss.kind: none
  channel.impair.delay.kind: none
  # the grid asks how each policy degrades with the channel, on the paper's eval set; the test split's 126
  # leaders would make its 128 evaluations 8x dearer (the headline tables already judge every policy on them)
  eval.splits: []
  # the numpy twin matches SUMO to round-off (docs/model-choices.md) and the abstract channel ignores
  # geometry and background traffic, so the 128 evaluations run on the fast backend
  sim.backend: numpy
