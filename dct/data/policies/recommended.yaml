# The recommended shipped policy of each learning method: what `dct eval --policy METHOD` and
# `dct yardsticks --policy METHOD` run, and what `dct policies` marks.
# Each value is a policy family: the policies NAME-s0, NAME-s1, ... (all its seeds, so seed-level
# intervals come with it), or one policy's full name. Changing a recommendation is one line here.
# dct-marl: dct's residual DCT-MARL with radar on LQR-CACC in its kalman degraded mode, its correction
# bounded to +-0.3 m/s^2, trained with blackout episodes in the mix (recipes/sweeps/blackout-lqr-narrow-300k.yaml,
# 300k steps, 3 seeds). With the radio on its all-CAV S_i on the test split is 0.1159, below tuned PATH
# CACC's 0.1218 and 0.0004 above its base alone (docs/results/yardsticks-paper); in a total V2V blackout it
# holds 0.69x tuned ACC's on the test split and 0.80x on the emergency brake (docs/results/blackout).
dct-marl: blackout-lqr-narrow-dct
dec-marl: paper-1m-dec-marl  # the paper's budget
d3pg: paper-1m-d3pg
leb-marl: paper-1m-leb-marl
