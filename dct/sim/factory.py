"""The simulator the recipe names: the numpy twin, or SUMO (imported only when asked for)."""

from __future__ import annotations

from dct.sim.numpy_backend import NumpySimulator


def make_simulator(recipe, n_envs: int, seed: int, kernel: str = "numpy"):
    """sim.backend numpy -> NumpySimulator (its step compiled under the resolved sim.kernel numba);
    sumo -> SumoSimulator (libsumo), whatever the kernel."""
    if recipe.sim.backend == "sumo":
        from dct.sim.sumo_backend import SumoSimulator

        return SumoSimulator(recipe, n_envs, seed, fcd_path=recipe.sim.sumo.fcd_path)
    return NumpySimulator(recipe.platoon, n_envs, kernel)
