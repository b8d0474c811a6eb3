"""`dct policies` and `dct policies export`: the shipped trained policies, and shipping a run's checkpoint."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table
from rich.text import Text

from dct.cli.common import (
    RunsDir,
    console,
    dump_json,
    runs_dir_default,
    say_damage,
    torch_single_thread,
    user_errors,
)

app = typer.Typer(
    help="The trained policies shipped with dct (evaluate one with `dct eval --policy NAME`), and "
    "`dct policies export` to ship a training run's checkpoint in the same format.",
    invoke_without_command=True,
)


def _num(x) -> str:
    return "-" if x is None else f"{x:.3f}"


@app.callback(invoke_without_command=True)
def policies_command(
    ctx: typer.Context,
    folder: Path | None = typer.Option(None, "--dir", help="list the policies in this folder instead of the package's"),
    as_json: bool = typer.Option(False, "--json", help="machine-readable output (every meta.json)"),
) -> None:
    """List the shipped policies: method, sensors, seed, env steps, recipe and channel, and the mean S_i
    over CAVs (lower is better) of the source run's own eval (training profiles; test: the held-out split).

    `*` (after the method) marks each learning method's recommended policy family (recommended.yaml in the policies folder):
    what `dct eval --policy METHOD` and `dct yardsticks --policy METHOD` run, every seed."""
    if ctx.invoked_subcommand is not None:
        return
    from dct.methods import RADAR_AND_V2V, V2V_ONLY, V2V_RADAR_BASE  # the recipe models: not at --help
    from dct.policies.catalog import (
        policy_senses,
        recommended,
        recommended_policies,
        shipped_policies,
        shipped_root,
    )

    short = {RADAR_AND_V2V: "radar", V2V_ONLY: "V2V only", V2V_RADAR_BASE: "base radar"}  # narrow terminals
    with user_errors():
        policies = shipped_policies(folder)
        families = recommended(folder)
        chosen = recommended_policies(folder)
        senses = {p.name: policy_senses(p) for p in policies}
    marked = {p.name: method for method, members in chosen.items() for p in members}
    if as_json:
        dump_json([{**p.meta, "sensors": senses[p.name], "recommended_for": marked.get(p.name)} for p in policies])
        return
    table = Table(title=f"{len(policies)} shipped polic{'y' if len(policies) == 1 else 'ies'}")
    wide = console.width >= 110  # narrow terminals: seed and steps are in the name, the rest in --json
    # the name is what users type: never truncated
    table.add_column("name", no_wrap=True, min_width=max((len(p.name) for p in policies), default=4))
    for col in ("method", "sensors", *(("seed", "env steps", "recipe", "channel") if wide else ())):
        table.add_column(col, no_wrap=col not in ("channel", "sensors"))
    table.add_column("S_i train / test", no_wrap=True)
    for p in policies:
        m, ev = p.meta, p.meta.get("eval") or {}
        test = ev.get("test") or {}
        star = " *" if p.name in marked else ""  # its method's recommended family: what --policy METHOD runs
        cells = [p.name, m.get("label", m["method"]) + star, senses[p.name] if wide else short.get(senses[p.name], senses[p.name]),
                 *((m["seed"], f"{m['env_steps']:,}{' +state' if p.has_state else ''}", m.get("recipe", ""),
                    m.get("channel", "")) if wide else ()),
                 f"{_num(ev.get('mean_string_stability'))} / {_num(test.get('mean_string_stability'))}" if ev else ""]
        table.add_row(*(Text(str(c)) for c in cells))
    console.print(table)
    for method, members in chosen.items():
        seeds = ", ".join(p.name for p in members)
        console.print(Text(f"* recommended {method}: dct eval --policy {method} runs {families[method]} "
                           f"({len(members)} seed{'s' if len(members) != 1 else ''}: {seeds})"), soft_wrap=True)
    console.print(Text(f"in {folder or shipped_root()}; S_i: mean over CAVs of the source run's eval (training "
                       "profiles / test split); sensors: what the policy drives on (the paper-faithful learners "
                       "have no radar, so they are blind when V2V dies); evaluate one: dct eval --policy NAME "
                       "[RECIPE] [--set ...]", style="dim"), soft_wrap=True)


@app.command("export")
def export_command(
    run_id: str = typer.Argument(..., help="train run id or unique prefix"),
    name: str = typer.Option(..., "--name", help="the policy's name (its folder; letters, digits, . _ -)"),
    checkpoint: int | None = typer.Option(None, "--checkpoint", help="checkpoint step (default: the last)"),
    to: Path | None = typer.Option(None, "--to", help="parent folder of the policy (default: the package's policies)"),
    force: bool = typer.Option(False, "--force", help="replace a policy of that name"),
    with_state: bool = typer.Option(
        False, "--with-state", help="also ship the whole training state at that checkpoint (state.pt: networks "
        "and optimisers, no replay): `dct sweep --trained-from policies` on another machine resumes an "
        "unfinished training from it",
    ),
    runs_dir: RunsDir = None,
) -> None:
    """Write a train run's checkpoint as a shipped policy: policy.pt (the acting nets' state dicts, no
    optimiser or replay state; torch.load(..., weights_only=True)), resolved.yaml (the run's recipe),
    meta.json (source run, method, seed, env steps, sha256, the run's training record, and the headline
    of the run's own eval at that checkpoint when the registry holds one) and curve.json (its episode
    returns up to that checkpoint)."""
    from dct.policies.export import export_policy
    from dct.registry import find_run

    runs_dir = runs_dir or runs_dir_default()
    with user_errors():
        torch_single_thread()
        run = find_run(runs_dir, run_id)
        damage: list[str] = []
        policy = export_policy(run, name, runs_dir, step=checkpoint, to_dir=to, force=force, damage=damage,
                               with_state=with_state)  # fmt: skip
        say_damage(damage)
    ev = policy.meta.get("eval")
    headline = f", mean S_i {ev['mean_string_stability']:.3f} (eval {ev['eval_run']})" if ev else ", no eval of it found"
    console.print(Text(f"policy {policy.name}: {policy.meta['label']} seed {policy.meta['seed']} at "
                       f"{policy.meta['env_steps']:,} steps{headline} -> {policy.folder} "
                       f"({policy.meta['bytes'] / 1e6:.2f} MB{', with its training state' if policy.has_state else ''})"),
                  soft_wrap=True)  # fmt: skip
