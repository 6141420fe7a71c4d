"""The ``vpbo`` command line.

Every user error (a :class:`~vpbo.errors.VpboError`, or an :class:`OSError`
of a file the command reads or writes) is printed as one line on stderr,
``vpbo: error: ...``, and the process exits with status 2; a
:class:`~vpbo.errors.TrackWarning` or :class:`~vpbo.errors.InstalledHpipmWarning` as ``vpbo: warning: ...``.
"""

from __future__ import annotations

import sys
import warnings
from typing import Any

import click

from vpbo.errors import InstalledHpipmWarning, TrackWarning, VpboError


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:  # type: ignore[no-untyped-def]
    if issubclass(category, (TrackWarning, InstalledHpipmWarning)):
        click.echo(f"vpbo: warning: {message}", err=True)
    else:
        _default_show(message, category, filename, lineno, file, line)


_default_show = warnings.showwarning


class _Group(click.Group):
    def invoke(self, ctx: click.Context) -> Any:
        try:
            with warnings.catch_warnings():
                warnings.showwarning = _show_warning
                return super().invoke(ctx)
        except VpboError as exc:
            click.echo(f"vpbo: error: {exc}", err=True)
            sys.exit(2)
        except click.UsageError as exc:
            # One line, like every other user error: the message and where to look.
            command = exc.ctx.command_path if exc.ctx is not None else "vpbo"
            click.echo(f"vpbo: error: {exc.format_message()} (see: {command} --help)", err=True)
            sys.exit(2)
        except OSError as exc:
            # A file the command reads or writes (an --out under /proc, a full disk, ...).
            where = f"{exc.filename}: " if exc.filename else ""
            click.echo(f"vpbo: error: {where}{exc.strerror or exc}", err=True)
            sys.exit(2)


@click.group(cls=_Group)
@click.version_option(package_name="vpbo")
def cli() -> None:
    """vpbo: velocity-prediction MPCC racing for F1TENTH cars, tuned by Bayesian optimization."""


def _register() -> None:
    from vpbo.cli import (
        commands_car,
        commands_hpipm,
        commands_identify,
        commands_race,
        commands_raceline,
        commands_report,
        commands_ros,
        commands_tracks,
        commands_tune,
    )

    for module in (commands_tracks, commands_raceline, commands_race, commands_tune, commands_car, commands_identify,
                   commands_report, commands_ros, commands_hpipm):
        for command in module.COMMANDS:
            cli.add_command(command)


def main() -> None:
    """Entry point of the ``vpbo`` console script."""
    _register()
    cli()
