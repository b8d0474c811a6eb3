"""Graph reasoning (Algorithm 1 line 12): a prior net b_i(o_i, j) trained on causal labels (eq. 13, 22-24).

Shared by DCT-MARL (the prior biases the learned gate) and LEB-MARL (the prior is the gate).
Interpretation choices where the paper is silent (docs/model-choices.md, Methods, collects them all):
- The prior net is trained only by its binary cross-entropy (eq. 13) and enters every key's logits as
  log b_i(o_i, j) (detached).
- Causal labels (eq. 22-24): Boltzmann distributions over a grid of u_i under the online critic,
  conditioned on samples u_j ~ π_j versus their mean (the marginal); the KL is averaged over the samples
  (the expected eq. 22, i.e. the mutual information of u_i and u_j). λ is measured in units of the
  batch's mean spread (std) of Q over the u_i grid, so it does not depend on the reward scale. The
  leader is not an agent and has no action: it gets no label, and its prior score is what the net
  infers for a candidate at its distance (a fixed label 1 taught the net "the farther ahead, the more
  important", which starved the predecessor). With DCT-MARL's `algo.gate_fixes` that untrained score is
  not used: the leader's prior term is the neutral log 0.5 (dct_marl.py).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from dct.agents.backbone import adam
from dct.agents.nets import PriorNet

CAUSAL_BATCH = 32  # samples of a prior-net step: the pairwise critic sweep costs S x G heads per pair


def causal_kl(q: torch.Tensor, temperature: float) -> torch.Tensor:
    """q (..., S, G): Q over a grid of u_i for S samples of u_j ~ π_j -> (...) the expected KL.

    P(u_i | u_j^s) = softmax(Q / λ) over the grid (eq. 23); the marginal P(u_i) is their mean over the
    samples of π_j (eq. 24); returns mean_s KL(P(u_i | u_j^s) || P(u_i)) (eq. 22).
    """
    log_cond = torch.log_softmax(q / temperature, dim=-1)
    log_marg = torch.logsumexp(log_cond, dim=-2, keepdim=True) - np.log(q.shape[-2])
    return (log_cond.exp() * (log_cond - log_marg)).sum(dim=-1).mean(dim=-1)


def causal_labels(kl: torch.Tensor, valid: torch.Tensor, percentile: float) -> torch.Tensor:
    """Label 1 where the KL is above the δ-percentile of the batch's valid pairs."""
    if not valid.any():
        return torch.zeros_like(valid)
    threshold = torch.quantile(kl[valid], percentile / 100.0)
    return (kl > threshold) & valid


def balanced_bce(logits: torch.Tensor, labels: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Eq. 13 with each class weighted to half of the loss (class-balanced batches)."""
    pos, neg = labels & valid, ~labels & valid
    weight = pos / pos.sum().clamp_min(1) + neg / neg.sum().clamp_min(1)
    per = F.binary_cross_entropy_with_logits(logits, labels.float(), reduction="none")
    return (weight * per).sum() / weight.sum().clamp_min(1e-8)


class CausalPrior:
    """Mixin over MaSac: builds the prior net and trains it every `prior_every_updates` updates."""

    def build_prior(self) -> None:
        self.prior = PriorNet(self.features.own_dim, self.features.nbr_dim, self.cfg.hidden)
        self.opt_prior = adam(self.prior.parameters(), self.train.lr_prior)

    def graph_step(self, b: dict[str, torch.Tensor], stats: dict[str, float]) -> None:
        if self.updates % self.cfg.prior_every_updates:
            return
        n = min(CAUSAL_BATCH, self.train.batch_size)
        sub = {k: v[:n] for k, v in b.items()}
        labels, valid = self.causal_targets(sub)
        logits = self.prior(sub["own"], sub["nbr"])
        prior_loss = balanced_bce(logits, labels, valid)
        stats["prior"] = prior_loss.item()
        stats["prior_accuracy"] = float(((logits > 0) == labels)[valid].float().mean()) if valid.any() else float("nan")
        stats["grad_prior"] = self._step(self.opt_prior, prior_loss, self.prior.parameters())

    @torch.no_grad()
    def causal_targets(self, b: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """Labels (B, A, K) for every agent and candidate, and which of them are real candidates."""
        cfg = self.cfg
        n, s = b["own"].shape[0], cfg.causal_samples
        base = self.policy(b, explore=True, entropy=False).action  # u_{-ij}: the others' current policies
        rep = {k: b[k].repeat(s, *([1] * (b[k].dim() - 1)))
               for k in ("own", "nbr", "mask", "gate_bias", "gate_selection") if k in b}
        samples = self.policy(rep, explore=True, entropy=False).action.reshape(s, n, self.n_agents)  # u_j ~ π_j
        grid = torch.linspace(self.u_min, self.u_max, cfg.causal_grid)
        q = self.critic.pairwise(b["critic"], base, samples, grid)  # (S, B, A_i, A_j, G)
        # λ in units of the batch's typical spread of Q over the u_i grid: labels independent of reward scale
        spread = q.std(dim=-1).mean().clamp_min(1e-6)
        kl = causal_kl(q.permute(1, 2, 3, 0, 4) / spread, cfg.causal_temperature)  # (B, A_i, A_j)
        cand = self.candidates  # (A, K) vehicle index; agent index = vehicle - 1
        kl_cand = kl[:, torch.arange(self.n_agents)[:, None], (cand - 1).clamp_min(0)]  # (B, A, K)
        valid = (cand >= 1).expand_as(kl_cand)  # the leader has no action: no label
        return causal_labels(kl_cand, valid, cfg.causal_percentile), valid

    def _modules(self) -> dict:
        return {**super()._modules(), "prior": self.prior}

    def _optimizers(self) -> dict:
        return {**super()._optimizers(), "opt_prior": self.opt_prior}
