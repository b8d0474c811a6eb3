# The recommended shipped policy of each learning method: what `dct eval --policy METHOD` and
# `dct yardsticks --policy METHOD` run, and what `dct policies` marks.
# Each value is a policy family: the policies NAME-s0, NAME-s1, ... (all its seeds, so seed-level
# intervals come with it), or one policy's full name. Changing a recommendation is one line here.
dct-marl: paper-dct  # dct's residual DCT-MARL, 300k steps: the best learned policy of the paper yardsticks
dec-marl: paper-1m-dec-marl  # the paper's budget
d3pg: paper-1m-d3pg
leb-marl: paper-1m-leb-marl
