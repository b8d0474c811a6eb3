"""What a run is called wherever a user sees it: its method's label and the settings that tell it apart.

A registry method goes by its registry label (`DCT-MARL`), a plugin by its entry-point name or, named as
`module:Class`, by its class name. The salient settings follow: for a learning method its training seed
and steps (the checkpoint an eval ran), then the channel model. The recipe name is a column (or a
distinguishing suffix) of its own. Light on purpose: `dct runs` labels every row without numpy.
"""

from __future__ import annotations

from collections.abc import Sequence

from dct.methods import METHODS


def method_label(name: str | None) -> str:
    """The printed name of a method: the registry label, a plugin's entry-point name or class name."""
    if not name:
        return "?"
    if name in METHODS:
        return METHODS[name].label
    _, sep, attr = name.partition(":")
    return attr.rsplit(".", 1)[-1] if sep and attr else name


def steps_text(steps: int) -> str:
    """100000 -> `100k steps`, 1000000 -> `1M steps`, 12345 -> `12,345 steps`."""
    if steps and steps % 1_000_000 == 0:
        return f"{steps // 1_000_000}M steps"
    if steps and steps % 1000 == 0:
        return f"{steps // 1000}k steps"
    return f"{steps:,} steps"


def method_title(name: str | None, settings: dict | None) -> str:
    """`DCT-MARL, seed 0, 100k steps, abstract`; `PATH CACC, cv2x` (the seed and steps of a method that
    does not learn say nothing about it)."""
    settings = settings or {}
    parts = [method_label(name)]
    if name in METHODS and METHODS[name].learns:
        if settings.get("seed") is not None:
            parts.append(f"seed {settings['seed']}")
        if settings.get("train_steps") is not None:
            parts.append(steps_text(int(settings["train_steps"])))
    if settings.get("channel"):
        parts.append(str(settings["channel"]))
    return ", ".join(parts)


def run_title(run) -> str:
    """method_title of a registry Run (its run.json and resolved.yaml)."""
    from dct.registry import run_method, run_settings

    return method_title(run_method(run.dir, run.info), run_settings(run.dir, run.info))


def unique_titles(runs: Sequence) -> list[str]:
    """run_title of each run, made unique: runs sharing a title get their recipe name appended where it
    tells them apart, then the end of their id (figure legends and per-run tables)."""
    titles = [run_title(r) for r in runs]
    for with_recipe in (True, False):
        for title in set(titles):
            same = [k for k, t in enumerate(titles) if t == title]
            if len(same) < 2:
                continue
            recipes = {runs[k].info.get("recipe") for k in same}
            for k in same:
                if with_recipe and len(recipes) > 1:
                    titles[k] = f"{title} ({runs[k].info.get('recipe', '?')})"
                elif not with_recipe:
                    titles[k] = f"{title}·{runs[k].id[-6:]}"
    return titles
