"""What a run in the registry is: its kind and the status its run.json records, and the statuses `dct runs`
derives beside them. The one place these names live; a module that imports nothing, so that building `dct
runs --help` offers them without loading the registry (which loads YAML, hashing and sockets)."""

from __future__ import annotations

RUN_KINDS: tuple[str, ...] = ("train", "eval")
RUN_STATUSES: tuple[str, ...] = ("running", "done", "failed", "interrupted")
# stale: 'running' but nobody writes it any more; damaged, corrupt: what is wrong with its folder or run.json
DERIVED_STATUSES: tuple[str, ...] = ("stale", "damaged", "corrupt")
