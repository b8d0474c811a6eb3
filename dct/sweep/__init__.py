"""Sweeps: a grid of cells (each an ordinary registry run) run by local processes or Ray, with resume.

A sweep file names a base recipe and the axes to vary:

    name: paper                      # slug: sweep ids are <yyyymmdd-hhmmss>-<name>-<6 hex>
    base: ../paper/dct-marl.yaml     # a recipe, relative to the sweep file
    role: tables                     # tables (Tables II/III, figures) | robustness (the loss x delay grid)
    axes:                            # field path -> values; the cells are their cartesian product
      algo: [dct-marl, dwoc]         # `algo` takes method names ({name: X} replaces the section whole)
      seed: [0, 1, 2]                #   or mappings (a whole algo section) or algo_files names
    algo_files:                      # <algo name>-<variant> -> a recipe whose algo section the value means
      acc-tuned: ../paper/tuned/acc.yaml   # (read at creation: sweep.json keeps the section that ran)
    eval_axes:                       # varied at evaluation only: cells that differ only here share
      channel.abstract.loss.p: [0.0, 0.2]   # one training run
    set: {train.total_steps: 200000} # applied to every cell (train and eval) before the axes
    eval_overrides: {channel.model: abstract}  # applied to the evaluation recipe of every cell
    regimes: {short: ../regimes/headway-0.3.yaml}  # with a `regime` axis: each value's recipe is the
                                     #   cell's base instead of `base` (read at creation, kept in sweep.json)
    # with a regime axis an algo_files entry may map regimes to files, `default` for the others (gains
    # tuned per regime; an unknown regime name is refused):
    #   path-cacc-tuned: {short: ../regimes/tuned/headway-0.3.yaml, default: ../tuned/quickstart-path-cacc.yaml}
    algo_set: {d3pg-100k: {train.total_steps: 100000}}  # one algo axis value's own overrides, applied last
    exclude: [{algo: [d3pg-100k], seed: [1, 2]}]  # cells matching every axis of a rule are left out

Paths and values follow the `--set` grammar of every command (dct.core.recipe.set_path). A cell of a
learning method = train (one run per distinct `axes` point) then evaluate the trained policy (one eval
run); a cell of a classical controller = one eval run. Every run is tagged in its run.json
(`tags: {sweep, cell, group, role, axes}`), and runs/sweeps/<sweep-id>/sweep.json lists the cells,
their status and run ids (only the parent process writes it, atomically). The registry is the source of
truth on resume: a cell whose tagged eval run is done counts as done even if sweep.json missed it.
Each cell's recipe is named `<sweep name>-<algo name>` (`<sweep name>-acc-tuned` for an algo_files value;
`<sweep name>-<regime>-<algo name>` with a regime axis). `dct sweep FILE --dry-run` validates and lists the cells.
sweep.json's spec also records, per algo_files entry read from a file and per regime, where its gains come
from (`algo_origins`: the file, its recipe's name, whether `dct tune` wrote it and on which setting, and
whether that setting is the regime's own), so a report can say "tuned on this regime" or "paper-tuned gains".

Modules: spec (the file), cells (the grid), store (sweep.json), reconcile (against the registry), create
(a new sweep), jobs, worker (the child side), backends (local / Ray), scheduler (the parent loop), runner (run_sweep);
for Ray cells on other machines: node (a cell's registry on its node), shipping (a run folder as a stream
of file operations), home (the driver side: inputs out, shipped runs into the registry).
"""

from dct.sweep.cells import Cell, cell_recipes, comparable_recipe, expand_cells, validate_cells
from dct.sweep.create import create_sweep
from dct.sweep.display import NullDisplay, SweepDisplay
from dct.sweep.reconcile import adopt_finished, link_training, reconcile
from dct.sweep.runner import run_sweep
from dct.sweep.scheduler import STOP_GRACE_S
from dct.sweep.spec import SweepSpec, cell_key, format_value, load_sweep_file
from dct.sweep.store import (
    SWEEPS_SUBDIR,
    SweepNotFound,
    SweepState,
    find_sweep_dir,
    list_sweeps,
    open_sweep,
    sweeps_dir,
)
from dct.sweep.worker import build_controller, run_job

__all__ = [
    "STOP_GRACE_S", "SWEEPS_SUBDIR", "Cell", "NullDisplay", "SweepDisplay", "SweepNotFound", "SweepSpec",
    "SweepState", "adopt_finished", "build_controller", "cell_key", "cell_recipes", "comparable_recipe", "create_sweep",
    "expand_cells", "find_sweep_dir", "format_value", "link_training", "list_sweeps", "load_sweep_file",
    "open_sweep", "reconcile", "run_job", "run_sweep", "sweeps_dir", "validate_cells",
]  # fmt: skip
