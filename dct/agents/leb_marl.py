"""LEB-MARL (I2C, Ding et al. 2020): the MaSac backbone where the causal prior net alone gates communication."""

from __future__ import annotations

import torch

from dct.agents.causal import CausalPrior
from dct.agents.masac import MaSac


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
