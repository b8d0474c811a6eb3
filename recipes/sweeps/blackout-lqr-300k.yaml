# Radar-equipped residual DCT-MARL on LQR-CACC (default weights, Kalman-degraded) with the 30 % blackout
# training mix (recipes/blackout/lqr-dct-blackout.yaml): recipes/sweeps/blackout-300k.yaml's DCT-MARL
# line with the best deployable yardstick as the residual's base instead of tuned PATH CACC.
# Seeds 0-2 at 300k, one training per core:
#   dct sweep recipes/sweeps/blackout-lqr-300k.yaml --jobs 2;  dct sweep --resume <sweep-id>
name: blackout-lqr-300k
description: radar-equipped DCT-MARL (residual on LQR-CACC, Kalman-degraded) with a 30 % blackout training mix
  x seeds 0-2, 300k, paper setting on the numpy twin
base: ../blackout/lqr-dct-blackout.yaml
axes:
  seed: [0, 1, 2]
