"""What every learner shares: eq. 17 features in, one actor over all agents, a replay buffer, checkpoints.

The losses live in the subclasses (masac.py: SAC with an attention critic; d3pg.py: DDPG); this module
only owns the plumbing both algorithm boxes call: act, store, sample, an optimiser step, state dicts.
"""

from __future__ import annotations

import numpy as np
import torch

from dct.agents import shaping
from dct.agents.buffer import ReplayBuffer
from dct.agents.nets import ActorOut
from dct.core import seeding
from dct.core.errors import CheckpointError
from dct.core.recipe import Recipe
from dct.methods import method
from dct.platoon.features import TRUE_STATE_DIM, Features, features_for
from dct.platoon.observe import Observation


def grad_norm(params) -> float:
    norms = [p.grad.norm() for p in params if p.grad is not None]
    return float(torch.linalg.vector_norm(torch.stack(norms))) if norms else 0.0


def adam(params, lr: float) -> torch.optim.Adam:
    """Adam over multi-tensor kernels: the same numbers as the per-tensor loop (bit for bit, measured), fewer
    dispatches per step."""
    return torch.optim.Adam(params, lr=lr, foreach=True)


class LearnerBackbone:
    """Stacked tensors inside, numpy at the boundary; one instance drives every agent of E platoons.

    The features come from the one contract, `features_for(recipe)` (eq. 17's delay features per the
    registry's with_delay flag, the residual's base command, ...). learned_gate: the actor has a multi-key
    gate (otherwise `gate_inputs` fixes the partners); it defaults to the registry's flag for
    recipe.algo.name (dct/methods.py).
    """

    def __init__(self, recipe: Recipe, n_envs: int, *, learned_gate: bool | None = None):
        m = method(recipe.algo.name)
        self.learned_gate = (m.gate == "keys") if learned_gate is None else learned_gate
        self.recipe, self.n_envs = recipe, n_envs
        self.cfg, self.train, p = recipe.algo, recipe.train, recipe.platoon
        self.features = features_for(recipe)
        self.with_delay = self.features.with_delay
        # the policy's action: the command itself (the paper), or a residual policy's correction to `base`
        self.base = self.features.base
        self.u_min, self.u_max = p.accel_min_mps2, p.accel_max_mps2
        if self.base is not None:
            self.u_min, self.u_max = -self.cfg.residual.range_mps2, self.cfg.residual.range_mps2
        self.n_agents = recipe.n_agents
        self.hop_weight = torch.as_tensor(self.features.hop_weight, dtype=torch.float32)
        self.candidates = torch.as_tensor(self.features.candidates)
        self.prior = None
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seeding.stream_seed(recipe.seed, "torch"))
            self._build_nets()
        self.generator = torch.Generator().manual_seed(seeding.stream_seed(recipe.seed, "policy"))
        self.gate_fixes = bool(getattr(self.cfg, "gate_fixes", False)) and self.learned_gate
        # dct's gate: log-densities of the action normalised to [-1, 1], as SAC's target entropy -dim(u) means
        self.log_prob_shift = float(np.log(0.5 * (self.u_max - self.u_min))) if self.gate_fixes else 0.0
        self.crash_value = shaping.crash_value(
            shaping.reward_floor(p, recipe.reward, recipe.leader.window_steps), self.train.crash_reward,
            self.train.reward_knee, self.train.gamma,
        )
        self.buffer = ReplayBuffer(self.train.buffer_size, self._buffer_fields(), seeding.rng(recipe.seed, "buffer"))
        self.updates = 0

    def _build_nets(self) -> None:
        raise NotImplementedError

    def _buffer_fields(self) -> dict:
        f, a, k = self.features, self.n_agents, self.features.n_candidates
        obs = {"own": ((a, f.own_dim), np.float32), "nbr": ((a, k, f.nbr_dim), np.float32),
               "mask": ((a, k), bool), "true": ((a, TRUE_STATE_DIM), np.float32)}
        fields = {**obs, **{f"next_{name}": spec for name, spec in obs.items()}}
        fields.update(action=((a,), np.float32), reward=((a,), np.float32), done=((), np.float32),
                      selection=((a, k), bool), involved=((a,), np.float32))
        return fields

    # ------------------------------------------------------------------ acting
    def policy(self, obs: dict, explore: bool, prefix: str = "", entropy: bool = True) -> ActorOut:
        """Sample A ~ ρ(A | s) (the gate, or the method's fixed rule) and u_i ~ π_i(· | o_i(s, A)).

        entropy=False: the actor skips H(ρ) (gate_entropy None), for passes whose loss does not use it."""
        bias, selection = self._gate_inputs_of(obs, prefix)
        code = obs.get(prefix + "actor_code")
        if code is None:
            code = self.actor.encode(obs[prefix + "own"], obs[prefix + "nbr"], obs[prefix + "mask"], bias,
                                     gated=selection is None)
        out = self.actor.decide(
            code, self.hop_weight, explore=explore, tau=self.gumbel_tau, generator=self.generator,
            selection=selection, entropy=entropy,
        )
        if self.log_prob_shift and out.log_prob is not None:
            out.log_prob = out.log_prob + self.log_prob_shift
        return out

    def _gate_inputs_of(self, obs: dict, prefix: str) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        if prefix + "gate_bias" in obs or prefix + "gate_selection" in obs:  # with_gate_inputs ran
            return obs.get(prefix + "gate_bias"), obs.get(prefix + "gate_selection")
        return self.gate_inputs(obs[prefix + "own"], obs[prefix + "nbr"], obs[prefix + "mask"])

    def with_actor_code(self, obs: dict, prefix: str = "") -> None:
        """Store the actor's noise-free encoding of these observations (Actor.encode) as <prefix>actor_code,
        so that every later `policy` pass over them, sampled or deterministic, reuses it, and the gradient of
        all of them flows back through one encoder pass. Valid while the actor (and the gate inputs) do not
        change: within one update, until the actor's step; `drop_actor_codes` ends it. Built with autograd on
        even under no_grad, so that a no-grad pass (the TD target) and a differentiated one share it."""
        bias, selection = self._gate_inputs_of(obs, prefix)
        with torch.enable_grad():
            obs[prefix + "actor_code"] = self.actor.encode(
                obs[prefix + "own"], obs[prefix + "nbr"], obs[prefix + "mask"], bias, gated=selection is None
            )

    @staticmethod
    def drop_actor_codes(obs: dict) -> None:
        for prefix in ("", "next_"):
            obs.pop(prefix + "actor_code", None)

    @property
    def gumbel_tau(self) -> float:
        return self.cfg.gumbel_tau if self.learned_gate else 1.0  # without a learned gate nothing samples keys

    def make_actor(self, *, stochastic: bool):
        """π(u | c_i, o_i) with the method's gate; a tanh-Gaussian head (SAC) or a deterministic one (DDPG)."""
        from dct.agents.nets import Actor

        f, cfg = self.features, self.cfg
        keys = cfg.keys if self.learned_gate else 1  # the key count sizes the learned gate only
        return Actor(
            f.own_dim, f.nbr_dim, cfg.hidden, 1 if cfg.share_actor else self.n_agents, keys, self.u_min, self.u_max,
            gate=self.learned_gate, stochastic=stochastic, silence=bool(getattr(cfg, "gate_fixes", False)),
        )

    def gate_inputs(self, own, nbr, mask) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """(logit bias, fixed selection) for the actor; (None, None): the learned gate decides alone."""
        return None, None

    def numpy_gate(self, compiled: bool = False):
        """gate_inputs in numpy for evaluation (numpy_policy.py): a function (own, nbr, mask) -> (bias,
        selection) on the weights of now, or None where the learned gate decides alone; compiled: its
        nets run as numba kernels (numba_policy.py)."""
        return None

    def with_gate_inputs(self, obs: dict[str, torch.Tensor], prefix: str = "") -> None:
        """Store gate_inputs in obs as <prefix>gate_bias / <prefix>gate_selection, so that every `policy`
        pass over these observations (and over row slices or repeats of them) reuses one prior-net pass.
        Valid while the prior net does not change: within one update, before its graph step."""
        bias, selection = self.gate_inputs(obs[prefix + "own"], obs[prefix + "nbr"], obs[prefix + "mask"])
        for name, value in (("gate_bias", bias), ("gate_selection", selection)):
            if value is not None:
                obs[prefix + name] = value

    @staticmethod
    def _tensors(f: Features) -> dict[str, torch.Tensor]:
        return {name: torch.from_numpy(np.ascontiguousarray(a)) for name, a in f.as_dict().items()}

    def act(self, obs: Observation, explore: bool) -> tuple[np.ndarray, np.ndarray, dict]:
        """Commands (E, A) m/s², adjacency (E, N, N) [sender][receiver] of the partners used, extras."""
        feats = self.features(obs)
        with torch.inference_mode():  # cheaper per op than no_grad: a platoon's decision is ~300 tiny ops
            out = self.policy(self._tensors(feats), explore)
        commands = self.explore_noise(out.action.numpy(), explore).astype(np.float64)
        selection = out.selection.numpy() > 0.5
        extras = {**feats.as_dict(), "selection": selection}
        if feats.base_mps2 is not None:  # a residual policy: its action corrects the base command
            commands, extras["base"] = commands + feats.base_mps2, feats.base_mps2
        return commands, self.features.adjacency(selection), extras

    def explore_noise(self, action: np.ndarray, explore: bool) -> np.ndarray:
        return action  # a stochastic policy explores by sampling its own distribution

    def random_act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray, dict]:
        """Warm-up: uniform commands; the gate still decides (and logs) the topology."""
        _, adjacency, extras = self.act(obs, explore=True)
        u = torch.rand((obs.n_envs, self.n_agents), generator=self.generator, dtype=torch.float64)
        commands = (self.u_min + (self.u_max - self.u_min) * u).numpy()
        return commands + extras.get("base", 0.0), adjacency, extras

    def store(
        self, extras: dict, commands: np.ndarray, reward: np.ndarray, next_obs: Observation, terminated: np.ndarray
    ) -> None:
        """D <- D ∪ {(s, u, A, r, s')}; only a termination (collision) stops the bootstrap.

        A residual policy stores its correction, command - base, within its range (the filter may have
        cut an executed command below it)."""
        if "base" in extras:
            commands = np.clip(commands - extras["base"], self.u_min, self.u_max)
        nxt = self.features(next_obs).as_dict()
        self.buffer.add(
            own=extras["own"], nbr=extras["nbr"], mask=extras["mask"], true=extras["true"],
            selection=extras["selection"], action=commands, reward=reward, done=terminated.astype(np.float32),
            involved=shaping.involved_agents(next_obs.radar_gap_m, terminated).astype(np.float32),
            **{f"next_{k}": v for k, v in nxt.items()},
        )

    def ready(self) -> bool:
        return len(self.buffer) >= self.train.batch_size

    def reset_envs(self, env_mask: np.ndarray) -> None:
        """No per-episode memory: u_{t-1} and the ages come with every observation."""

    # ------------------------------------------------------------------ learning plumbing
    def sample(self, batch_size: int | None = None) -> dict[str, torch.Tensor]:
        b = {k: torch.from_numpy(v) for k, v in self.buffer.sample(batch_size or self.train.batch_size).items()}
        for pre in ("", "next_"):
            b[pre + "critic"] = self.critic_input(b[pre + "own"], b[pre + "nbr"], b[pre + "true"])
        return b

    def critic_input(self, own: torch.Tensor, nbr: torch.Tensor, true: torch.Tensor) -> torch.Tensor:
        """(B, A, critic_dim): own features, agent id, every candidate's features, true local state.

        Built at sample time so that the replay buffer does not hold the observation twice.
        """
        b, a = own.shape[:2]
        onehot = torch.eye(a, dtype=own.dtype).expand(b, a, a)
        return torch.cat([own[..., : self.features.core_dim], onehot, nbr.flatten(-2), true], dim=-1)

    def reward(self, b: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, A) the reward the critic learns from (train.shaping; shaping.py)."""
        tr = self.train
        if tr.shaping == "dct":
            return shaping.priced_reward(b["reward"], b["involved"], tr.reward_knee, self.crash_value)
        return shaping.shaped_reward(b["reward"], b["done"], tr.reward_knee, tr.crash_reward, tr.gamma)

    def bootstrap(self, b: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, A) 1 where the TD target bootstraps: shaping dct stops it only for the agents in the crash."""
        if self.train.shaping == "dct":
            return 1.0 - b["involved"]
        return (1.0 - b["done"]).unsqueeze(-1).expand_as(b["reward"])

    def actor_penalty(self, b: dict[str, torch.Tensor], out: ActorOut, alpha: torch.Tensor | None) -> torch.Tensor:
        """What the actor loss adds to the paper's: CAPS smoothness (train.smooth_weight) and, with dct's
        gate, -α·H(ρ) (the topology entropy of eq. 8-9; α is the agent's, detached)."""
        penalty = torch.zeros(())
        if self.train.smooth_weight > 0:
            now = self.policy(b, explore=False, entropy=False).action
            nxt = self.policy(b, explore=False, prefix="next_", entropy=False).action
            penalty = penalty + shaping.smoothness_penalty(now, nxt, self.recipe.platoon.dt_s, self.train.smooth_weight)
        if alpha is not None and out.gate_entropy is not None:
            penalty = penalty - (alpha * out.gate_entropy).mean()
        return penalty

    def critic_step(self, b: dict[str, torch.Tensor], y: torch.Tensor, stats: dict[str, float]) -> None:
        """One step of the twin critic on the TD targets y (B, A): the squared error's mean per twin, summed
        over the twins; its loss and gradient norm go to `stats`."""
        q = self.critic(b["critic"], b["action"])  # (twins, B, A)
        critic_loss = ((q - y) ** 2).mean(dim=(1, 2)).sum()
        stats["critic"] = critic_loss.item()
        stats["grad_critic"] = self._step(self.opt_critic, critic_loss, self.critic.parameters())

    def _step(self, opt: torch.optim.Optimizer, loss: torch.Tensor, params, clip: bool = True) -> float:
        params = list(params)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        # clip_grad_norm_ returns the norm before clipping: one norm pass instead of two
        norm = float(torch.nn.utils.clip_grad_norm_(params, self.train.grad_clip)) if clip else grad_norm(params)
        opt.step()
        return norm

    def set_lr_scale(self, scale: float) -> None:
        """Every optimiser's rate becomes scale x its rate at construction (kept in the group as initial_lr,
        which a checkpoint carries, so a resumed run scales the recipe's rates, not already-scaled ones)."""
        for opt in self._optimizers().values():
            for group in opt.param_groups:
                group.setdefault("initial_lr", group["lr"])
                group["lr"] = group["initial_lr"] * scale

    # ------------------------------------------------------------------ checkpoints
    def _modules(self) -> dict:
        return {"actor": self.actor, "critic": self.critic, "critic_target": self.critic_target}

    def _optimizers(self) -> dict:
        return {"opt_actor": self.opt_actor, "opt_critic": self.opt_critic}

    def acting_modules(self) -> dict:
        """The nets a deterministic `act` reads (actor, and the prior net where the gate uses one): what a
        shipped policy holds (dct/policies)."""
        return {"actor": self.actor, **({"prior": self.prior} if self.prior is not None else {})}

    def _tensors_state(self) -> dict[str, torch.Tensor]:
        """Plain tensors to checkpoint besides modules and optimisers (SAC: log α)."""
        return {}

    def state_dict(self) -> dict:
        """Everything to resume: nets, targets, optimisers, tensors, the update counter and the RNG states."""
        sd = {name: m.state_dict() for name, m in self._modules().items()}
        sd.update({name: o.state_dict() for name, o in self._optimizers().items()})
        sd.update({name: t.detach().clone() for name, t in self._tensors_state().items()})
        sd["updates"] = int(self.updates)
        sd["policy_rng"] = self.generator.get_state()
        sd["buffer_rng"] = self.buffer.rng.bit_generator.state
        sd["algo"] = self.cfg.name
        return sd

    def load_state_dict(self, sd: dict) -> None:
        """The inverse of state_dict. Another method's state is CheckpointError; one that does not fit these
        networks raises torch's own error, which record.checkpoint.restore_learner turns into the user's message."""
        if sd.get("algo") != self.cfg.name:
            raise CheckpointError(f"checkpoint is for {sd.get('algo')!r}, the recipe trains {self.cfg.name!r}")
        for name, m in self._modules().items():
            m.load_state_dict(sd[name])
        for name, o in self._optimizers().items():
            o.load_state_dict(sd[name])
        with torch.no_grad():
            for name, t in self._tensors_state().items():
                t.copy_(sd[name])
        self.updates = int(sd["updates"])
        self.generator.set_state(sd["policy_rng"])
        self.buffer.rng.bit_generator.state = sd["buffer_rng"]
