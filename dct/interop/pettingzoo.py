"""The PettingZoo ParallelEnv face over one VecPlatoonEnv platoon: agents cav_1..cav_{N-1}, flattened eq. 17 features."""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium.spaces import Box
from pettingzoo import ParallelEnv

from dct.core.recipe import Recipe
from dct.data.leaders import draw_profile, draw_weights, training_profiles
from dct.loops.env import EpisodeSpec, VecPlatoonEnv
from dct.platoon.features import FEATURE_CLIP, TRUE_STATE_DIM, features_for

RENDER_MODES = ("ansi",)


class PlatoonParallelEnv(ParallelEnv):
    """Per-agent dicts over a single platoon (E = 1).

    Observation of cav_i: [own features, every candidate's received-state features, the gate mask],
    element for element what the recipe's learner is fed (`features_for`: LEB-MARL without the delay
    features, own_speed, extrapolate_held, the agent id per share_actor, a residual's base command);
    `features.split` turns it back into (own, nbr, mask). Action: the command u_i in [u_min, u_max] m/s².
    A residual recipe's policy outputs a correction: its command is that plus infos[cav_i]["base_mps2"],
    the base controller's command at this observation. Every agent ends together (a collision or the
    window's end).
    state(): the global state a centralised critic sees, per agent its own features (without the agent
    id) and its true local state (spacing error, relative speed, leader speed error and acceleration),
    concatenated in agent order. render_mode "ansi": render() returns one line of gaps and speeds.
    """

    metadata = {"name": "dct_platoon_v0", "render_modes": list(RENDER_MODES), "render_fps": 10}

    def __init__(self, recipe: Recipe, render_mode: str | None = None):
        from dct.core.errors import RecipeError

        if render_mode is not None and render_mode not in RENDER_MODES:
            raise RecipeError(f"render_mode {render_mode!r}: one of {', '.join(RENDER_MODES)} (or None)")
        self.render_mode = render_mode
        self.recipe = recipe
        p = recipe.platoon
        self.features = features_for(recipe)  # what the recipe's learner sees, switch for switch
        self.possible_agents = [f"cav_{i}" for i in range(1, p.n_vehicles)]
        self.agents: list[str] = []
        k = self.features.n_candidates
        dim = self.features.own_dim + k * self.features.nbr_dim + k
        self._obs_space = Box(-FEATURE_CLIP, FEATURE_CLIP, shape=(dim,), dtype=np.float32)
        self._act_space = Box(p.accel_min_mps2, p.accel_max_mps2, shape=(1,), dtype=np.float32)
        state_dim = len(self.possible_agents) * (self.features.core_dim + TRUE_STATE_DIM)
        self.state_space = Box(-FEATURE_CLIP, FEATURE_CLIP, shape=(state_dim,), dtype=np.float32)
        self._state = np.zeros(state_dim, dtype=np.float32)
        self._last_obs = None
        self._base_mps2 = None
        self._pool = training_profiles(recipe.leader, p.dt_s, recipe.seed)
        self._weights = draw_weights(recipe.leader, self._pool)
        self._rng = np.random.default_rng(recipe.seed)
        self._env: VecPlatoonEnv | None = None
        self._last_accel = np.zeros(p.n_vehicles)  # every vehicle's acceleration after the previous step

    @functools.cache  # noqa: B019 - one space object per agent, as the API requires
    def observation_space(self, agent: str) -> Box:
        return self._obs_space

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> Box:
        return self._act_space

    def _spec(self) -> EpisodeSpec:
        profile = draw_profile(self._pool, self._weights, self._rng)
        top = profile.max_offset(self.recipe.leader.window_steps) if self.recipe.leader.random_offset else 0
        return EpisodeSpec(profile, int(self._rng.integers(0, top + 1)))

    def _observe(self, obs) -> dict[str, np.ndarray]:
        f = self.features(obs)
        core = f.own[0, :, : self.features.core_dim]  # without the one-hot agent id
        self._state = np.concatenate([core, f.true[0]], axis=-1).reshape(-1).astype(np.float32)
        self._last_obs = obs
        self._base_mps2 = None if f.base_mps2 is None else f.base_mps2[0]
        flat = self.features.flatten(f)[0]
        return {a: flat[k] for k, a in enumerate(self.possible_agents)}

    def _infos(self, agents) -> dict[str, dict]:
        if self._base_mps2 is None:
            return {a: {} for a in agents}
        return {a: {"base_mps2": float(self._base_mps2[k])} for k, a in enumerate(self.possible_agents) if a in agents}

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None or self._env is None:
            s = self.recipe.seed if seed is None else int(seed)
            self._rng = np.random.default_rng(s)
            if self._env is not None:
                self._env.close()
            self._env = VecPlatoonEnv(self.recipe, n_envs=1, seed=s)
        obs = self._env.reset([self._spec()])
        self.agents = list(self.possible_agents)
        self._last_accel = np.asarray(obs.accel_mps2[0], dtype=np.float64).copy()
        return self._observe(obs), self._infos(self.agents)

    def step(self, actions: dict[str, np.ndarray]):
        commands = np.array([[float(np.asarray(actions.get(a, 0.0)).reshape(-1)[0]) for a in self.possible_agents]])
        res = self._env.step(commands)
        live = self.agents
        obs = self._observe(res.obs)
        rewards = {a: float(res.reward[0, k]) for k, a in enumerate(self.possible_agents) if a in live}
        term, trunc = bool(res.terminated[0]), bool(res.truncated[0])
        terminations = dict.fromkeys(live, term)
        truncations = dict.fromkeys(live, trunc)
        infos = step_infos(res.arrays, self._last_accel, self.recipe.platoon.dt_s, self.recipe.channel.max_age_ms,
                           self.possible_agents, live)
        self._last_accel = np.asarray(res.arrays.accel_mps2[0], dtype=np.float64).copy()
        for agent, extra in self._infos(live).items():
            infos[agent].update(extra)
        observations = {a: obs[a] for a in live}
        if term or trunc:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """The global state after the last reset/step (see the class docstring), in state_space."""
        return self._state.copy()

    def render(self) -> str | None:
        """ansi: `t=.. s  gap m: ..  speed m/s: ..` of the current step; None without a render_mode."""
        if self.render_mode is None or self._last_obs is None:
            return None
        obs, p = self._last_obs, self.recipe.platoon
        x, v = obs.position_m[0], obs.speed_mps[0]
        gaps = x[:-1] - x[1:] - p.length_m
        return (f"t={int(obs.step[0]) * p.dt_s:6.1f} s  gap m: {' '.join(f'{g:5.1f}' for g in gaps)}  "
                f"speed m/s: {' '.join(f'{s:5.2f}' for s in v)}")

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None


def step_infos(
    arrays, last_accel_mps2: np.ndarray, dt_s: float, max_age_ms: float, agents: Sequence[str],
    live: Sequence[str],
) -> dict[str, dict[str, Any]]:
    """Per live agent what the step did (env 0 of `arrays`; agent k is vehicle k + 1):

    - `s_i`: its term of eq. 18 this step, spacing error² + (v_{i-1} - v_i)² (the episode's S_i is the
      mean of these over its steps);
    - `jerk_mps3`: (a_t - a_{t-1}) / dt;
    - `held_age_ms`: (N,) age of the newest sample it holds from each sender (0 = leader), NaN where
      it holds none;
    - `dropped_from`: (N,) which senders' packets of this step's broadcast it lost; `drops`: how many;
    - `fallback`: it holds no sample of its predecessor younger than channel.max_age_ms, the case in
      which the V2V controllers (PATH, Ploeg) drive by their ACC fallback.
    """
    error = np.asarray(arrays.spacing_error_m[0], dtype=np.float64)
    speed = np.asarray(arrays.speed_mps[0], dtype=np.float64)
    accel = np.asarray(arrays.accel_mps2[0], dtype=np.float64)
    delay = np.asarray(arrays.delay_ms[0], dtype=np.float64)  # [sender, receiver]
    dropped = np.asarray(arrays.dropped[0], dtype=bool)
    jerk = (accel - np.asarray(last_accel_mps2, dtype=np.float64)) / dt_s
    out = {}
    for k, agent in enumerate(agents):
        if agent not in live:
            continue
        i = k + 1
        age = delay[i - 1, i]
        out[agent] = {
            "s_i": float(error[i] ** 2 + (speed[i - 1] - speed[i]) ** 2),
            "jerk_mps3": float(jerk[i]),
            "held_age_ms": delay[:, i].copy(),
            "dropped_from": dropped[:, i].copy(),
            "drops": int(dropped[:, i].sum()),
            "fallback": bool(np.isnan(age) or age > max_age_ms),
        }
    return out


def make_env(
    recipe: Recipe | str | Path | Mapping[str, Any],
    overrides: Sequence[str] | Mapping[str, Any] | None = None,
    *,
    render_mode: str | None = None,
) -> PlatoonParallelEnv:
    """A PettingZoo ParallelEnv of one platoon from a recipe (a Recipe, a recipe file, or a dict of
    sections) with overrides as `dct --set` takes them: ["leader.window_steps=100"] or
    {"leader.window_steps": 100}. Raises RecipeError naming the field when the result is invalid."""
    from dct.core.recipe import apply_overrides, load_recipe_dict, recipe_from_dict, set_path

    if isinstance(recipe, Recipe):
        data, source = recipe.model_dump(mode="json"), recipe.name
    elif isinstance(recipe, Mapping):
        data, source = dict(recipe), "<recipe>"
    else:
        data, source = load_recipe_dict(recipe), str(recipe)
    if isinstance(overrides, Mapping):
        for path, value in overrides.items():
            set_path(data, str(path), value)
    else:
        data = apply_overrides(data, list(overrides or []))
    return PlatoonParallelEnv(recipe_from_dict(data, source=source), render_mode=render_mode)
