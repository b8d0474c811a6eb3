"""The report's sections that are one figure of dct.analysis: the per-CAV comparison, the velocity and
acceleration traces, and DCT-MARL's communication heatmap."""

from __future__ import annotations

import numpy as np

from dct.analysis.loaders import ADJACENCY, load_traces
from dct.methods import proposed_method
from dct.report.markdown import NOT_RUN, md_table
from dct.report.rows import ReportInputs


def comparison_section(inputs: ReportInputs) -> list[str]:
    out = ["## Per-CAV comparison figure", ""]
    present = inputs.present
    if not present:
        return out + [NOT_RUN, ""]
    from dct.analysis.plots import metric_bars_png

    metric_bars_png(present, inputs.out_dir / "comparison.png")
    return out + ["![per-CAV comparison](comparison.png)", ""]


def traces_section(inputs: ReportInputs) -> list[str]:
    profile = inputs.profile
    out = [f"## Velocity and acceleration traces (profile {profile or '?'})", ""]
    traced = [(r.label, r.trace) for r in inputs.rows if r.trace is not None]
    if traced:
        from dct.analysis.plots import traces_png

        traces_png(traced, inputs.out_dir / "traces.png")
        out += [f"One eval episode per method on the held-in profile {profile} (the first seed's run).", "",
                "![velocity and acceleration](traces.png)", ""]  # fmt: skip
    not_traced = [r.label for r in inputs.rows if r.trace is None]
    if not_traced:
        out += [f"{', '.join(not_traced)}: {NOT_RUN}.", ""]
    return out


def heatmap_section(inputs: ReportInputs) -> list[str]:
    ours = proposed_method()
    out = [f"## {ours.label} communication heatmap", ""]
    dct_runs = [run for r in inputs.rows_of([ours.name]) for run in r.eval_runs]
    if not dct_runs:
        return out + [f"{ours.label}: {NOT_RUN}.", ""]
    from dct.analysis.heatmap import communication_frequency, heatmap_png, vehicle_labels

    traces = [t for run in dct_runs for t in load_traces(run, ADJACENCY)[0]]
    freq = communication_frequency(traces)
    heatmap_png(freq, inputs.out_dir / "heatmap.png", title=f"Communication heatmap: {ours.label}")
    names = vehicle_labels(freq.shape[0])
    out += [f"Fraction of eval steps in which the receiver used the sender's information "
            f"({len(traces)} episodes; the leader is not an agent: its column is empty).", "",
            "![heatmap](heatmap.png)", ""]  # fmt: skip
    cells = [[names[s], *("—" if np.isnan(v) else f"{v:.2f}" for v in freq[s])] for s in range(len(names))]
    return out + md_table(["sender \\ receiver", *names], cells)
