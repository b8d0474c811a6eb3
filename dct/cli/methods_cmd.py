"""`dct methods`: the method registry as a table (names, labels, what each learns and knows)."""

from __future__ import annotations

import typer
from rich.table import Table

from dct.cli.common import console


def methods_command(
    as_json: bool = typer.Option(False, "--json", help="one JSON object per method instead of the table"),
) -> None:
    """Every method dct knows: its recipe name (`algo.name`), label, kind and flags.

    Kinds: learned (trained with `dct train`, evaluated as a policy), classical (a control law with gains,
    tuned by `dct tune`), yardstick (lqr-cacc, dmpc-cacc: the references every table stands beside) and
    oracle (privileged information, not deployable: oracle-lqr sees every vehicle's true state,
    oracle-preview the leader's whole future; `dct oracle` runs both) and plugin (a controller another
    installed package registers in the dct.methods entry-point group; its label is its import path).
    `degraded`: what a CACC drives by default without fresh V2V data (`algo.degraded`: acc, the ACC
    fallback law; kalman, its own law on the radar Kalman estimate); empty for the methods without the switch.
    """
    import orjson

    from dct.methods import METHODS, plugin_entry_points

    rows = []
    for m in METHODS.values():
        kind = "oracle" if m.oracle else "yardstick" if m.yardstick else "learned" if m.learns else "classical"
        rows.append({"name": m.name, "label": m.label, "kind": kind, "learns": m.learns, "gate": m.gate,
                     "delay_features": m.with_delay, "tunable": _tunable(m.name),
                     "degraded": _degraded_default(m.config)})  # fmt: skip
    for name, entry in sorted(plugin_entry_points().items()):
        if name not in METHODS:  # a registry name always means the registry's method
            rows.append({"name": name, "label": entry.value, "kind": "plugin", "learns": False, "gate": "",
                         "delay_features": False, "tunable": False, "degraded": None})
    if as_json:
        for row in rows:
            typer.echo(orjson.dumps(row).decode())
        return
    table = Table(title=f"{len(rows)} methods (algo.name in a recipe)")
    for col in ("name", "label", "kind", "gate", "delay features", "degraded", "dct tune"):
        table.add_column(col)
    for r in rows:
        table.add_row(r["name"], r["label"], r["kind"], r["gate"], "yes" if r["delay_features"] else "",
                      r["degraded"] or "", "yes" if r["tunable"] else "")  # fmt: skip
    console.print(table)


def _degraded_default(config) -> str | None:
    """The default of the config's `degraded` field (the registry's own), None where it has none."""
    field = config.model_fields.get("degraded")
    return None if field is None else field.default


def _tunable(name: str) -> bool:
    from dct.tune.space import SPACES

    return name in SPACES
