"""DCT-MARL (paper sec. IV, Algorithm 1): the MaSac backbone with a multi-key gate biased by a causal prior net.

The backbone (masac.py) holds lines 1-13 of Algorithm 1; the prior net and its causal labels are in
causal.py. What is DCT-MARL's own: every key's logits get log b_i(o_i, j) added (detached), so the
gate prefers the partners the prior deems causally relevant.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from dct.agents.causal import CausalPrior, balanced_bce, causal_kl, causal_labels  # noqa: F401 - old import path
from dct.agents.masac import MaSac
from dct.agents.numpy_policy import PriorNp, logsigmoid
from dct.agents.shaping import shaped_reward  # noqa: F401 - old import path

LOG_HALF = float(np.log(0.5))


class DctMarl(CausalPrior, MaSac):
    """Delay-augmented state (eq. 17), learned multi-key gate (eq. 25-27) + causal prior (eq. 13, 22-24)."""

    def gate_inputs(self, own, nbr, mask):
        with torch.no_grad():
            bias = F.logsigmoid(self.prior(own, nbr))
            if self.gate_fixes:
                # the leader has no action, so no causal label ever trains its score: the neutral 0.5
                # (the balanced BCE's decision boundary) instead of whatever the net extrapolates
                bias = torch.where(self.candidates == 0, LOG_HALF, bias)
            return bias, None

    def numpy_gate(self, compiled: bool = False):
        prior, fixes, leader = PriorNp(self.prior, compiled), self.gate_fixes, self.candidates.numpy() == 0

        def gate(own, nbr, mask):
            bias = logsigmoid(prior(own, nbr))
            return (np.where(leader, np.float32(LOG_HALF), bias) if fixes else bias), None

        return gate
