"""DCT-MARL (paper sec. IV, Algorithm 1): SAC agents with a multi-key gate, a causal prior net and an attention critic.

Reading order follows Algorithm 1: build the nets (lines 1-3), act (lines 5-7: the gate samples the
topology A, the actor samples u_i from π(u | c_i, o_i)), store (line 8), then `update` (lines 10-13):
critic TD step, actor and entropy step, prior-net step on its own schedule, Polyak targets.

Interpretation choices where the paper is silent (DESIGN section 7):
- The gate belongs to the actor and learns through the straight-through Gumbel estimator from the
  actor loss; the prior net b_i(o_i, j) is trained only by its binary cross-entropy (eq. 13) and enters
  every key's logits as log b_i(o_i, j) (detached).
- Causal labels (eq. 22-24): Boltzmann distributions over a grid of u_i under the online critic,
  conditioned on samples u_j ~ π_j versus their mean (the marginal); the KL is averaged over the samples
  (the expected eq. 22, i.e. the mutual information of u_i and u_j). λ is measured in units of the
  batch's mean spread (std) of Q over the u_i grid, so it does not depend on the reward scale. The
  leader is not an agent and has no action: it gets no label, and its prior score is what the net
  infers for a candidate at its distance (a fixed label 1 taught the net "the farther ahead, the more
  important", which starved the predecessor).
- The actor loss evaluates Q_i with agent i's fresh action and the others' replayed actions (MADDPG
  style); the critic sees the true local state of every agent besides the observations (training only).
- The reward is compressed logarithmically above a knee before the TD target, and a collision costs a
  large compressed reward for the whole discounted future (see `shaped_reward`): with the paper's raw
  reward a diverged platoon (-1e6 per step) swamps the critic and, rewards being negative, crashing
  would end the costs.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
import torch.nn.functional as F

from dct import seeding
from dct.agents.buffer import ReplayBuffer
from dct.agents.features import TRUE_STATE_DIM, FeatureBuilder, Features
from dct.agents.nets import Actor, ActorOut, AttentionCritic, PriorNet, polyak
from dct.platoon.observe import Observation
from dct.recipe import Recipe

CAUSAL_BATCH = 32  # samples of a prior-net step: the pairwise critic sweep costs S x G heads per pair
# Learner-side reward shaping (train.reward_knee, train.crash_reward): a diverged platoon earns -1e6 per
# step, which no critic can regress next to the -0.2 of good driving. Compressing logarithmically above
# the knee keeps the paper's reward where driving is good and a slope everywhere else (a hard clip
# leaves a flat plateau that a lost platoon never climbs out of).


def shaped_reward(reward: torch.Tensor, done: torch.Tensor, knee: float, crash: float, gamma: float) -> torch.Tensor:
    """-knee·log(1 + |r|/knee) per step; a collision also costs the compressed `crash` reward over the whole
    discounted future, so that ending the episode is never better than driving on (rewards are negative)."""

    def squash(r):
        return -knee * torch.log1p(torch.as_tensor(r).clamp_max(0.0).neg() / knee)

    return squash(reward) + done.unsqueeze(-1) * (squash(crash) / (1.0 - gamma))


# --------------------------------------------------------------------------- causal labels (eq. 22-24)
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


def _grad_norm(params) -> float:
    norms = [p.grad.norm() for p in params if p.grad is not None]
    return float(torch.linalg.vector_norm(torch.stack(norms))) if norms else 0.0


class DctMarl:
    """The shared backbone; the baselines switch its class attributes and override a hook or two."""

    with_delay = True  # eq. 17 augmentation: u_{t-1}, age ξ, availability flag
    gate = "keys"  # "keys": multi-key gate; "fixed": leader + predecessor; "prior": I2C threshold
    uses_prior = True  # prior net trained on causal labels
    stochastic = True  # SAC (tanh-Gaussian + auto α); False: deterministic DDPG head

    # ------------------------------------------------------------------ Algorithm 1, lines 1-3
    def __init__(self, recipe: Recipe, n_envs: int):
        self.recipe, self.n_envs = recipe, n_envs
        self.cfg, self.train, p = recipe.algo, recipe.train, recipe.platoon
        self.u_min, self.u_max = p.accel_min_mps2, p.accel_max_mps2
        self.features = FeatureBuilder(
            p, self.cfg.max_neighbours, recipe.channel.max_age_ms, with_delay=self.with_delay, radar=p.radar,
            agent_id=self.cfg.share_actor,
        )
        self.n_agents = recipe.n_agents
        self.hop_weight = torch.as_tensor(self.features.hop_weight, dtype=torch.float32)
        self.candidates = torch.as_tensor(self.features.candidates)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seeding.stream_seed(recipe.seed, "torch"))
            self._build_nets()
        self.generator = torch.Generator().manual_seed(seeding.stream_seed(recipe.seed, "policy"))
        self.buffer = ReplayBuffer(self.train.buffer_size, self._buffer_fields(), seeding.rng(recipe.seed, "buffer"))
        self.updates = 0

    def _build_nets(self) -> None:
        f, cfg, h = self.features, self.cfg, self.cfg.hidden
        groups = 1 if cfg.share_actor else self.n_agents
        self.actor = Actor(
            f.own_dim, f.nbr_dim, h, groups, cfg.keys, self.u_min, self.u_max,
            gate=self.gate == "keys", stochastic=self.stochastic,
        )
        self.critic = self._make_critic()
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.prior = PriorNet(f.own_dim, f.nbr_dim, h) if self.uses_prior else None
        self.log_alpha = torch.full((self.n_agents,), float(np.log(cfg.init_alpha)), requires_grad=True)
        self.target_entropy = -cfg.target_entropy_scale * 1.0  # one action dimension per agent
        tr = self.train
        self.opt_actor = torch.optim.Adam(self.actor.parameters(), lr=tr.lr_actor)
        self.opt_critic = torch.optim.Adam(self.critic.parameters(), lr=tr.lr_critic)
        self.opt_alpha = torch.optim.Adam([self.log_alpha], lr=tr.lr_actor)
        self.opt_prior = torch.optim.Adam(self.prior.parameters(), lr=tr.lr_prior) if self.prior else None

    def _make_critic(self):
        return AttentionCritic(self.features.critic_dim, self.cfg.hidden, action_scale=self.u_max)

    def _buffer_fields(self) -> dict:
        f, a, k = self.features, self.n_agents, self.features.n_candidates
        obs = {"own": ((a, f.own_dim), np.float32), "nbr": ((a, k, f.nbr_dim), np.float32),
               "mask": ((a, k), bool), "true": ((a, TRUE_STATE_DIM), np.float32)}
        fields = {**obs, **{f"next_{name}": spec for name, spec in obs.items()}}
        fields.update(action=((a,), np.float32), reward=((a,), np.float32), done=((), np.float32),
                      selection=((a, k), bool))
        return fields

    # ------------------------------------------------------------------ Algorithm 1, lines 5-7
    def policy(self, obs: dict[str, torch.Tensor], explore: bool, prefix: str = "") -> ActorOut:
        """Sample A ~ ρ(A | s) (the gate, or the method's fixed rule) and u_i ~ π_i(· | o_i(s, A))."""
        own, nbr, mask = obs[prefix + "own"], obs[prefix + "nbr"], obs[prefix + "mask"]
        bias, selection = self.gate_inputs(own, nbr, mask)
        return self.actor(
            own, nbr, mask, self.hop_weight, explore=explore, tau=self.cfg.gumbel_tau, generator=self.generator,
            gate_bias=bias, selection=selection,
        )

    def gate_inputs(self, own, nbr, mask) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """(logit bias, fixed selection) for the actor: DCT-MARL biases every key by log b_i(o_i, j)."""
        with torch.no_grad():
            return F.logsigmoid(self.prior(own, nbr)), None

    @staticmethod
    def _tensors(f: Features) -> dict[str, torch.Tensor]:
        return {name: torch.from_numpy(np.ascontiguousarray(a)) for name, a in f.as_dict().items()}

    def act(self, obs: Observation, explore: bool) -> tuple[np.ndarray, np.ndarray, dict]:
        """Commands (E, A) m/s², adjacency (E, N, N) [sender][receiver] of the partners used, extras."""
        feats = self.features(obs)
        with torch.no_grad():
            out = self.policy(self._tensors(feats), explore)
        commands = self.explore_noise(out.action.numpy(), explore).astype(np.float64)
        selection = out.selection.numpy() > 0.5
        return commands, self.features.adjacency(selection), {**feats.as_dict(), "selection": selection}

    def explore_noise(self, action: np.ndarray, explore: bool) -> np.ndarray:
        return action  # SAC explores by sampling its own distribution

    def random_act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray, dict]:
        """Warm-up: uniform commands; the gate still decides (and logs) the topology."""
        _, adjacency, extras = self.act(obs, explore=True)
        u = torch.rand((obs.n_envs, self.n_agents), generator=self.generator, dtype=torch.float64)
        return (self.u_min + (self.u_max - self.u_min) * u).numpy(), adjacency, extras

    # ------------------------------------------------------------------ Algorithm 1, line 8
    def store(
        self, extras: dict, commands: np.ndarray, reward: np.ndarray, next_obs: Observation, terminated: np.ndarray
    ) -> None:
        """D <- D ∪ {(s, u, A, r, s')}; only a termination (collision) stops the bootstrap."""
        nxt = self.features(next_obs).as_dict()
        self.buffer.add(
            own=extras["own"], nbr=extras["nbr"], mask=extras["mask"], true=extras["true"],
            selection=extras["selection"], action=commands, reward=reward, done=terminated.astype(np.float32),
            **{f"next_{k}": v for k, v in nxt.items()},
        )

    def ready(self) -> bool:
        return len(self.buffer) >= self.train.batch_size

    def reset_envs(self, env_mask: np.ndarray) -> None:
        """No per-episode memory: u_{t-1} and the ages come with every observation."""

    # ------------------------------------------------------------------ Algorithm 1, lines 10-13
    def update(self) -> dict[str, float]:
        """One gradient step of every net on its schedule; returns losses, α, prior accuracy, grad norms."""
        b = self.sample()
        stats: dict[str, float] = {}

        # line 10: critic, TD loss (eq. 11) with the discounted soft target (eq. 12)
        critic_loss = self.critic_loss(b)
        stats["critic"] = critic_loss.item()
        stats["grad_critic"] = self._step(self.opt_critic, critic_loss, self.critic.parameters())

        # line 11: actor (eq. 9-10) and the entropy coefficient
        self.critic.requires_grad_(False)
        actor_loss, log_prob = self.actor_loss(b)
        self.critic.requires_grad_(True)
        stats["actor"] = actor_loss.item()
        stats["grad_actor"] = self._step(self.opt_actor, actor_loss, self.actor.parameters())
        if self.stochastic:
            alpha_loss = -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()
            self._step(self.opt_alpha, alpha_loss, [self.log_alpha], clip=False)
            stats["alpha_loss"] = alpha_loss.item()
            stats["alpha"] = self.log_alpha.detach().exp().mean().item()
            stats["entropy"] = -log_prob.detach().mean().item()

        # line 12: graph reasoning, the prior net on causal labels (eq. 13, 22-24), its own schedule
        if self.uses_prior and self.updates % self.cfg.prior_every_updates == 0:
            prior_loss, accuracy = self.prior_loss(b)
            stats["prior"] = prior_loss.item()
            stats["prior_accuracy"] = accuracy
            stats["grad_prior"] = self._step(self.opt_prior, prior_loss, self.prior.parameters())

        # line 13: Polyak targets
        self.update_targets()
        self.updates += 1
        stats["selected_partners"] = float(b["selection"].float().sum(-1).mean())
        return stats

    def sample(self, batch_size: int | None = None) -> dict[str, torch.Tensor]:
        b = {k: torch.from_numpy(v) for k, v in self.buffer.sample(batch_size or self.train.batch_size).items()}
        for pre in ("", "next_"):
            b[pre + "critic"] = self.features.critic_input(b[pre + "own"], b[pre + "nbr"], b[pre + "true"])
        return b

    def critic_loss(self, b: dict[str, torch.Tensor]) -> torch.Tensor:
        with torch.no_grad():
            nxt = self.policy(b, explore=True, prefix="next_")
            q_next = self.critic_target(b["next_critic"], nxt.action).min(dim=0).values
            alpha = self.log_alpha.exp()
            y = self.reward(b) + self.train.gamma * (1.0 - b["done"]).unsqueeze(-1) * (q_next - alpha * nxt.log_prob)
        q = self.critic(b["critic"], b["action"])  # (twins, B, A)
        return ((q - y) ** 2).mean(dim=(1, 2)).sum()

    def reward(self, b: dict[str, torch.Tensor]) -> torch.Tensor:
        return shaped_reward(b["reward"], b["done"], self.train.reward_knee, self.train.crash_reward, self.train.gamma)

    def actor_loss(self, b: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.policy(b, explore=True)
        q = self.critic(b["critic"], out.action, b["action"]).min(dim=0).values
        alpha = self.log_alpha.exp().detach()
        return (alpha * out.log_prob - q).mean(), out.log_prob

    def prior_loss(self, b: dict[str, torch.Tensor]) -> tuple[torch.Tensor, float]:
        n = min(CAUSAL_BATCH, self.train.batch_size)
        sub = {k: v[:n] for k, v in b.items()}
        labels, valid = self.causal_targets(sub)
        logits = self.prior(sub["own"], sub["nbr"])
        accuracy = float(((logits > 0) == labels)[valid].float().mean()) if valid.any() else float("nan")
        return balanced_bce(logits, labels, valid), accuracy

    @torch.no_grad()
    def causal_targets(self, b: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """Labels (B, A, K) for every agent and candidate, and which of them are real candidates."""
        cfg = self.cfg
        n, s = b["own"].shape[0], cfg.causal_samples
        base = self.policy(b, explore=True).action  # u_{-ij}: the others' current policies
        rep = {k: b[k].repeat(s, *([1] * (b[k].dim() - 1))) for k in ("own", "nbr", "mask")}
        samples = self.policy(rep, explore=True).action.reshape(s, n, self.n_agents)  # u_j ~ π_j
        grid = torch.linspace(self.u_min, self.u_max, cfg.causal_grid)
        q = self.critic.pairwise(b["critic"], base, samples, grid)  # (S, B, A_i, A_j, G)
        # λ in units of the batch's typical spread of Q over the u_i grid: labels independent of reward scale
        spread = q.std(dim=-1).mean().clamp_min(1e-6)
        kl = causal_kl(q.permute(1, 2, 3, 0, 4) / spread, cfg.causal_temperature)  # (B, A_i, A_j)
        cand = self.candidates  # (A, K) vehicle index; agent index = vehicle - 1
        kl_cand = kl[:, torch.arange(self.n_agents)[:, None], (cand - 1).clamp_min(0)]  # (B, A, K)
        valid = (cand >= 1).expand_as(kl_cand)  # the leader has no action: no label
        return causal_labels(kl_cand, valid, cfg.causal_percentile), valid

    def update_targets(self) -> None:
        polyak(self.critic_target, self.critic, self.train.polyak)

    def _step(self, opt: torch.optim.Optimizer, loss: torch.Tensor, params, clip: bool = True) -> float:
        params = list(params)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        norm = _grad_norm(params)
        if clip:
            torch.nn.utils.clip_grad_norm_(params, self.train.grad_clip)
        opt.step()
        return norm

    # ------------------------------------------------------------------ checkpoints
    def _modules(self) -> dict:
        mods = {"actor": self.actor, "critic": self.critic, "critic_target": self.critic_target}
        if self.prior is not None:
            mods["prior"] = self.prior
        return mods

    def _optimizers(self) -> dict:
        opts = {"opt_actor": self.opt_actor, "opt_critic": self.opt_critic, "opt_alpha": self.opt_alpha}
        if self.opt_prior is not None:
            opts["opt_prior"] = self.opt_prior
        return opts

    def state_dict(self) -> dict:
        """Everything to resume: nets, targets, optimisers, log α, the update counter and the RNG states."""
        sd = {name: m.state_dict() for name, m in self._modules().items()}
        sd.update({name: o.state_dict() for name, o in self._optimizers().items()})
        sd["log_alpha"] = self.log_alpha.detach().clone()
        sd["updates"] = int(self.updates)
        sd["policy_rng"] = self.generator.get_state()
        sd["buffer_rng"] = self.buffer.rng.bit_generator.state
        sd["algo"] = self.cfg.name
        return sd

    def load_state_dict(self, sd: dict) -> None:
        from dct.errors import CheckpointError

        if sd.get("algo") != self.cfg.name:
            raise CheckpointError(f"checkpoint is for {sd.get('algo')!r}, the recipe trains {self.cfg.name!r}")
        try:
            for name, m in self._modules().items():
                m.load_state_dict(sd[name])
            for name, o in self._optimizers().items():
                o.load_state_dict(sd[name])
            with torch.no_grad():
                self.log_alpha.copy_(sd["log_alpha"])
        except (KeyError, RuntimeError, ValueError) as exc:
            raise CheckpointError(f"checkpoint does not fit the recipe's networks: {exc}") from None
        self.updates = int(sd["updates"])
        self.generator.set_state(sd["policy_rng"])
        self.buffer.rng.bit_generator.state = sd["buffer_rng"]
