"""Help text as the terminal should wrap it: docstring paragraphs joined into single lines, no <bool> on flags."""

from __future__ import annotations

import inspect

import typer


def unwrap(doc: str) -> str:
    """Join the hard-wrapped lines of each paragraph (blank lines separate paragraphs); lines that start a
    list item or are indented keep their break."""
    paragraphs = []
    for para in inspect.cleandoc(doc).split("\n\n"):
        lines = para.split("\n")
        out = [lines[0]]
        for line in lines[1:]:
            if line.startswith((" ", "-", "*", "\b")):
                out.append("\n" + line)
            else:
                out.append(" " + line)
        paragraphs.append("".join(out))
    return "\n\n".join(paragraphs)


def unwrap_commands(app: typer.Typer) -> None:
    """unwrap() every command's docstring and help of `app` and its sub-apps, before typer renders them."""
    if isinstance(app.info.help, str):
        app.info.help = unwrap(app.info.help)
    for info in app.registered_commands:
        if isinstance(info.help, str):
            info.help = unwrap(info.help)
        if info.callback is not None and info.callback.__doc__:
            info.callback.__doc__ = unwrap(info.callback.__doc__)
    for group in app.registered_groups:
        if group.typer_instance is not None:
            unwrap_commands(group.typer_instance)


def hide_flag_types() -> None:
    """Flags take no value, so their help row shows no type (typer would print <bool>)."""
    from typer.core import TyperOption

    shown = getattr(TyperOption, "display_type_rich", None)
    if shown is None or getattr(shown, "_dct_flags_hidden", False):
        return

    def display_type_rich(self, ctx):
        return None if self.is_flag else shown(self, ctx)

    display_type_rich._dct_flags_hidden = True
    TyperOption.display_type_rich = display_type_rich
