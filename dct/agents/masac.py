"""Multi-agent SAC with an attention critic: the backbone of DCT-MARL, DEC-MARL and LEB-MARL (Algorithm 1).

Reading order follows Algorithm 1: build the nets (lines 1-3), act (lines 5-7, in backbone.py: the gate
samples the topology A, the actor samples u_i from π(u | c_i, o_i)), store (line 8), then `update`
(lines 10-13): critic TD step, actor and entropy step, graph reasoning on its own schedule (the
methods with a prior net, causal.py), Polyak targets.

Interpretation choices where the paper is silent (docs/model-choices.md, Methods, collects them all):
- The actor loss evaluates Q_i with agent i's fresh action and the others' replayed actions (MADDPG
  style); the critic sees the true local state of every agent besides the observations (training only).
- The reward is compressed logarithmically above a knee before the TD target, and a collision costs a
  large compressed reward for the whole discounted future (shaping.py; train.shaping picks the variant).
"""

from __future__ import annotations

import copy

import numpy as np
import torch

from dct.agents.backbone import LearnerBackbone, adam
from dct.agents.nets import AttentionCritic, polyak


class MaSac(LearnerBackbone):
    """SAC agents (tanh-Gaussian actor, twin attention critics, one learned α per agent)."""

    # ------------------------------------------------------------------ Algorithm 1, lines 1-3
    def _build_nets(self) -> None:
        cfg, tr = self.cfg, self.train
        self.actor = self.make_actor(stochastic=True)
        self.critic = AttentionCritic(self.features.critic_dim, cfg.hidden, action_scale=self.u_max)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.build_prior()
        self.log_alpha = torch.full((self.n_agents,), float(np.log(cfg.init_alpha)), requires_grad=True)
        self.target_entropy = -cfg.target_entropy_scale * 1.0  # one action dimension per agent
        self.opt_actor = adam(self.actor.parameters(), tr.lr_actor)
        self.opt_critic = adam(self.critic.parameters(), tr.lr_critic)
        self.opt_alpha = adam([self.log_alpha], tr.lr_actor)

    def build_prior(self) -> None:
        """Methods with graph reasoning build their prior net here (between the critic and α)."""

    # ------------------------------------------------------------------ Algorithm 1, lines 10-13
    def update(self) -> dict[str, float]:
        """One gradient step of every net on its schedule; returns losses, α, prior accuracy, grad norms."""
        b = self.sample()
        for prefix in ("", "next_"):  # one prior-net pass per observation set serves every policy pass below
            self.with_gate_inputs(b, prefix)
        stats: dict[str, float] = {}
        gamma, not_done = self.train.gamma, self.bootstrap(b)

        # the actor's encodings of s and s' are shared by its sampled and deterministic passes (the CAPS term
        # reads both sets again); s' is encoded before the TD target only where the CAPS term reuses it
        if self.train.smooth_weight > 0:
            self.with_actor_code(b, "next_")

        # line 10: critic, TD loss (eq. 11) with the discounted soft target (eq. 12)
        with torch.no_grad():
            nxt = self.policy(b, explore=True, prefix="next_", entropy=False)
            q_next = self.critic_target(b["next_critic"], nxt.action).min(dim=0).values
            y = self.reward(b) + gamma * not_done * (q_next - self.log_alpha.exp() * nxt.log_prob)
        self.critic_step(b, y, stats)

        # line 11: actor (eq. 9-10) with agent i's fresh action, then the entropy coefficient
        self.critic.requires_grad_(False)
        self.with_actor_code(b)
        out = self.policy(b, explore=True)
        q_pi = self.critic(b["critic"], out.action, b["action"]).min(dim=0).values
        alpha = self.log_alpha.exp().detach()
        actor_loss = (alpha * out.log_prob - q_pi).mean() + self.actor_penalty(b, out, alpha)
        self.critic.requires_grad_(True)
        stats["actor"] = actor_loss.item()
        stats["grad_actor"] = self._step(self.opt_actor, actor_loss, self.actor.parameters())
        self.drop_actor_codes(b)  # the actor has changed: the graph step encodes afresh
        log_prob = out.log_prob.detach()
        alpha_loss = -(self.log_alpha * (log_prob + self.target_entropy)).mean()
        self._step(self.opt_alpha, alpha_loss, [self.log_alpha], clip=False)
        stats["alpha_loss"] = alpha_loss.item()
        stats["alpha"] = self.log_alpha.detach().exp().mean().item()
        stats["entropy"] = -log_prob.mean().item()

        # line 12: graph reasoning (the prior net on causal labels), for the methods that have it
        self.graph_step(b, stats)

        # line 13: Polyak targets
        polyak(self.critic_target, self.critic, self.train.polyak)
        self.updates += 1
        stats["selected_partners"] = float(b["selection"].float().sum(-1).mean())
        return stats

    def graph_step(self, b: dict[str, torch.Tensor], stats: dict[str, float]) -> None:
        """Algorithm 1 line 12; no-op without a prior net."""

    # ------------------------------------------------------------------ checkpoints
    def _optimizers(self) -> dict:
        return {**super()._optimizers(), "opt_alpha": self.opt_alpha}

    def _tensors_state(self) -> dict[str, torch.Tensor]:
        return {"log_alpha": self.log_alpha}
