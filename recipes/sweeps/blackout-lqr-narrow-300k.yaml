# recipes/sweeps/blackout-lqr-300k.yaml (radar-equipped residual DCT-MARL on LQR-CACC, Kalman-degraded, with
# the 30 % blackout training mix) with the residual's range cut from +-1.0 to +-0.3 m/s^2. At +-1.0 the
# learner makes its base worse, on the training profiles as on the test split, and more so down the platoon
# (docs/results/blackout): its corrections amplify along the string. The narrower range bounds what one
# CAV's correction can add to its successor's error. Seeds 0-2 at 300k, one training per core:
#   dct sweep recipes/sweeps/blackout-lqr-narrow-300k.yaml --jobs 2;  dct sweep --resume <sweep-id>
name: blackout-lqr-narrow-300k
description: blackout-lqr-300k with the residual's range cut to +-0.3 m/s^2 x seeds 0-2, 300k
base: ../blackout/lqr-dct-blackout.yaml
axes:
  seed: [0, 1, 2]
set:
  algo.residual.range_mps2: 0.3
