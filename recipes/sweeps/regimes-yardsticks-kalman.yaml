# The yardsticks' graceful degraded mode in every regime (issues 31 and 32): lqr-cacc at its default weights
# with `degraded: kalman` (recipes/paper/tuned/lqr-cacc-kalman.yaml: without a fresh V2V sample it keeps its
# own gain on the radar Kalman estimate of the predecessor's acceleration, instead of handing over to ACC),
# judged on the same test leaders and seeds as recipes/sweeps/regimes.yaml. Its rows report beside that
# sweep's: a learner beats "the yardsticks" in a regime only if it beats every lqr-cacc and dmpc-cacc row
# there, this one included. Evaluation only:
#   dct sweep recipes/sweeps/regimes-yardsticks-kalman.yaml --jobs 1
name: yard-kalman
description: lqr-cacc in its kalman degraded mode (default weights) on every regime, test split
base: ../regimes/burst-2s.yaml
regimes:
  headway-0.5: ../regimes/headway-0.5.yaml
  headway-0.3: ../regimes/headway-0.3.yaml
  platoon-10: ../regimes/platoon-10.yaml
  platoon-20: ../regimes/platoon-20.yaml
  lag-0.2-0.8: ../regimes/lag-0.2-0.8.yaml
  cv2x-150: ../regimes/cv2x-150.yaml
  cv2x-300: ../regimes/cv2x-300.yaml
  burst-2s: ../regimes/burst-2s.yaml
  delay-100-300: ../regimes/delay-100-300.yaml
  headway-0.5-burst-2s: ../regimes/headway-0.5-burst-2s.yaml
  headway-0.3-delay-100-300: ../regimes/headway-0.3-delay-100-300.yaml
  headway-0.3-cv2x-300: ../regimes/headway-0.3-cv2x-300.yaml
algo_files:
  lqr-cacc-kalman: ../paper/tuned/lqr-cacc-kalman.yaml
axes:
  seed: [0, 1, 2]
  regime: [headway-0.3-delay-100-300, headway-0.3, headway-0.5-burst-2s, burst-2s, headway-0.3-cv2x-300, headway-0.5,
           cv2x-150, cv2x-300, delay-100-300, lag-0.2-0.8, platoon-10, platoon-20]
  algo: [lqr-cacc-kalman]
