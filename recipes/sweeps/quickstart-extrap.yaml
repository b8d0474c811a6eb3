# recipes/quickstart-dct.yaml with the paper setting's best input switches (docs/concepts/methods.md, "Learning methods"): no
# absolute own speed (algo.own_speed false) and held V2V samples predicted over their age
# (algo.extrapolate_held). The quickstart-dct seeds beat PATH CACC c1 = 0 on S_i on every set, but the rear
# CAV's RMS jerk on the test split is 1.23x PATH's (issue 15's bar: 1.2x); in the paper setting the two
# switches brought the worst NGSIM jerk from 1.16x to 1.14x. Seeds 0-2 at 100k.
#   dct sweep recipes/sweeps/quickstart-extrap.yaml --jobs 3
name: qs-extrap
description: quickstart-dct without own speed, held samples extrapolated x seeds 0-2, 100k
base: ../quickstart-dct.yaml
axes:
  seed: [0, 1, 2]
set:  # pinned: recipes/quickstart-dct.yaml has held all three since the eighth session, CAPS at 0.05
  algo.own_speed: false
  algo.extrapolate_held: true
  train.smooth_weight: 0.02
