# The radar-equipped learners trained with blackouts in the mix (issue 31, item 4): the paper setting
# (C-V2X mode 4 + bursty Gilbert-Elliott loss, NGSIM leaders) on the numpy twin, with
# - radar on (platoon.radar): every car senses its predecessor's gap and speed, as ACC and the CACCs do;
# - 30 % of the training episodes losing every V2V packet for a window (onset 5-50 s, 2-15 s long);
# - DCT-MARL as the shipped paper-dct recipe (residual on tuned PATH CACC), its base degrading to the
#   Kalman estimate of the predecessor's acceleration from radar (Ploeg's degraded CACC) instead of ACC:
#   in a total blackout that base scores 0.126 on the test split where the ACC fallback scores 0.348.
# DEC-MARL learns from scratch (it has no residual form), radar and blackout mix as DCT-MARL.
# Seeds 0-2 at 300k, one training per core:
#   dct sweep recipes/sweeps/blackout-300k.yaml --jobs 2;  dct sweep --resume <sweep-id>
name: blackout-300k
description: radar-equipped DCT-MARL (residual on tuned PATH, Kalman-degraded) and DEC-MARL with a 30 % blackout
  training mix x seeds 0-2, 300k, paper setting on the numpy twin
base: ../blackout/paper-dct-blackout.yaml
algo_files:
  dct-marl-radar: ../blackout/paper-dct-blackout.yaml
axes:
  algo: [dct-marl-radar, dec-marl]  # outer axis: the DCT-MARL seeds run first
  seed: [0, 1, 2]
