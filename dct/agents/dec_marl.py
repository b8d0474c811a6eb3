"""DEC-MARL (Wang et al. 2024): the MaSac backbone with a fixed leader + predecessor topology, no gate, no prior."""

from __future__ import annotations

import numpy as np
import torch

from dct.agents.masac import MaSac


class DecMarl(MaSac):
    """Delay-augmented state; each follower uses whatever leader and predecessor samples it holds."""

    def _build_nets(self) -> None:
        super()._build_nets()
        f = self.features
        self.fixed_partners = torch.as_tensor((f.candidates == 0) | (f.hop == -1))  # (A, K)

    def gate_inputs(self, own, nbr, mask):
        # usable = held and fresh enough (the mailbox keeps the last sample on loss: zero-order hold)
        return None, (mask & self.fixed_partners).float()

    def numpy_gate(self, compiled: bool = False):  # no net: nothing to compile
        fixed = self.fixed_partners.numpy().copy()
        return lambda own, nbr, mask: (None, (mask & fixed).astype(np.float32))
