# The recommended shipped policy of each learning method: what `dct eval --policy METHOD` and
# `dct yardsticks --policy METHOD` run, and what `dct policies` marks.
# Each value is a policy family: the policies NAME-s0, NAME-s1, ... (all its seeds, so seed-level
# intervals come with it), or one policy's full name. Changing a recommendation is one line here.
# dct-marl: dct's residual DCT-MARL with radar, trained with blackout episodes in the mix
# (recipes/blackout/paper-dct-blackout.yaml, 300k steps, 3 seeds). With the radio on it is 1 % above tuned
# PATH CACC's S_i on the test split (docs/results/yardsticks-paper); in a V2V blackout it holds 0.71x tuned
# ACC's (docs/results/blackout), where paper-dct (V2V-only network, ACC-fallback base) is at 1.75x.
dct-marl: blackout-dct
dec-marl: paper-1m-dec-marl  # the paper's budget
d3pg: paper-1m-d3pg
leb-marl: paper-1m-leb-marl
