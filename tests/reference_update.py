"""The MaSac + causal-prior update as it was before the performance work (main a87c4d7), kept readable as the
reference that tests/test_update_equivalence.py holds the optimised update to."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from dct.agents.causal import CAUSAL_BATCH, balanced_bce, causal_kl, causal_labels
from dct.agents.nets import polyak, small_softmax


def prior_logits(prior, own, nbr):
    return prior.fc_out(F.relu(prior.fc_own(own).unsqueeze(-2) + prior.fc_nbr(nbr))).squeeze(-1)


def _gate_inputs(learner, own, nbr, mask):
    if learner.prior is None:
        return learner.gate_inputs(own, nbr, mask)
    with torch.no_grad():
        return F.logsigmoid(prior_logits(learner.prior, own, nbr)), None  # DCT-MARL's gate bias


def policy(learner, obs, prefix=""):
    own, nbr, mask = obs[prefix + "own"], obs[prefix + "nbr"], obs[prefix + "mask"]
    bias, selection = _gate_inputs(learner, own, nbr, mask)
    return learner.actor(own, nbr, mask, learner.hop_weight, explore=True, tau=learner.gumbel_tau,
                         generator=learner.generator, gate_bias=bias, selection=selection)


def _grad_norm(params):
    norms = [p.grad.norm() for p in params if p.grad is not None]
    return float(torch.linalg.vector_norm(torch.stack(norms))) if norms else 0.0


def _step(learner, opt, loss, params, clip=True):
    params = list(params)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    norm = _grad_norm(params)
    if clip:
        torch.nn.utils.clip_grad_norm_(params, learner.train.grad_clip)
    opt.step()
    return norm


@torch.no_grad()
def pairwise(critic, obs, u_base, u_samples, grid, t=0):
    c = critic.action_scale
    u_base, u_samples, grid = u_base / c, u_samples / c, grid / c
    pre = critic.enc(obs.unsqueeze(0), t)[0]
    s = F.relu(pre)
    w_a = critic.enc_act[t]
    e_base = F.relu(pre + u_base.unsqueeze(-1) * w_a)
    e_samp = F.relu(pre.unsqueeze(0) + u_samples.unsqueeze(-1) * w_a)
    e_grid = F.relu(pre.unsqueeze(-2) + grid[:, None] * w_a)
    a = obs.shape[1]
    q = critic._split(critic.query(s.unsqueeze(0), t)[0])
    k_b = critic._split(critic.key(e_base.unsqueeze(0), t)[0])
    v_b = critic._split(F.leaky_relu(critic.value(e_base.unsqueeze(0), t)[0]))
    k_s = critic._split(critic.key(e_samp.unsqueeze(0), t)[0])
    v_s = critic._split(F.leaky_relu(critic.value(e_samp.unsqueeze(0), t)[0]))
    scale = math.sqrt(q.shape[-1])
    l_base = torch.einsum("bihd,bkhd->bhik", q, k_b) / scale
    l_samp = torch.einsum("bihd,sbjhd->sbhij", q, k_s) / scale
    eye = torch.eye(a, dtype=torch.bool)
    logits = torch.where(eye, l_samp.unsqueeze(-1), l_base.unsqueeze(0).unsqueeze(-2))
    logits = logits.masked_fill(eye[:, None, :], float("-inf"))
    weights = small_softmax(logits)
    values = torch.where(eye[:, :, None, None], v_s.unsqueeze(2), v_b.unsqueeze(0).unsqueeze(2))
    att = torch.einsum("sbhijk,sbjkhd->sbijhd", weights, values).flatten(-2)
    from_x = critic.head_x(att.unsqueeze(0), t)[0]
    from_e = critic.head_e(e_grid.unsqueeze(0), t)[0]
    w_out, b_out = critic.out.weight[t][:, 0], critic.out.bias[t][0]
    qs = [F.relu(from_x + from_e[:, :, k].unsqueeze(-2)) @ w_out + b_out for k in range(grid.shape[0])]
    return torch.stack(qs, dim=-1)


@torch.no_grad()
def causal_targets(learner, b):
    cfg = learner.cfg
    n, s = b["own"].shape[0], cfg.causal_samples
    base = policy(learner, b).action
    rep = {k: b[k].repeat(s, *([1] * (b[k].dim() - 1))) for k in ("own", "nbr", "mask")}
    samples = policy(learner, rep).action.reshape(s, n, learner.n_agents)
    grid = torch.linspace(learner.u_min, learner.u_max, cfg.causal_grid)
    q = pairwise(learner.critic, b["critic"], base, samples, grid)
    spread = q.std(dim=-1).mean().clamp_min(1e-6)
    kl = causal_kl(q.permute(1, 2, 3, 0, 4) / spread, cfg.causal_temperature)
    cand = learner.candidates
    kl_cand = kl[:, torch.arange(learner.n_agents)[:, None], (cand - 1).clamp_min(0)]
    valid = (cand >= 1).expand_as(kl_cand)
    return causal_labels(kl_cand, valid, cfg.causal_percentile), valid


def graph_step(learner, b, stats):
    if learner.prior is None or learner.updates % learner.cfg.prior_every_updates:
        return
    n = min(CAUSAL_BATCH, learner.train.batch_size)
    sub = {k: v[:n] for k, v in b.items()}
    labels, valid = causal_targets(learner, sub)
    logits = prior_logits(learner.prior, sub["own"], sub["nbr"])
    prior_loss = balanced_bce(logits, labels, valid)
    stats["prior"] = prior_loss.item()
    stats["prior_accuracy"] = float(((logits > 0) == labels)[valid].float().mean()) if valid.any() else float("nan")
    stats["grad_prior"] = _step(learner, learner.opt_prior, prior_loss, learner.prior.parameters())


def update(learner) -> dict[str, float]:
    """MaSac.update of main a87c4d7 on `learner`'s nets, optimisers and RNGs."""
    self = learner
    b = self.sample()
    stats: dict[str, float] = {}
    gamma, not_done = self.train.gamma, (1.0 - b["done"]).unsqueeze(-1)
    with torch.no_grad():
        nxt = policy(self, b, prefix="next_")
        q_next = self.critic_target(b["next_critic"], nxt.action).min(dim=0).values
        y = self.reward(b) + gamma * not_done * (q_next - self.log_alpha.exp() * nxt.log_prob)
    q = self.critic(b["critic"], b["action"])
    critic_loss = ((q - y) ** 2).mean(dim=(1, 2)).sum()
    stats["critic"] = critic_loss.item()
    stats["grad_critic"] = _step(self, self.opt_critic, critic_loss, self.critic.parameters())
    self.critic.requires_grad_(False)
    out = policy(self, b)
    q_pi = self.critic(b["critic"], out.action, b["action"]).min(dim=0).values
    actor_loss = (self.log_alpha.exp().detach() * out.log_prob - q_pi).mean()
    self.critic.requires_grad_(True)
    stats["actor"] = actor_loss.item()
    stats["grad_actor"] = _step(self, self.opt_actor, actor_loss, self.actor.parameters())
    log_prob = out.log_prob.detach()
    alpha_loss = -(self.log_alpha * (log_prob + self.target_entropy)).mean()
    _step(self, self.opt_alpha, alpha_loss, [self.log_alpha], clip=False)
    stats["alpha_loss"] = alpha_loss.item()
    stats["alpha"] = self.log_alpha.detach().exp().mean().item()
    stats["entropy"] = -log_prob.mean().item()
    graph_step(self, b, stats)
    polyak(self.critic_target, self.critic, self.train.polyak)
    self.updates += 1
    stats["selected_partners"] = float(b["selection"].float().sum(-1).mean())
    return stats
