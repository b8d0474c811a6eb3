"""Augmented state of eq. 17 as stacked numpy arrays: own features, per-candidate received state, gate masks, true state.

`features_for(recipe)` is the one place a recipe becomes its FeatureBuilder: the learner (and through it
the numpy policy, the eval path and the shipped-policy loader) and the PettingZoo face all call it, so a
policy sees the same inputs behind every face. No other module constructs a FeatureBuilder
(tests/test_features_contract.py greps for it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dct.core.errors import RecipeError
from dct.core.recipe import PlatoonConfig, Recipe
from dct.methods import method
from dct.platoon.dynamics import desired_gap_m, multi_hop_spacing_error_m
from dct.platoon.observe import A, Observation, P, V, extrapolate

# Typical magnitudes: they bring every feature to O(1) without hiding the range the reward cares about.
SPEED_SCALE_MPS = 10.0
SPACING_SCALE_M = 5.0
SPEED_ERR_SCALE_MPS = 2.0
FEATURE_CLIP = 10.0  # a diverged platoon (50 m errors) must not blow up the nets
TRUE_STATE_DIM = 4  # the critic's last columns: true local state, seen by centralised critics only
_FLOAT_MAX = np.finfo(np.float64).max


def nan_to_num(x: np.ndarray) -> np.ndarray:
    """np.nan_to_num of a float64 array (NaN -> 0, ±inf -> ±max) in three ufunc calls, not numpy's dozen."""
    return np.clip(np.where(np.isnan(x), 0.0, x), -_FLOAT_MAX, _FLOAT_MAX)


@dataclass(frozen=True)
class Features:
    """Per agent a = follower a+1 of E envs: what its actor, gate, prior net and critic are fed."""

    own: np.ndarray  # (E, A, F_own) float32: speed, accel[, u_{t-1}][, radar][, agent one-hot]
    nbr: np.ndarray  # (E, A, K, F_nbr) float32: received state of candidate k relative to the agent
    mask: np.ndarray  # (E, A, K) bool: the gate may select candidate k
    true: np.ndarray  # (E, A, 4) float32: true local state, for the centralised critic (training only)
    base_mps2: np.ndarray | None = None  # (E, A) float64: a residual policy's base command (in `own` too)

    def as_dict(self) -> dict[str, np.ndarray]:
        return {"own": self.own, "nbr": self.nbr, "mask": self.mask, "true": self.true}


def candidate_table(n_vehicles: int, max_neighbours: int) -> np.ndarray:
    """(A, K) vehicle index of each agent's candidates (the K nearest others, by index; -1 pads)."""
    n_agents = n_vehicles - 1
    table = np.full((n_agents, max_neighbours), -1, dtype=np.int64)
    for a in range(n_agents):
        i = a + 1
        others = [j for j in range(n_vehicles) if j != i]
        # nearest first, a vehicle ahead before one behind at the same distance
        nearest = sorted(others, key=lambda j: (abs(j - i), j > i))[:max_neighbours]
        table[a, : len(nearest)] = sorted(nearest)
    return table


class FeatureBuilder:
    """Observation -> Features for one method's switches.

    with_delay=False (LEB-MARL) drops u_{t-1}, the age and the availability flag: held samples are
    used as if fresh, whatever their age, and the gate may pick any sender ever heard from.
    radar=True adds the locally sensed gap (as a spacing error) and relative speed to the own features.
    own_speed=False leaves the absolute speed out, so every input is relative to the vehicle: the error
    dynamics a follower controls do not depend on the cruising speed, and a policy trained at urban speeds
    then meets no input it never saw at highway speeds.
    extrapolate_held=True predicts every held sample over its age (observe.extrapolate) before the errors
    are formed: a sample τ old is off by about v·τ, a product of two inputs that a network fitted at urban
    speeds does not carry to highway speeds (and cannot form at all without own_speed).
    base (a classical Controller, for a residual policy) adds its command to the own features and to
    Features.base_mps2.
    """

    def __init__(
        self, platoon: PlatoonConfig, max_neighbours: int, max_age_ms: float, *, with_delay: bool = True,
        radar: bool = False, agent_id: bool = True, base=None, own_speed: bool = True,
        extrapolate_held: bool = False,
    ):
        n = platoon.n_vehicles
        if max_neighbours < 1:
            raise RecipeError("algo.max_neighbours must be >= 1")
        self.platoon, self.with_delay, self.radar, self.agent_id = platoon, with_delay, radar, agent_id
        self.base, self.own_speed, self.extrapolate_held = base, own_speed, extrapolate_held
        self.max_age_s = max_age_ms / 1000.0
        self.n_vehicles, self.n_agents = n, n - 1
        self.candidates = candidate_table(n, max_neighbours)  # (A, K)
        self.valid = self.candidates >= 0
        self.receiver = np.arange(1, n)[:, None] * np.ones_like(self.candidates)  # (A, K) vehicle i
        self.sender = np.where(self.valid, self.candidates, 0)
        self.hop = np.where(self.valid, self.candidates - self.receiver, 0)  # signed j - i
        self.ahead = self.hop < 0
        self.hop_weight = np.where(self.valid, 2.0 ** -np.abs(self.hop), 0.0)  # eq. 26 numerators
        self.core_dim = 1 + own_speed + with_delay + 2 * radar + (base is not None)  # own features without the agent id
        self.own_dim = self.core_dim + (self.n_agents if agent_id else 0)
        self.nbr_dim = 4 + 2 * with_delay
        k = self.candidates.shape[1]
        self.critic_dim = self.core_dim + self.n_agents + k * self.nbr_dim + TRUE_STATE_DIM
        self._hop_feat = self.hop / max(n - 1, 1)
        self._onehot: dict[int, np.ndarray] = {}  # per E: the agent ids, built once
        a_idx, k_idx = np.nonzero(self.valid)
        self._links = a_idx, k_idx, self.candidates[a_idx, k_idx]  # (agent, candidate slot, sender) of real links

    def split(self, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The inverse of `flatten`: (..., own_dim + K * nbr_dim + K) -> (own, nbr, mask) as Features holds them."""
        k, o, n = self.n_candidates, self.own_dim, self.nbr_dim
        own = flat[..., :o]
        nbr = flat[..., o : o + k * n].reshape(*flat.shape[:-1], k, n)
        return own, nbr, flat[..., o + k * n :] > 0.5

    def flatten(self, f: Features) -> np.ndarray:
        """(E, A, own_dim + K * nbr_dim + K) float32: per agent [own, every candidate's features, mask]."""
        e, a = f.own.shape[:2]
        return np.concatenate([f.own, f.nbr.reshape(e, a, -1), f.mask], axis=-1).astype(np.float32)

    @property
    def n_candidates(self) -> int:
        return self.candidates.shape[1]

    def __call__(self, obs: Observation, with_true: bool = True) -> Features:
        """with_true=False leaves `true` empty (E, A, 0): acting needs no critic input."""
        p = cfg = self.platoon
        E = obs.n_envs
        speed, accel = obs.speed_mps[:, 1:], obs.accel_mps2[:, 1:]
        own_cols = [speed / SPEED_SCALE_MPS] if self.own_speed else []
        own_cols.append(accel / p.accel_max_mps2)
        if self.with_delay:
            own_cols.append(obs.last_command_mps2[:, 1:] / p.accel_max_mps2)
        if self.radar:
            radar_spacing = obs.radar_gap_m[:, 1:] - desired_gap_m(speed, cfg)
            own_cols += [radar_spacing / SPACING_SCALE_M, obs.radar_rel_speed_mps[:, 1:] / SPEED_ERR_SCALE_MPS]
        base_mps2 = self.base_command(obs)
        if base_mps2 is not None:
            own_cols.append(base_mps2 / p.accel_max_mps2)
        own_core = np.stack(own_cols, axis=-1)  # (E, A, F)

        # the held sample of each candidate at each agent: held[e, sender, receiver]
        sample = obs.held[:, self.sender, self.receiver]  # (E, A, K, 4)
        age_ms = obs.age_ms[:, self.sender, self.receiver]  # (E, A, K), NaN: never received
        ever = ~np.isnan(age_ms) & self.valid
        fresh = obs.available[:, self.sender, self.receiver] & self.valid
        usable = fresh if self.with_delay else ever
        sample = np.where(usable[..., None], nan_to_num(sample), 0.0)
        if self.extrapolate_held:  # unusable rows are all zero and stay so
            sample = extrapolate(sample, np.where(usable, age_ms, 0.0) / 1000.0)

        # multi-hop errors of eq. 4 (front minus back); the rear vehicle of the pair is the agent towards
        # vehicles ahead and the sender behind
        own_p, own_v = obs.position_m[:, 1:, None], speed[:, :, None]
        front_p = np.where(self.ahead, sample[..., P], own_p)
        rear_p = np.where(self.ahead, own_p, sample[..., P])
        rear_v = np.where(self.ahead, own_v, sample[..., V])
        e_p = np.where(usable, multi_hop_spacing_error_m(front_p, rear_p, np.abs(self.hop), rear_v, cfg), 0.0)
        e_v = np.where(usable, np.where(self.ahead, sample[..., V] - own_v, own_v - sample[..., V]), 0.0)
        nbr = np.empty((*usable.shape, self.nbr_dim))  # filled column by column: no stack, no broadcast copy
        nbr[..., 0], nbr[..., 1], nbr[..., 2] = e_p / SPACING_SCALE_M, e_v / SPEED_ERR_SCALE_MPS, sample[..., A] / p.accel_max_mps2
        nbr[..., 3] = self._hop_feat
        if self.with_delay:
            age_s = np.where(fresh, nan_to_num(age_ms) / 1000.0, self.max_age_s)
            nbr[..., 4], nbr[..., 5] = age_s / self.max_age_s, fresh
        nbr = np.where(self.valid[..., None], np.clip(nbr, -FEATURE_CLIP, FEATURE_CLIP, out=nbr), 0.0)

        own_core = np.clip(own_core, -FEATURE_CLIP, FEATURE_CLIP)
        if self.agent_id:
            onehot = self._onehot.get(E)
            if onehot is None:
                onehot = self._onehot[E] = np.broadcast_to(np.eye(self.n_agents), (E, self.n_agents, self.n_agents))
            own = np.concatenate([own_core, onehot], axis=-1)
        else:
            own = own_core
        return Features(
            own=own.astype(np.float32), nbr=nbr.astype(np.float32), mask=usable,
            true=self._true_state(obs).astype(np.float32) if with_true else np.zeros((E, self.n_agents, 0), np.float32),
            base_mps2=base_mps2,
        )

    def base_command(self, obs: Observation) -> np.ndarray | None:
        """A residual policy's base command (E, A) m/s², clipped to the platoon's limits; None without a base."""
        if self.base is None:
            return None
        return np.clip(self.base.act(obs)[0], self.platoon.accel_min_mps2, self.platoon.accel_max_mps2)

    def _true_state(self, obs: Observation) -> np.ndarray:
        """What only the centralised critic sees: true spacing error, relative speed, leader speed / accel."""
        cfg = self.platoon
        speed = obs.speed_mps[:, 1:]
        spacing = obs.radar_gap_m[:, 1:] - desired_gap_m(speed, cfg)
        leader_err = obs.speed_mps[:, :1] - speed
        leader_acc = np.broadcast_to(obs.accel_mps2[:, :1], speed.shape)
        cols = [
            spacing / SPACING_SCALE_M, obs.radar_rel_speed_mps[:, 1:] / SPEED_ERR_SCALE_MPS,
            leader_err / SPEED_ERR_SCALE_MPS, leader_acc / cfg.accel_max_mps2,
        ]
        return np.clip(np.stack(cols, axis=-1), -FEATURE_CLIP, FEATURE_CLIP)

    def adjacency(self, selection: np.ndarray) -> np.ndarray:
        """(E, A, K) {0,1} picks -> (E, N, N) int8 adjacency [sender][receiver]."""
        E = selection.shape[0]
        adj = np.zeros((E, self.n_vehicles, self.n_vehicles), dtype=np.int8)
        a_idx, k_idx, senders = self._links
        adj[:, senders, a_idx + 1] = selection[:, a_idx, k_idx] > 0.5
        return adj


def features_for(recipe: Recipe) -> FeatureBuilder:
    """The FeatureBuilder of a recipe's method, as its learner sees the platoon.

    A learning method: its registry flags (with_delay) and its algo section's switches (max_neighbours,
    share_actor -> agent id, own_speed, extrapolate_held, and the residual's base controller). A classical
    method has no policy inputs of its own: it gets a learner's default view, every other vehicle a
    candidate, with the delay features and the agent id.
    """
    p, m = recipe.platoon, method(recipe.algo.name)
    if not m.learns:
        return FeatureBuilder(p, p.n_vehicles - 1, recipe.channel.max_age_ms, with_delay=True, radar=p.radar)
    algo = recipe.algo
    base = None
    if algo.residual is not None:  # the classical controller a residual policy corrects (a late-bound builder)
        base = method(algo.residual.base.name).build()(algo.residual.base, p)
    return FeatureBuilder(
        p, algo.max_neighbours, recipe.channel.max_age_ms, with_delay=m.with_delay, radar=p.radar,
        agent_id=algo.share_actor, base=base, own_speed=algo.own_speed, extrapolate_held=algo.extrapolate_held,
    )
