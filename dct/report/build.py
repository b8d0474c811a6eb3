"""The report as a whole: the header, then every section in order; write_report saves it."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from dct.core.errors import DctError
from dct.registry import now_utc, write_bytes_atomic, write_text_atomic
from dct.report.budget import budget_section
from dct.report.curves import reward_section
from dct.report.fair import fair_section
from dct.report.figure_sections import comparison_section, heatmap_section, traces_section
from dct.report.regimes import is_regime_sweep
from dct.report.robustness import robustness_section
from dct.report.rows import ReportInputs, gather
from dct.report.seed_stats import seed_section
from dct.report.stress import stress_section
from dct.report.tables import appendix_section, per_run, tables_section, wins_section
from dct.report.timing import decision_section
from dct.sweep import adopt_finished, open_sweep

SECTIONS = (fair_section, budget_section, tables_section, seed_section, wins_section, comparison_section, reward_section, traces_section,
            heatmap_section, decision_section, robustness_section, stress_section, appendix_section)  # fmt: skip


def header(inputs: ReportInputs, command: str | None) -> list[str]:
    """Title, the commands that produced the report, and how to read its numbers."""
    md = ["# DCT-MARL reproduction: results", ""]
    md += ["Produced by these commands (in order):", "", "```"]
    for state in inputs.states:
        md += state.data.get("commands") or [f"dct sweep {state.data.get('sweep_file')}"]
    md += [command or f"dct report {' '.join(s.id for s in inputs.states)} --out {inputs.out_dir}", "```", ""]
    md += [f"Generated {now_utc():%Y-%m-%d %H:%M} UTC from the runs' log.mcap files with the functions "
           "`dct compare` uses. The fair comparison and the seed-level sections reduce each seed to its mean "
           "over episodes first and give the mean over seeds with a 95 % stratified bootstrap CI; the paper's "
           "tables, the wins-and-losses list and the appendix pool seeds × eval episodes (mean ± 95 % "
           "Student-t CI). A method without finished cells reads \"not run\".", ""]  # fmt: skip
    return md


def build_report(sweep_ids: Sequence[str], runs_dir: str | Path, out_dir: str | Path,
                 command: str | None = None, stress: bool = False) -> tuple[str, dict]:  # fmt: skip
    """The report's Markdown and the data behind its tables (row label -> pooled run_metrics, and
    per-run labels -> run_metrics), writing the PNGs into out_dir; `stress` adds the stress-suite table
    (it evaluates every method again, so it takes longer)."""
    runs_dir, out_dir = Path(runs_dir), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if not sweep_ids:
        raise DctError("give at least one sweep id")
    states = [open_sweep(runs_dir, sid) for sid in sweep_ids]
    for state in states:  # what finished counts, even where sweep.json missed it
        adopt_finished(state, runs_dir)
    if any(is_regime_sweep(s) for s in states):
        return regime_page(states, runs_dir, out_dir, command)
    inputs = gather(states, runs_dir, out_dir, stress)
    md = header(inputs, command)
    for section in SECTIONS:
        md += section(inputs)
    data = {"rows": {r.label: r.metrics for r in inputs.rows}, "per_run": dict(per_run(inputs)),
            "profile": inputs.profile, "fair": inputs.fair,
            "log_damage": [str(d) for d in inputs.damage]}  # fmt: skip
    return "\n".join(md).rstrip() + "\n", data


def regime_page(states, runs_dir: Path, out_dir: Path, command: str | None) -> tuple[str, dict]:
    """A regime sweep's page (dct.report.regimes) and its records; gap_to_bound.png is written into out_dir."""
    from dct.analysis.bound import TEST
    from dct.report.regimes import budget_lines, records_json, regime_report, render_figure, render_markdown

    skipped: list[str] = []
    report = regime_report(states, runs_dir, skipped)
    commands = [c for s in states for c in s.data.get("commands") or [f"dct sweep {s.data.get('sweep_file')}"]]
    commands.append(command or f"dct report {' '.join(s.id for s in states)} --out {out_dir}")
    render_figure(report, out_dir / "gap_to_bound.png")
    split_name = "test split" if report.split == TEST else "eval profiles (no test split ran)"
    md = render_markdown(report, commands, split_name=split_name, budget=budget_lines(states))
    return md, {"records_json": records_json(report), "log_damage": skipped}


def write_report(sweep_ids: Sequence[str], runs_dir: str | Path, out_dir: str | Path,
                 command: str | None = None, stress: bool = False,
                 damage: list[str] | None = None) -> Path:  # fmt: skip
    """Write out_dir/README.md and its PNGs; returns the Markdown path. What damaged logs lost is
    appended to `damage` (one line per run) for the caller to say."""
    text, data = build_report(sweep_ids, runs_dir, out_dir, command, stress)
    if damage is not None:
        damage.extend(data["log_damage"])
    path = Path(out_dir) / "README.md"
    if "records_json" in data:  # a regime page's rows as data, beside it
        write_bytes_atomic(Path(out_dir) / "records.json", data["records_json"])
    write_text_atomic(path, text)
    return path
