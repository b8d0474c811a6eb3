"""DEC-MARL (Wang et al. 2024): the DCT-MARL backbone with a fixed leader + predecessor topology, no gate, no prior."""

from __future__ import annotations

import torch

from dct.agents.dct_marl import DctMarl


class DecMarl(DctMarl):
    """Delay-augmented state; each follower uses whatever leader and predecessor samples it holds."""

    gate = "fixed"
    uses_prior = False

    def _build_nets(self) -> None:
        super()._build_nets()
        f = self.features
        self.fixed_partners = torch.as_tensor((f.candidates == 0) | (f.hop == -1))  # (A, K)

    def gate_inputs(self, own, nbr, mask):
        # usable = held and fresh enough (the mailbox keeps the last sample on loss: zero-order hold)
        return None, (mask & self.fixed_partners).float()
