"""Named splits of the bundled leader profiles: `train` (the paper's six NGSIM I-80 leaders), `test` (42 more)."""

from __future__ import annotations

from functools import cache
from importlib import resources
from pathlib import Path

SPLIT_FOLDERS: dict[str, str] = {"train": "ngsim", "test": "ngsim-test"}  # split -> folder under dct/data
TEST_SPLIT = "test"
CUSTOM = "custom"  # a CSV path or a synthetic profile: in no bundled split


@cache
def split_profiles(split: str) -> tuple[str, ...]:
    """Names of the bundled profiles of a split, sorted."""
    folder = resources.files("dct.data") / SPLIT_FOLDERS[split]
    return tuple(sorted(p.name[:-4] for p in folder.iterdir() if p.name.endswith(".csv")))


def bundled_split(name: str) -> str | None:
    """The split a bundled profile name belongs to, None when it is not bundled."""
    return next((s for s in SPLIT_FOLDERS if name in split_profiles(s)), None)


def split_of(profile: str | None) -> str:
    """The split an episode's profile belongs to: a bundled split by name (a CSV path by its file stem,
    so a copy of a test file is still test data), `custom` otherwise."""
    if not profile:
        return CUSTOM
    return bundled_split(profile) or bundled_split(Path(profile).stem) or CUSTOM


def bundled_file(name: str):
    """The packaged CSV of a bundled profile (a Traversable; open with importlib.resources.as_file)."""
    return resources.files("dct.data") / SPLIT_FOLDERS[bundled_split(name)] / f"{name}.csv"


def eval_refs(profiles: list[str], splits: list[str]) -> list[str]:
    """The eval set: `profiles` in order, then every profile of each named split not already listed."""
    refs = list(profiles)
    for split in splits:
        refs += [n for n in split_profiles(split) if n not in refs]
    return refs


TEST_WINDOW_STEPS = 500  # every test-split leader holds at least 501 samples (50 s); README there


def eval_window_steps(ref: str, window_steps: int) -> int:
    """The steps an eval episode of `ref` lasts: the test split's leaders are 50-59 s long, so theirs is
    TEST_WINDOW_STEPS at most, whether the split or the recipe's eval.profiles names them."""
    return min(window_steps, TEST_WINDOW_STEPS) if split_of(ref) == TEST_SPLIT else window_steps


def test_split_refs(refs: list[str]) -> list[str]:
    """The refs (names or paths) that are test-split profiles (what training must refuse)."""
    return [r for r in refs if split_of(r) == TEST_SPLIT]
