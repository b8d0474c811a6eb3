"""LEB-MARL (I2C, Ding et al. 2020): the MaSac backbone where the causal prior net alone gates communication."""

from __future__ import annotations

import numpy as np
import torch

from dct.agents.causal import CausalPrior
from dct.agents.masac import MaSac
from dct.agents.numpy_policy import PriorNp, sigmoid


class LebMarl(CausalPrior, MaSac):
    """Causal prior net b_i(o_i, j) trained as in DCT-MARL; i listens to j when b_i(o_i, j) > prior_threshold
    (at most `keys` partners, the most confident first). The state has no u_{t-1}, no age and no
    availability flag (registry flag with_delay=False), so a stale held sample looks as fresh as a new one."""

    def gate_inputs(self, own, nbr, mask):
        with torch.no_grad():
            score = torch.sigmoid(self.prior(own, nbr)).masked_fill(~mask, -1.0)
            m = min(self.cfg.keys, score.shape[-1])
            top = torch.zeros_like(score).scatter_(-1, score.topk(m, dim=-1).indices, 1.0)
            return None, top * (score > self.cfg.prior_threshold)

    def numpy_gate(self, compiled: bool = False):
        prior, keys, threshold = PriorNp(self.prior, compiled), self.cfg.keys, self.cfg.prior_threshold

        def gate(own, nbr, mask):
            score = np.where(mask, sigmoid(prior(own, nbr)), np.float32(-1.0))
            m = min(keys, score.shape[-1])
            # the m best: a stable sort keeps the lower index first among equal scores
            top = np.argsort(-score, axis=-1, kind="stable")[..., :m]
            picked = np.zeros(score.shape, dtype=bool)
            np.put_along_axis(picked, top, True, axis=-1)
            return None, (picked & (score > threshold)).astype(np.float32)

        return gate
