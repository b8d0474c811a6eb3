"""The experiment registry: run folders under runs/ and the primitives every registry entry (run or
sweep) is built on: atomic writes, one clock, id allocation, prefix lookup, process liveness."""

from dct.registry.atomic import write_bytes_atomic, write_json_atomic, write_text_atomic
from dct.registry.clock import iso, now_iso, now_utc, parse_iso
from dct.registry.ids import create_entry_dir, ensure_root, is_plain_name, new_id
from dct.registry.liveness import (
    LOCK_FILE,
    RunLock,
    RunLocked,
    acquire_run_lock,
    lock_state,
    pid_alive,
    this_process,
)
from dct.registry.lookup import find_entry
from dct.registry.provenance import git_state, package_versions
from dct.registry.runs import (
    HEARTBEAT_S,
    STALE_AFTER_S,
    STATUSES,
    Run,
    RunKind,
    create_run,
    default_runs_dir,
    effective_status,
    find_run,
    info_problem,
    list_runs,
    new_run_id,
    read_info,
    run_damage,
    run_method,
    run_settings,
)

__all__ = [
    "HEARTBEAT_S", "LOCK_FILE", "Run", "RunKind", "RunLock", "RunLocked", "STALE_AFTER_S", "STATUSES",
    "acquire_run_lock", "create_entry_dir", "create_run", "default_runs_dir", "effective_status",
    "ensure_root", "find_entry", "find_run", "git_state", "info_problem", "is_plain_name", "iso", "list_runs",
    "lock_state", "new_id", "new_run_id", "now_iso", "now_utc", "package_versions", "parse_iso", "pid_alive",
    "read_info", "run_damage", "run_method", "run_settings", "this_process", "write_bytes_atomic", "write_json_atomic", "write_text_atomic",
]  # fmt: skip
