"""The command-line reference (``docs/cli.md``), rendered from the click commands.

:func:`render_reference` walks a click group and writes every command as
markdown: its usage line, its help text and a table of its arguments and
options (type, default, help). ``python -m vpbo.cli.reference > docs/cli.md``
regenerates the file; ``tests/test_docs.py`` checks that it is current.
"""

from __future__ import annotations

import inspect
import math
import re
import sys

import click

REGENERATE = "python -m vpbo.cli.reference > docs/cli.md"
"""The command that regenerates ``docs/cli.md``."""

_PREAMBLE = f"""\
<!-- Generated from the click commands by `{REGENERATE}`; do not edit by hand. -->

Every command also takes `--help`, which prints the same text. A user error
(a bad track, params or config file, an out-of-range value, a failed
compilation) is printed as one line `vpbo: error: ...` on stderr, and the
exit status is 2, as for a wrong option.
"""


_CODE_SPAN = re.compile(r"(`+)(.+?)\1", re.S)
_SPECIAL = re.compile(r"([\\*_<>])")


def _escape(text: str) -> str:
    """Plain text as markdown: emphasis, HTML and link characters escaped outside `code` spans."""
    out, pos = [], 0
    for m in _CODE_SPAN.finditer(text):
        out.append(_SPECIAL.sub(r"\\\1", text[pos:m.start()]))
        out.append(m.group(0))
        pos = m.end()
    out.append(_SPECIAL.sub(r"\\\1", text[pos:]))
    escaped = "".join(out)
    return re.sub(r"^(\s*)([#>+-]|\d+\.)(\s)", r"\1\\\2\3", escaped, flags=re.M)


def _help_text(command: click.Command) -> str:
    """The command's help as markdown paragraphs (click's ``\\b`` and ``\\f`` markers honoured)."""
    text = inspect.cleandoc(command.help or command.short_help or "")
    text = text.split("\f", 1)[0]
    lines = [line for line in text.splitlines() if line.strip() != "\b"]
    return _escape("\n".join(lines).strip())


def _cell(text: str) -> str:
    """One line of markdown safe inside a table cell."""
    return " ".join(text.split()).replace("|", "\\|")


def _range_text(kind: str, t: click.IntRange | click.FloatRange) -> str:
    lo, hi = t.min, t.max
    lo_op = "<" if t.min_open else "≤"
    hi_op = "<" if t.max_open else "≤"
    if lo is not None and hi is not None:
        return f"{kind}, {lo} {lo_op} x {hi_op} {hi}"
    if lo is not None:
        return f"{kind}, {'>' if t.min_open else '≥'} {lo}"
    if hi is not None:
        return f"{kind}, {hi_op} {hi}"
    return kind


def _type_text(param: click.Parameter) -> str:
    """A short description of what a parameter accepts."""
    if isinstance(param, click.Option) and param.is_flag and not param.secondary_opts:
        return "flag"
    if isinstance(param, click.Option) and param.is_flag:
        return "switch"
    t = param.type
    if isinstance(t, click.Choice):
        return "one of " + ", ".join(f"`{c}`" for c in t.choices)
    if isinstance(t, click.IntRange):
        return _range_text("integer", t)
    if isinstance(t, click.FloatRange):
        return _range_text("number", t)
    if isinstance(t, click.Path):
        if t.file_okay and not t.dir_okay:
            return "file path"
        if t.dir_okay and not t.file_okay:
            return "directory path"
        return "path"
    if t is click.INT:
        return "integer"
    if t is click.FLOAT:
        return "number"
    if t is click.STRING:
        return "text"
    if t is click.BOOL:
        return "true/false"
    return t.name


def _default_text(param: click.Parameter, ctx: click.Context) -> str:
    """The default as shown in the tables."""
    if param.required:
        return "required"
    default = param.get_default(ctx, call=False)
    if callable(default):
        return "computed"
    if isinstance(param, click.Option) and param.is_flag:
        if param.secondary_opts:
            return f"`{param.opts[0]}`" if default else f"`{param.secondary_opts[0]}`"
        return "off" if not default else "on"
    if default is None or default == ():
        return "—"
    if isinstance(default, float) and not math.isfinite(default):
        return str(default)
    return f"`{default}`"


def _option_names(param: click.Option) -> str:
    names = ", ".join(f"`{o}`" for o in param.opts)
    if param.secondary_opts:
        names += " / " + ", ".join(f"`{o}`" for o in param.secondary_opts)
    if param.metavar and not param.is_flag:
        names += f" {_escape(param.metavar)}"
    return names


def _usage(command: click.Command, ctx: click.Context) -> str:
    pieces = command.collect_usage_pieces(ctx)
    return " ".join(["Usage:", ctx.command_path, *pieces])


def _render_command(command: click.Command, ctx: click.Context, level: int, out: list[str]) -> None:
    out.append(f"{'#' * level} {ctx.command_path}")
    out.append("")
    out.append("```text")
    out.append(_usage(command, ctx))
    out.append("```")
    out.append("")
    help_text = _help_text(command)
    if help_text:
        out.append(help_text)
        out.append("")
    params = [p for p in command.get_params(ctx) if not getattr(p, "hidden", False)]
    arguments = [p for p in params if isinstance(p, click.Argument)]
    options = [p for p in params if isinstance(p, click.Option) and "--help" not in p.opts]
    if arguments:
        out.append("| argument | type | required |")
        out.append("|---|---|---|")
        for a in arguments:
            name = (a.metavar or a.name or "").upper()
            out.append(f"| `{name}` | {_cell(_type_text(a))} | {'yes' if a.required else 'no'} |")
        out.append("")
    if options:
        out.append("| option | type | default | description |")
        out.append("|---|---|---|---|")
        for o in options:
            assert isinstance(o, click.Option)
            out.append(
                f"| {_cell(_option_names(o))} | {_cell(_type_text(o))} | {_cell(_default_text(o, ctx))} "
                f"| {_cell(_escape(o.help or ''))} |"
            )
        out.append("")
    if isinstance(command, click.Group):
        for name in command.list_commands(ctx):
            sub = command.get_command(ctx, name)
            if sub is None or sub.hidden:
                continue
            sub_ctx = click.Context(sub, info_name=name, parent=ctx)
            _render_command(sub, sub_ctx, level + 1, out)


def _contents(command: click.Group, ctx: click.Context, depth: int, out: list[str]) -> None:
    for name in command.list_commands(ctx):
        sub = command.get_command(ctx, name)
        if sub is None or sub.hidden:
            continue
        sub_ctx = click.Context(sub, info_name=name, parent=ctx)
        path = sub_ctx.command_path
        anchor = path.replace(" ", "-").lower()
        summary = _cell(_escape(sub.get_short_help_str(limit=200)))
        out.append(f"{'  ' * depth}- [`{path}`](#{anchor}): {summary}")
        if isinstance(sub, click.Group):
            _contents(sub, sub_ctx, depth + 1, out)


def render_reference(group: click.Group, name: str = "vpbo") -> str:
    """Markdown reference of every command of ``group``.

    Parameters
    ----------
    group
        The top-level click group (with its commands registered).
    name
        Program name used in the usage lines.

    Returns
    -------
    str
        The markdown text, ending with one newline: a contents list, then
        for the group and each command (recursively, in name order) the
        usage line, the help text, and tables of the arguments and options.
    """
    ctx = click.Context(group, info_name=name)
    out = ["# Command-line reference", "", _PREAMBLE, "Commands:", ""]
    _contents(group, ctx, 0, out)
    out.append("")
    _render_command(group, ctx, 2, out)
    return "\n".join(out).rstrip("\n") + "\n"


def main() -> None:
    """Print the reference of the ``vpbo`` command line to stdout."""
    from vpbo.cli import _register, cli

    _register()
    sys.stdout.write(render_reference(cli))


if __name__ == "__main__":
    main()
