# The learner's best chance, at a budget this 2-core machine affords (issue 32): the residual DCT-MARL on
# lqr-cacc (recipes/sweeps/regimes.yaml's dct-marl-residual-lqr, its base the best deployable yardstick)
# trained in each of the four regimes where the radio weighs most (docs/results/regimes/: headway-0.3-delay-100-300
# 3.82, headway-0.3 2.23, headway-0.5-burst-2s 2.23, burst-2s 1.47), at 50k steps x seed 0 instead of the
# plan's 300k x seeds 0-2. A lower budget: the variant name says so in every run and table, and a one-seed
# row's interval is over the test leaders, not over seeds. Its cells report beside the regimes sweep's:
#   dct sweep recipes/sweeps/regimes-lqr-res-50k.yaml --jobs 1
#   dct report <regimes sweep-id> <this sweep-id> --out docs/results/regimes-sweep
name: lqrres-50k
description: residual DCT-MARL on lqr-cacc at 50k steps x seed 0 (a lower budget) in the four regimes where the radio
  weighs most, test split
base: ../regimes/burst-2s.yaml
regimes:
  headway-0.3-delay-100-300: ../regimes/headway-0.3-delay-100-300.yaml
  headway-0.3: ../regimes/headway-0.3.yaml
  headway-0.5-burst-2s: ../regimes/headway-0.5-burst-2s.yaml
  burst-2s: ../regimes/burst-2s.yaml
algo_files:
  # recipes/quickstart-dct.yaml's algo section with lqr-cacc at its default weights as the base
  dct-marl-res-lqr-50k: {name: dct-marl, gate_fixes: true, residual: {base: {name: lqr-cacc}, range_mps2: 1.0},
                              own_speed: false, extrapolate_held: true}
axes:
  seed: [0]
  regime: [headway-0.3-delay-100-300, headway-0.3, headway-0.5-burst-2s, burst-2s]
  algo: [dct-marl-res-lqr-50k]
set:
  train.total_steps: 50000
