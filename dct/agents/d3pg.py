"""D3PG (Wang et al. 2024): independent DDPG learners, a deterministic acceleration head and a discrete topology head.

No entropy coefficient exists here (nothing α is built, stepped or checkpointed). The update reads as
the DDPG box: critic TD step on the target actor's action, deterministic policy gradient, Polyak targets.
"""

from __future__ import annotations

import copy

import numpy as np
import torch

from dct.agents.backbone import LearnerBackbone, adam
from dct.agents.nets import IndependentCritic, polyak
from dct.platoon.features import TRUE_STATE_DIM


class LocalCritic(IndependentCritic):
    """Q_i(o_i, u_i) on the agent's own observation: the critic features minus the true local state."""

    def forward(self, obs, u_self, u_others=None):
        return super().forward(obs[..., :-TRUE_STATE_DIM], u_self)


class D3pg(LearnerBackbone):
    """DDPG per agent (twin clipped critics, target actor, Gaussian exploration noise).

    The topology head is the backbone's learned gate without a prior: straight-through Gumbel picks among
    the available candidates, trained by the deterministic policy gradient through the chosen messages.
    The state keeps the delay features, as the paper aligned it with DCT-MARL's.
    """

    def _build_nets(self) -> None:
        tr = self.train
        self.actor = self.make_actor(stochastic=False)
        self.critic = LocalCritic(self.features.critic_dim - TRUE_STATE_DIM, self.cfg.hidden, action_scale=self.u_max)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.opt_actor = adam(self.actor.parameters(), tr.lr_actor)
        self.opt_critic = adam(self.critic.parameters(), tr.lr_critic)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)

    def explore_noise(self, action: np.ndarray, explore: bool) -> np.ndarray:
        if not explore:
            return action
        noise = torch.randn(action.shape, generator=self.generator, dtype=torch.float64).numpy()
        return np.clip(action + self.cfg.exploration_std * noise, self.u_min, self.u_max)

    def update(self) -> dict[str, float]:
        """One critic step, one actor step, Polyak targets; returns losses, grad norms, partners."""
        b = self.sample()
        stats: dict[str, float] = {}

        # critic: TD loss on the target actor's (noise-free) next action, twin clipped
        with torch.no_grad():
            nxt = self.actor_target(
                b["next_own"], b["next_nbr"], b["next_mask"], self.hop_weight, explore=False, tau=self.gumbel_tau
            ).action
            q_next = self.critic_target(b["next_critic"], nxt).min(dim=0).values
            y = self.reward(b) + self.train.gamma * self.bootstrap(b) * q_next
        self.critic_step(b, y, stats)

        # actor: deterministic policy gradient through the gate's chosen messages
        self.critic.requires_grad_(False)
        out = self.policy(b, explore=True)
        actor_loss = -self.critic(b["critic"], out.action).min(dim=0).values.mean() + self.actor_penalty(b, out, None)
        self.critic.requires_grad_(True)
        stats["actor"] = actor_loss.item()
        stats["grad_actor"] = self._step(self.opt_actor, actor_loss, self.actor.parameters())

        polyak(self.critic_target, self.critic, self.train.polyak)
        polyak(self.actor_target, self.actor, self.train.polyak)
        self.updates += 1
        stats["selected_partners"] = float(b["selection"].float().sum(-1).mean())
        return stats

    def _modules(self) -> dict:
        return {**super()._modules(), "actor_target": self.actor_target}
