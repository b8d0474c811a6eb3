"""Move dct's loose root modules into packages that show the layers, and rewrite every reference to them.

Usage, from the repository root, on a clean work tree:

    python tools/move_packages.py            # move, rewrite, sort imports; prints what it did
    python tools/move_packages.py --check    # exit 1 when something is still to move or rewrite

It is idempotent: on a tree that is already moved it changes nothing. It works by tables, not by file
lists, so files added since it was written are covered:

1. `git mv` each module of MOVES that still sits at its old place (creating the new packages).
2. Over every tracked text file (dct/, tests/, benchmarks/, docs/, tools/, recipes/, README, Makefile,
   pyproject.toml, mkdocs.yml, .ci/), rewrite dotted names (`dct.evaluate`, `import dct.evaluate`,
   `"dct.evaluate.recorder_options"`, `dct.recipe:Recipe`), file paths (`dct/evaluate.py`) and
   `from dct import seeding` statements.
3. Replace pyproject.toml's layers contract and docs/reference/development.md's map of the house with the
   texts below. When either differs from the text this script was written against (another branch edited
   it), it still replaces it and prints what the other edit was, to port by hand.
4. Sort the imports of every rewritten Python file (`ruff check --select I --fix`).
"""

from __future__ import annotations

import argparse
import difflib
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SELF = Path(__file__).resolve()

# old dotted module -> new dotted module
MOVES = {
    # the core: what every layer may import (the recipe sits above methods, the rest below it)
    "dct.errors": "dct.core.errors",
    "dct.version": "dct.core.version",
    "dct.section": "dct.core.section",
    "dct.textfile": "dct.core.textfile",
    "dct.seeding": "dct.core.seeding",
    "dct.step_arrays": "dct.core.step_arrays",  # record's schemas and scene read it: below the loops
    "dct.recipe": "dct.core.recipe",
    # the leader data beside its bundled csvs
    "dct.leaders": "dct.data.leaders",
    "dct.splits": "dct.data.splits",
    # reads a run's logs into episode traces: it imports analysis, record and registry
    "dct.loaders": "dct.analysis.loaders",
    # what drives episodes
    "dct.env": "dct.loops.env",
    "dct.evaluate": "dct.loops.evaluate",
    "dct.train": "dct.loops.train",
    "dct.checkpoint_evals": "dct.loops.checkpoint_evals",
    "dct.stress": "dct.loops.stress",
    "dct.blackout": "dct.loops.blackout",
    "dct.oracle": "dct.loops.oracle",
    "dct.safeload": "dct.core.safeload",  # from the hardening merge: plain-data YAML/JSON with caps
    "dct.radio_weight": "dct.loops.radio_weight",
    "dct.yardsticks": "dct.loops.yardsticks",
    # checks a recipe against its leader profiles and the platoon's geometry before a loop runs it
    "dct.validate": "dct.loops.validate",
    # the PettingZoo face
    "dct.pettingzoo_env": "dct.interop.pettingzoo",
}

NEW_PACKAGES = {
    "dct.core": "The core every layer may use: errors, the recipe and its sections, seeding, text reading, step arrays.",
    "dct.loops": "What drives episodes: the vector env, evaluate, train, checkpoint evals, stress, oracle, yardsticks.",
    "dct.interop": "Faces for other libraries' APIs: PettingZoo.",
    "dct.data": "Bundled data (NGSIM leader profiles by split, shipped policies) and the modules that read it.",
}

TEXT_SUFFIXES = {".py", ".md", ".toml", ".yaml", ".yml", ".cfg", ".ini", ".txt", ".sh", ".json"}
TEXT_NAMES = {"Makefile", "run"}
SKIP_PREFIXES = ("dct/data/ngsim", "dct/data/policies", "runs/")

_names = "|".join(sorted((m.removeprefix("dct.") for m in MOVES), key=len, reverse=True))
DOTTED = re.compile(rf"(?<![\w.])dct\.({_names})\b(?![\w-])")
PATHS = re.compile(rf"(?<![\w.-])(?<![\w-]/)dct/({_names})\.py\b")
FROM_DCT = re.compile(
    r"^(?P<indent>[ \t]*)from dct import (?P<names>[^()\n#]+?)(?P<comment>[ \t]*#.*)?$", re.M
)


def rewrite_text(text: str) -> str:
    """Every reference to a moved module, rewritten to its new place."""

    def dotted(m: re.Match) -> str:
        return MOVES["dct." + m.group(1)]

    def path(m: re.Match) -> str:
        return MOVES["dct." + m.group(1)].replace(".", "/") + ".py"

    def from_dct(m: re.Match) -> str:
        groups: dict[str, list[str]] = {}
        for item in (s.strip() for s in m.group("names").split(",")):
            if not item:
                continue
            name = item.split(" as ")[0].strip()
            new = MOVES.get(f"dct.{name}")
            parent, _, leaf = new.rpartition(".") if new else ("dct", "", name)
            groups.setdefault(parent, []).append(item.replace(name, leaf, 1) if new else item)
        if list(groups) == ["dct"]:
            return m.group(0)
        comment = m.group("comment") or ""
        lines = [f"{m.group('indent')}from {p} import {', '.join(items)}" for p, items in groups.items()]
        lines[0] += comment
        return "\n".join(lines)

    text = FROM_DCT.sub(from_dct, text)
    text = DOTTED.sub(dotted, text)
    return PATHS.sub(path, text)


def tracked_text_files() -> list[Path]:
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    files = []
    for rel in filter(None, out.decode().split("\0")):
        p = ROOT / rel
        if p.resolve() == SELF or rel.startswith(SKIP_PREFIXES) or not p.is_file():
            continue
        if p.suffix in TEXT_SUFFIXES or p.name in TEXT_NAMES:
            files.append(p)
    return files


def git(*args: str) -> None:
    subprocess.run(["git", *args], cwd=ROOT, check=True)


def module_path(dotted: str) -> Path:
    return ROOT / (dotted.replace(".", "/") + ".py")


def move_modules(dry: bool) -> list[str]:
    done = []
    for package, doc in NEW_PACKAGES.items():
        init = ROOT / package.replace(".", "/") / "__init__.py"
        if not init.exists():
            done.append(f"create {init.relative_to(ROOT)}")
            if not dry:
                init.parent.mkdir(parents=True, exist_ok=True)
                init.write_text(f'"""{doc}"""\n')
                git("add", str(init.relative_to(ROOT)))
    for old, new in MOVES.items():
        src, dst = module_path(old), module_path(new)
        if not src.exists():
            continue
        if dst.exists():
            sys.exit(f"both {src.relative_to(ROOT)} and {dst.relative_to(ROOT)} exist: merge them by hand")
        done.append(f"git mv {src.relative_to(ROOT)} {dst.relative_to(ROOT)}")
        if not dry:
            git("mv", str(src.relative_to(ROOT)), str(dst.relative_to(ROOT)))
    return done


# --- the two texts that are replaced whole ---------------------------------------------------------------

LINTER_START = "# The layers of DESIGN.md section 2"
LINTER_OLD = """# The layers of DESIGN.md section 2, highest first; a module imports only from its own layer or below, and
# grimp counts imports inside functions too (`python -m tests.import_graph` counts the cycles: 0).
# `|` separates independent siblings (neither imports the other), `:` siblings that may import each other.
# Where the code's order differs from DESIGN.md's, and why:
# - methods sits at the bottom, under recipe, not above agents: a recipe's `algo` section is the union of
#   the registry's config classes, and the registry names its builders as "module:attribute" strings that
#   it imports only when a method is built, so it depends on nothing above the core.
# - validate sits above data and platoon, not in core: it checks a recipe against its leader profiles and
#   the platoon's start geometry.
# - loaders sits with analysis, not with data: it reads a run's logs into episode traces and metrics (the
#   leader data is `leaders` and `splits`), and analysis' checkpoint curve reads runs through it.
# - channel sits above record / registry / analysis only in that nothing there needs it; the simulators sit
#   above the channel, whose interface (channel.base.Background) they report their background traffic in.
# - agents sit below controllers: controllers.factory builds a trained run's policy controller.
# - the loops (env, evaluate, stress, checkpoint_evals, train) are one layer of siblings at dct's root.
# - pettingzoo_env is the interop face; dct's root package (its lazy `make_env`) and __main__ stay unlisted:
#   a layer names a module with everything under it, and the root holds the whole package.
[tool.importlinter]
root_package = "dct"

[[tool.importlinter.contracts]]
name = "dct layers (DESIGN.md section 2)"
type = "layers"
layers = [
    "dct.cli",
    "dct.report",
    "dct.sweep | dct.tune | dct.yardsticks",
    "dct.policies | dct.export | dct.pettingzoo_env",
    "dct.train : dct.checkpoint_evals : dct.stress : dct.oracle : dct.evaluate : dct.env",
    "dct.controllers",
    "dct.agents",
    "dct.sim",
    "dct.channel",
    "dct.analysis : dct.loaders",
    "dct.registry",
    "dct.record",
    "dct.validate",
    "dct.platoon",
    "dct.leaders : dct.splits",
    "dct.recipe",
    "dct.methods",
    "dct.section | dct.textfile | dct.seeding | dct.step_arrays",
    "dct.errors | dct.version",
]"""

# main after the regimes merge: blackout and radio_weight joined the loops layer
LINTER_OLD_MAIN = """# The layers of DESIGN.md section 2, highest first; a module imports only from its own layer or below, and
# grimp counts imports inside functions too (`python -m tests.import_graph` counts the cycles: 0).
# `|` separates independent siblings (neither imports the other), `:` siblings that may import each other.
# Where the code's order differs from DESIGN.md's, and why:
# - methods sits at the bottom, under recipe, not above agents: a recipe's `algo` section is the union of
#   the registry's config classes, and the registry names its builders as "module:attribute" strings that
#   it imports only when a method is built, so it depends on nothing above the core.
# - validate sits above data and platoon, not in core: it checks a recipe against its leader profiles and
#   the platoon's start geometry.
# - loaders sits with analysis, not with data: it reads a run's logs into episode traces and metrics (the
#   leader data is `leaders` and `splits`), and analysis' checkpoint curve reads runs through it.
# - channel sits above record / registry / analysis only in that nothing there needs it; the simulators sit
#   above the channel, whose interface (channel.base.Background) they report their background traffic in.
# - agents sit below controllers: controllers.factory builds a trained run's policy controller.
# - the loops (env, evaluate, stress, checkpoint_evals, train) are one layer of siblings at dct's root.
# - pettingzoo_env is the interop face; dct's root package (its lazy `make_env`) and __main__ stay unlisted:
#   a layer names a module with everything under it, and the root holds the whole package.
[tool.importlinter]
root_package = "dct"

[[tool.importlinter.contracts]]
name = "dct layers (DESIGN.md section 2)"
type = "layers"
layers = [
    "dct.cli",
    "dct.report",
    "dct.sweep | dct.tune | dct.yardsticks",
    "dct.policies | dct.export | dct.pettingzoo_env",
    "dct.train : dct.checkpoint_evals : dct.stress : dct.blackout : dct.radio_weight : dct.oracle : dct.evaluate : dct.env",
    "dct.controllers",
    "dct.agents",
    "dct.sim",
    "dct.channel",
    "dct.analysis : dct.loaders",
    "dct.registry",
    "dct.record",
    "dct.validate",
    "dct.platoon",
    "dct.leaders : dct.splits",
    "dct.recipe",
    "dct.methods",
    "dct.section | dct.textfile | dct.seeding | dct.step_arrays",
    "dct.errors | dct.version",
]"""

LINTER_NEW = """# The layers of DESIGN.md section 2, highest first; a module imports only from its own layer or below, and
# grimp counts imports inside functions too (`python -m tests.import_graph` counts the cycles: 0).
# `|` separates independent siblings (neither imports the other), `:` siblings that may import each other.
# Each layer is a package, except in the core, whose modules straddle the registry. Where the code's order
# differs from DESIGN.md's, and why:
# - methods sits in the core, under the recipe, not above agents: a recipe's `algo` section is the union
#   of the registry's config classes, and the registry names its builders as "module:attribute" strings
#   that it imports only when a method is built, so it depends on nothing above core.section. So the core
#   is listed module by module: core.recipe above methods, the rest below.
# - channel sits above record / registry / analysis only in that nothing there needs it; the simulators sit
#   above the channel, whose interface (channel.base.Background) they report their background traffic in.
# - agents sit below controllers: controllers.factory builds a trained run's policy controller.
# - the loops sit above policies and export, not below: the yardsticks loop evaluates shipped policies
#   beside classical controllers, and neither policies nor export drives an episode. loops.validate (a
#   recipe checked against its leader profiles and the platoon's geometry) is there, not in the core,
#   because it reads data and platoon; analysis.loaders (a run's logs as episode traces) is in analysis,
#   not in data, because it reads record and registry.
# - interop (the PettingZoo face) wraps the vector env, so it sits above the loops.
# - dct's root package (its lazy `make_env`) and __main__ stay unlisted: a layer names a module with
#   everything under it, and the root holds the whole package.
[tool.importlinter]
root_package = "dct"

[[tool.importlinter.contracts]]
name = "dct layers (DESIGN.md section 2)"
type = "layers"
layers = [
    "dct.cli",
    "dct.report",
    "dct.sweep | dct.tune | dct.interop",
    "dct.loops",
    "dct.policies | dct.export",
    "dct.controllers",
    "dct.agents",
    "dct.sim",
    "dct.channel",
    "dct.analysis",
    "dct.registry",
    "dct.record",
    "dct.platoon",
    "dct.data",
    "dct.core.recipe",
    "dct.methods",
    "dct.core.section | dct.core.textfile | dct.core.seeding | dct.core.step_arrays | dct.core.safeload",
    "dct.core.errors | dct.core.version",
]"""

MAP_START = "**Map of the house.**"
MAP_END = "Adding a method:"
MAP_OLD = """**Map of the house.** Data flows one way: leader profile + controllers -> simulator -> V2V channel ->
observations -> controllers / agents -> actions -> simulator, every step to the recorder, analysis from
the log. A module imports only from its own layer or below; the layers, lowest first, as pyproject.toml's
import-linter contract states and CI checks them (with why the order differs from DESIGN.md's):

```
errors, version ─▶ section, textfile, seeding, step_arrays ─▶ methods ─▶ recipe ─▶ leaders, splits ─▶ platoon
─▶ validate ─▶ record ─▶ registry ─▶ analysis, loaders ─▶ channel ─▶ sim ─▶ agents ─▶ controllers
─▶ env, evaluate, stress, checkpoint_evals, train ─▶ policies | export | pettingzoo_env ─▶ sweep | tune ─▶ report ─▶ cli
```

`controllers/factory.py` builds classical and trained-run controllers; `policies/load.py` a shipped
policy's. Analysis is below the loops: `evaluate` computes `metrics.json` with `analysis.metrics`. Report
tables, figures and the demo ask `methods.py` which method is which (`paper_table`, `proposed`,
`yardstick`); no other module names a method (`tests/test_house.py`).

| folder / module | owns |
|---|---|
| `dct/recipe.py`, `dct/section.py` | the recipe's pydantic sections, strict YAML, `--set` overrides |
| `dct/methods.py` | the method registry: name → label, config class, learns, builder, flags (`with_delay`, `gate`, `uses_prior`, `deterministic`, `paper_table`, `proposed`, `yardstick`), the paper's reported numbers; the recipe's `algo` union derives from it |
| `dct/platoon/` | physics (eq. 1-4: `dynamics.py`, the one CTHP gap and eq. 4 function), reward, `Observation`, the eq. 17 `FeatureBuilder` and `features_for(recipe)`, the one features contract |
| `dct/sim/` | who moves the vehicles: numpy twin or SUMO (`factory.make_simulator`); `replay.py`: a log as SUMO replay files |
| `dct/channel/` | V2V models (ideal, abstract, cv2x), impairments, the mailbox of held samples |
| `dct/env.py`, `dct/step_arrays.py` | the vector env: sim + channel + reward per step, `StepArrays` out |
| `dct/controllers/` | classical controllers (numpy) and `factory.build_controller`, the one factory for classical and trained controllers |
| `dct/agents/` | torch only: `backbone.py` (act, store, buffer, checkpoints), `masac.py`, `causal.py`, one file per method, nets |
| `dct/policies/` | shipped policies: the folder format (`bundle.py`), the package's catalog, `export.py` (a run's checkpoint as one), `compat.py` (does a recipe fit it), `load.py` (the recipe it runs on, its controller) |
| `dct/record/` | MCAP writer/reader, schemas, `scene.py` (the 3D scene, foxglove-sdk types), `sidecar.py` (`dct scene`), `checkpoint.py` (learner checkpoints as attachments) |
| `dct/analysis/` | pure metrics, episodes from logs, plots, heatmaps, comparisons; `figures.py` saves in the suffix's format |
| `dct/export/` | `dct export`: tidy step/episode tables (parquet, csv) and TensorBoard scalars |
| `dct/evaluate.py`, `dct/train.py` | the eval and train loops (they write runs; analysis computes their metrics); `dct/checkpoint_evals.py`: which checkpoints, one eval run each (`analysis/checkpoint_curve.py` reads them back) |
| `dct/registry/` | the runs/ folders: atomic writes, ids, prefix lookup, liveness, `Run`, and `lifecycle.run_lifecycle`, the one lifecycle of a run being written (status, error, cleanups, heartbeat, finish) that train, evaluate and tune use |
| `dct/sweep/`, `dct/report/` | sweeps (spec, cells, local/Ray backends, resume) and Markdown/PNG reports, one module per job |
| `dct/pettingzoo_env.py` | the per-agent PettingZoo face over one platoon, `dct.make_env` |
| `dct/cli/` | typer commands, progress bars, tables, `demo.py` (`make demo`) |

"""

MAP_NEW = """**Map of the house.** Data flows one way: leader profile + controllers -> simulator -> V2V channel ->
observations -> controllers / agents -> actions -> simulator, every step to the recorder, analysis from
the log. A module imports only from its own layer or below; the layers, lowest first, as pyproject.toml's
import-linter contract states and CI checks them (with why the order differs from DESIGN.md's). Each
layer is a package, except the core, listed module by module because the method registry sits inside it:

```
core (errors, version ─▶ section, textfile, seeding, safeload, step_arrays) ─▶ methods ─▶ core.recipe ─▶ data
─▶ platoon ─▶ record ─▶ registry ─▶ analysis ─▶ channel ─▶ sim ─▶ agents ─▶ controllers
─▶ policies | export ─▶ loops ─▶ sweep | tune | interop ─▶ report ─▶ cli
```

`controllers/factory.py` builds classical and trained-run controllers; `policies/load.py` a shipped
policy's. Analysis is below the loops: `loops.evaluate` computes `metrics.json` with `analysis.metrics`.
The loops sit above the shipped policies, which the yardsticks loop evaluates. Report tables, figures
and the demo ask `methods.py` which method is which (`paper_table`, `proposed`, `yardstick`); no other
module names a method (`tests/test_house.py`). Only `__init__.py` (the public API: `dct.make_env`,
`dct.__version__`), `__main__.py` and `methods.py` sit at `dct/`'s root (`tests/test_house.py` checks
this table against the tree).

| folder / module | owns |
|---|---|
| `dct/core/` | what every layer may use: `errors.py` (the `DctError` family), `recipe.py` and `section.py` (the recipe's pydantic sections, strict YAML, `--set` overrides), `seeding.py`, `textfile.py`, `safeload.py` (YAML/JSON as plain data, with size and depth caps), `step_arrays.py` (`StepArrays`, one step of every env), `version.py` |
| `dct/methods.py` | the method registry: name → label, config class, learns, builder, flags (`with_delay`, `gate`, `uses_prior`, `deterministic`, `paper_table`, `proposed`, `yardstick`), the paper's reported numbers; the recipe's `algo` union derives from it |
| `dct/data/` | the bundled NGSIM leader profiles by split and the shipped policies (package data); `leaders.py` (profiles: bundled, synthetic, stress), `splits.py` (train/test) |
| `dct/platoon/` | physics (eq. 1-4: `dynamics.py`, the one CTHP gap and eq. 4 function), reward, `Observation`, the eq. 17 `FeatureBuilder` and `features_for(recipe)`, the one features contract |
| `dct/sim/` | who moves the vehicles: numpy twin or SUMO (`factory.make_simulator`); `replay.py`: a log as SUMO replay files |
| `dct/channel/` | V2V models (ideal, abstract, cv2x), impairments, the mailbox of held samples |
| `dct/controllers/` | classical controllers (numpy) and `factory.build_controller`, the one factory for classical and trained controllers |
| `dct/agents/` | torch only: `backbone.py` (act, store, buffer, checkpoints), `masac.py`, `causal.py`, one file per method, nets |
| `dct/policies/` | shipped policies: the folder format (`bundle.py`), the package's catalog, `export.py` (a run's checkpoint as one), `compat.py` (does a recipe fit it), `load.py` (the recipe it runs on, its controller) |
| `dct/record/` | MCAP writer/reader, schemas, `scene.py` (the 3D scene, foxglove-sdk types), `sidecar.py` (`dct scene`), `checkpoint.py` (learner checkpoints as attachments) |
| `dct/analysis/` | pure metrics, episodes from logs (`loaders.py`: a run's logs as traces), plots, heatmaps, comparisons; `figures.py` saves in the suffix's format |
| `dct/export/` | `dct export`: tidy step/episode tables (parquet, csv) and TensorBoard scalars |
| `dct/loops/` | what drives episodes: `env.py` (the vector env: sim + channel + reward per step, `StepArrays` out), `evaluate.py` and `train.py` (they write runs; analysis computes their metrics), `checkpoint_evals.py` (which checkpoints, one eval run each; `analysis/checkpoint_curve.py` reads them back), `stress.py`, `blackout.py`, `radio_weight.py`, `oracle.py`, `yardsticks.py`, `validate.py` (a recipe against its profiles and the road) |
| `dct/registry/` | the runs/ folders: atomic writes, ids, prefix lookup, liveness, `Run`, and `lifecycle.run_lifecycle`, the one lifecycle of a run being written (status, error, cleanups, heartbeat, finish) that train, evaluate and tune use |
| `dct/sweep/` | sweeps: spec, cells, local/Ray backends, resume |
| `dct/tune/` | hyperparameter studies (optuna) |
| `dct/interop/` | faces for other libraries: `pettingzoo.py`, the per-agent PettingZoo face over one platoon, `dct.make_env` |
| `dct/report/` | Markdown/PNG reports, one module per job |
| `dct/cli/` | typer commands, progress bars, tables, `demo.py` (`make demo`) |

"""


def existing_layers(text: str) -> str:
    """`text` with the layer names of modules absent from the tree dropped (a table entry for a module that
    a branch not yet merged brings)."""

    def keep(m: re.Match) -> str:
        sep = " : " if ":" in m.group(1) else " | "
        names = [n.strip() for n in re.split(r"[|:]", m.group(1))]
        names = [n for n in names if module_exists(n)]
        return f'    "{sep.join(names)}",\n' if names else ""

    return re.sub(r'^    "([^"]+)",\n', keep, text, flags=re.M)


def module_exists(dotted: str) -> bool:
    base = ROOT / dotted.replace(".", "/")
    return (base / "__init__.py").exists() or base.with_suffix(".py").exists()


def replace_region(
    path: Path, start: str, end: str | None, olds: tuple[str, ...], new: str, dry: bool
) -> list[str]:
    """Replace the text from `start` up to `end` (or `new`'s length of lines) with `new`."""
    if not path.exists():
        return [f"warning: {path.relative_to(ROOT)} is missing, nothing replaced"]
    text = path.read_text(encoding="utf-8")
    i = text.find(start)
    if i < 0:
        return [
            f"warning: {path.relative_to(ROOT)} has no {start!r}: its text is not replaced, edit it by hand"
        ]
    if end is None:  # up to the closing bracket of the layers list
        j = text.find("\n]", text.find("layers = [", i))
        j = j + 2 if j >= 0 else -1
    else:
        j = text.find(end, i)
    if j < 0:
        return [f"warning: {path.relative_to(ROOT)}: no end of the region after {start!r}, not replaced"]
    current = text[i:j]
    if current == new:
        return []
    notes = [f"replace {path.relative_to(ROOT)}: {start!r}"]
    if current not in {t for old in olds for t in (old, rewrite_text(old))}:
        diff = difflib.unified_diff(
            rewrite_text(olds[-1]).splitlines(), current.splitlines(), "expected", "found", lineterm=""
        )
        notes.append(
            f"warning: {path.relative_to(ROOT)} was edited since this script was written; the edit is "
            "replaced too, port it into the new text by hand:\n" + "\n".join(diff)
        )
    if not dry:
        path.write_text(text[:i] + new + text[j:], encoding="utf-8")
    return notes


def check_layers_known() -> None:
    """Stop before changing anything when the contract names a module the new contract does not cover."""
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    i = text.find("layers = [")
    if i < 0:
        return
    block = text[i : text.find("\n]", i)]
    current = {n.strip() for line in re.findall(r'"([^"]+)"', block) for n in re.split(r"[|:]", line)}
    new = {n.strip() for line in re.findall(r'"([^"]+)"', LINTER_NEW) for n in re.split(r"[|:]", line)}
    covered = new | set(MOVES)
    unknown = sorted(n for n in current if n not in covered and not any(n.startswith(c + ".") for c in new))
    if unknown:
        sys.exit(
            f"pyproject.toml's layers name {unknown}, which this script does not place: add them to "
            "MOVES or LINTER_NEW first"
        )


ROOT_KEEPS = {"__init__", "__main__", "methods"}


def unplaced() -> list[str]:
    """Warnings for what this script's tables do not cover: root modules it leaves, packages the layers
    contract does not name."""
    notes = []
    for p in sorted((ROOT / "dct").glob("*.py")):
        if p.stem not in ROOT_KEEPS and f"dct.{p.stem}" not in MOVES:
            notes.append(
                f"warning: dct/{p.name} stays at the root: add it to MOVES (tests/test_house.py "
                "allows 4 root modules) and to the map of the house"
            )
    moved = {m.removeprefix("dct.") for m in MOVES}
    for f in tracked_text_files():
        if f.suffix != ".py" or not f.exists():
            continue
        for block in re.findall(r"from dct import \(([^)]*)\)", f.read_text(encoding="utf-8")):
            names = {n.strip().split(" as ")[0] for n in block.replace("\n", ",").split(",")}
            if names & moved:
                notes.append(
                    f"warning: {f.relative_to(ROOT)}: a parenthesised `from dct import (...)` "
                    f"names moved modules {sorted(names & moved)}: rewrite it by hand"
                )
    layered = {n.strip() for line in re.findall(r'"([^"]+)"', LINTER_NEW) for n in re.split(r"[|:]", line)}
    for p in sorted((ROOT / "dct").iterdir()):
        name = f"dct.{p.name}"
        if (
            (p / "__init__.py").exists()
            and name not in layered
            and not any(n.startswith(name + ".") for n in layered)
        ):
            notes.append(f"warning: package {name} is in no layer of LINTER_NEW (pyproject.toml)")
    return notes


def sort_imports(files: list[Path]) -> list[str]:
    py = [str(f.relative_to(ROOT)) for f in files if f.suffix == ".py"]
    if not py:
        return []
    ruff = shutil.which("ruff", path=str(Path(sys.executable).parent)) or shutil.which("ruff")
    if ruff is None:
        return ["warning: ruff not found: run `ruff check --select I --fix` on the rewritten files"]
    subprocess.run([ruff, "check", "--quiet", "--select", "I", "--fix", *py], cwd=ROOT, check=False)
    return [f"sorted imports in {len(py)} file(s)"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if anything is to do")
    args = parser.parse_args(argv)
    dry = args.check
    check_layers_known()
    notes = move_modules(dry)
    changed = []
    for f in tracked_text_files():
        if not f.exists():  # moved away in this run (a dry run) or deleted
            continue
        text = f.read_text(encoding="utf-8", errors="surrogateescape")
        new = rewrite_text(text)
        if new != text:
            changed.append(f)
            if not dry:
                f.write_text(new, encoding="utf-8", errors="surrogateescape")
    notes += [f"rewrite {f.relative_to(ROOT)}" for f in changed]
    notes += replace_region(
        ROOT / "pyproject.toml",
        LINTER_START,
        None,
        (LINTER_OLD, LINTER_OLD_MAIN),
        existing_layers(LINTER_NEW),
        dry,
    )
    notes += replace_region(
        ROOT / "docs/reference/development.md", MAP_START, MAP_END, (MAP_OLD,), MAP_NEW, dry
    )
    if not dry:
        notes += sort_imports(changed)
    notes += unplaced()
    print("\n".join(notes) if notes else "nothing to do: the tree is already moved")
    return 1 if dry and notes else 0


if __name__ == "__main__":
    sys.exit(main())
