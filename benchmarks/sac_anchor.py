"""A CleanRL-style single-agent SAC (MLP actor, twin MLP critics, auto α): the yardstick of bench_update."""

from __future__ import annotations

import copy
import math

import torch
import torch.nn.functional as F
from torch import nn


class _Actor(nn.Module):
    def __init__(self, obs_dim: int, hidden: int):
        super().__init__()
        self.fc1, self.fc2 = nn.Linear(obs_dim, hidden), nn.Linear(hidden, hidden)
        self.mean, self.log_std = nn.Linear(hidden, 1), nn.Linear(hidden, 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = F.relu(self.fc2(F.relu(self.fc1(x))))
        log_std = torch.tanh(self.log_std(h))
        log_std = -5.0 + 0.5 * 7.0 * (log_std + 1)
        std = log_std.exp()
        eps = torch.randn_like(std)
        z = self.mean(h) + std * eps
        u = torch.tanh(z)
        log_prob = -0.5 * eps**2 - log_std - 0.5 * math.log(2 * math.pi) - torch.log(1 - u.pow(2) + 1e-6)
        return u, log_prob.sum(-1, keepdim=True)


def _q_net(obs_dim: int, hidden: int) -> nn.Module:
    return nn.Sequential(nn.Linear(obs_dim + 1, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                         nn.Linear(hidden, 1))


class SacAnchor:
    """One update = critic TD step, actor step, α step, Polyak targets (CleanRL's sac_continuous_action)."""

    def __init__(self, obs_dim: int, hidden: int, batch: int, gamma: float = 0.95, tau: float = 0.005):
        g = torch.Generator().manual_seed(0)
        self.actor = _Actor(obs_dim, hidden)
        self.q1, self.q2 = _q_net(obs_dim, hidden), _q_net(obs_dim, hidden)
        self.q1_t, self.q2_t = copy.deepcopy(self.q1), copy.deepcopy(self.q2)
        self.log_alpha = torch.zeros(1, requires_grad=True)
        self.opt_q = torch.optim.Adam([*self.q1.parameters(), *self.q2.parameters()], lr=2.5e-4)
        self.opt_pi = torch.optim.Adam(self.actor.parameters(), lr=3e-4)
        self.opt_a = torch.optim.Adam([self.log_alpha], lr=3e-4)
        self.gamma, self.tau = gamma, tau
        self.batch = {"obs": torch.randn(batch, obs_dim, generator=g), "next": torch.randn(batch, obs_dim, generator=g),
                      "act": torch.rand(batch, 1, generator=g) * 2 - 1, "rew": -torch.rand(batch, 1, generator=g),
                      "done": torch.zeros(batch, 1)}

    def update(self) -> float:
        b, alpha = self.batch, self.log_alpha.exp().detach()
        with torch.no_grad():
            u_next, logp_next = self.actor(b["next"])
            x_next = torch.cat([b["next"], u_next], 1)
            q_next = torch.min(self.q1_t(x_next), self.q2_t(x_next)) - alpha * logp_next
            y = b["rew"] + (1 - b["done"]) * self.gamma * q_next
        x = torch.cat([b["obs"], b["act"]], 1)
        q_loss = F.mse_loss(self.q1(x), y) + F.mse_loss(self.q2(x), y)
        self.opt_q.zero_grad()
        q_loss.backward()
        self.opt_q.step()
        u, logp = self.actor(b["obs"])
        x_pi = torch.cat([b["obs"], u], 1)
        pi_loss = (alpha * logp - torch.min(self.q1(x_pi), self.q2(x_pi))).mean()
        self.opt_pi.zero_grad()
        pi_loss.backward()
        self.opt_pi.step()
        a_loss = (-self.log_alpha.exp() * (logp.detach() - 1.0)).mean()
        self.opt_a.zero_grad()
        a_loss.backward()
        self.opt_a.step()
        with torch.no_grad():
            for net, tgt in ((self.q1, self.q1_t), (self.q2, self.q2_t)):
                for p, t in zip(net.parameters(), tgt.parameters(), strict=True):
                    t.lerp_(p, self.tau)
        return float(q_loss.detach())
