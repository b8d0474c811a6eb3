"""A PettingZoo ParallelEnv face over one VecPlatoonEnv platoon: agents cav1..cavN-1, flattened eq. 17 features."""

from __future__ import annotations

import functools

import numpy as np
from gymnasium.spaces import Box
from pettingzoo import ParallelEnv

from dct.env import EpisodeSpec, VecPlatoonEnv
from dct.leaders import training_profiles
from dct.methods import METHODS
from dct.platoon.features import FEATURE_CLIP, FeatureBuilder
from dct.recipe import Recipe


class PlatoonParallelEnv(ParallelEnv):
    """Per-agent dicts over a single platoon (E = 1).

    Observation of cav_i: [own features, every candidate's received-state features, the gate mask],
    as the recipe's learning method sees them (LEB-MARL: without the delay features). Action: the
    command u_i in [u_min, u_max] m/s². Every agent ends together (a collision or the window's end).
    """

    metadata = {"name": "dct_platoon_v0", "render_modes": []}

    def __init__(self, recipe: Recipe):
        self.recipe = recipe
        p = recipe.platoon
        learns = recipe.is_learning
        max_neighbours = recipe.algo.max_neighbours if learns else p.n_vehicles - 1
        with_delay = METHODS[recipe.algo.name].with_delay if learns else True  # what a learner would see
        self.features = FeatureBuilder(
            p, max_neighbours, recipe.channel.max_age_ms, with_delay=with_delay, radar=p.radar, agent_id=True
        )
        self.possible_agents = [f"cav{i}" for i in range(1, p.n_vehicles)]
        self.agents: list[str] = []
        k = self.features.n_candidates
        dim = self.features.own_dim + k * self.features.nbr_dim + k
        self._obs_space = Box(-FEATURE_CLIP, FEATURE_CLIP, shape=(dim,), dtype=np.float32)
        self._act_space = Box(p.accel_min_mps2, p.accel_max_mps2, shape=(1,), dtype=np.float32)
        self._pool = training_profiles(recipe.leader, p.dt_s, recipe.seed)
        self._rng = np.random.default_rng(recipe.seed)
        self._env: VecPlatoonEnv | None = None

    @functools.cache  # noqa: B019 - one space object per agent, as the API requires
    def observation_space(self, agent: str) -> Box:
        return self._obs_space

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> Box:
        return self._act_space

    def _spec(self) -> EpisodeSpec:
        profile = self._pool[int(self._rng.integers(len(self._pool)))]
        top = profile.max_offset(self.recipe.leader.window_steps) if self.recipe.leader.random_offset else 0
        return EpisodeSpec(profile, int(self._rng.integers(0, top + 1)))

    def _observe(self, obs) -> dict[str, np.ndarray]:
        f = self.features(obs)
        flat = np.concatenate([f.own[0], f.nbr[0].reshape(len(self.possible_agents), -1), f.mask[0]], axis=-1)
        return {a: flat[k].astype(np.float32) for k, a in enumerate(self.possible_agents)}

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None or self._env is None:
            s = self.recipe.seed if seed is None else int(seed)
            self._rng = np.random.default_rng(s)
            if self._env is not None:
                self._env.close()
            self._env = VecPlatoonEnv(self.recipe, n_envs=1, seed=s)
        obs = self._env.reset([self._spec()])
        self.agents = list(self.possible_agents)
        return self._observe(obs), {a: {} for a in self.agents}

    def step(self, actions: dict[str, np.ndarray]):
        commands = np.array([[float(np.asarray(actions.get(a, 0.0)).reshape(-1)[0]) for a in self.possible_agents]])
        res = self._env.step(commands)
        live = self.agents
        obs = self._observe(res.obs)
        rewards = {a: float(res.reward[0, k]) for k, a in enumerate(self.possible_agents) if a in live}
        term, trunc = bool(res.terminated[0]), bool(res.truncated[0])
        terminations = dict.fromkeys(live, term)
        truncations = dict.fromkeys(live, trunc)
        infos = {a: {} for a in live}
        observations = {a: obs[a] for a in live}
        if term or trunc:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None
