# recipes/quickstart-dct.yaml with 2.5x the CAPS smoothness weight (train.smooth_weight 0.05 instead of 0.02,
# which was set once and never tuned). The 0.02 quickstart beats PATH CACC c1 = 0 on S_i on every set, but
# its rear CAV's RMS jerk on the test split is 1.23x PATH's (issue 15's bar: 1.2x). Seeds 0-2 at 100k.
#   dct sweep recipes/sweeps/quickstart-smooth.yaml --jobs 3
name: qs-smooth
description: quickstart-dct with train.smooth_weight 0.05 x seeds 0-2, 100k
base: ../quickstart-dct.yaml
axes:
  seed: [0, 1, 2]
set:  # the input switches pinned off: recipes/quickstart-dct.yaml has them on since the eighth session
  train.smooth_weight: 0.05
  algo.own_speed: true
  algo.extrapolate_held: false
