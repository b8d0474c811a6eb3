# recipes/sweeps/quickstart-extrap.yaml with 2.5x the CAPS smoothness weight (train.smooth_weight 0.05, not
# 0.02). The input switches brought the quickstart's S_i below PATH CACC c1 = 0 on every set and the rear CAV's
# jerk under issue 15's bar, but CAV1's RMS jerk is 1.21x PATH's on the training profiles and the test split
# (bar: 1.2x). Seeds 0-2 at 100k.
#   dct sweep recipes/sweeps/quickstart-extrap-smooth.yaml --jobs 3
name: qs-extrap-smooth
description: quickstart-extrap with train.smooth_weight 0.05 x seeds 0-2, 100k
base: ../quickstart-dct.yaml
axes:
  seed: [0, 1, 2]
set:
  algo.own_speed: false
  algo.extrapolate_held: true
  train.smooth_weight: 0.05
