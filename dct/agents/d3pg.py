"""D3PG (Wang et al. 2024): independent DDPG learners, a deterministic acceleration head and a discrete topology head."""

from __future__ import annotations

import copy

import numpy as np
import torch

from dct.agents.dct_marl import DctMarl
from dct.agents.features import TRUE_STATE_DIM
from dct.agents.nets import IndependentCritic, polyak


class LocalCritic(IndependentCritic):
    """Q_i(o_i, u_i) on the agent's own observation: the critic features minus the true local state."""

    def forward(self, obs, u_self, u_others=None):
        return super().forward(obs[..., :-TRUE_STATE_DIM], u_self)


class D3pg(DctMarl):
    """DDPG per agent (twin clipped critics of the shared backbone, target actor, Gaussian exploration noise).

    The topology head is the backbone's gate without a prior: straight-through Gumbel picks among the
    available candidates, trained by the deterministic policy gradient through the chosen messages.
    The state keeps the delay features, as the paper aligned it with DCT-MARL's.
    """

    uses_prior = False
    stochastic = False

    def _build_nets(self) -> None:
        super()._build_nets()
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)

    def _make_critic(self):
        return LocalCritic(self.features.critic_dim - TRUE_STATE_DIM, self.cfg.hidden, action_scale=self.u_max)

    def gate_inputs(self, own, nbr, mask):
        return None, None

    def explore_noise(self, action: np.ndarray, explore: bool) -> np.ndarray:
        if not explore:
            return action
        noise = torch.randn(action.shape, generator=self.generator, dtype=torch.float64).numpy()
        return np.clip(action + self.cfg.exploration_std * noise, self.u_min, self.u_max)

    def critic_loss(self, b):
        with torch.no_grad():
            nxt = self._target_policy(b)
            q_next = self.critic_target(b["next_critic"], nxt).min(dim=0).values
            y = self.reward(b) + self.train.gamma * (1.0 - b["done"]).unsqueeze(-1) * q_next
        q = self.critic(b["critic"], b["action"])
        return ((q - y) ** 2).mean(dim=(1, 2)).sum()

    def _target_policy(self, b) -> torch.Tensor:
        out = self.actor_target(
            b["next_own"], b["next_nbr"], b["next_mask"], self.hop_weight, explore=False, tau=self.cfg.gumbel_tau
        )
        return out.action

    def actor_loss(self, b):
        out = self.policy(b, explore=True)
        return -self.critic(b["critic"], out.action).min(dim=0).values.mean(), None

    def update_targets(self) -> None:
        super().update_targets()
        polyak(self.actor_target, self.actor, self.train.polyak)

    def _modules(self) -> dict:
        return {**super()._modules(), "actor_target": self.actor_target}
