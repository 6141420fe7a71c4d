"""The ``vpbo`` command line.

Every user error (a :class:`~vpbo.errors.VpboError`) is printed as one line
on stderr, ``vpbo: error: ...``, and the process exits with status 2; a
:class:`~vpbo.errors.TrackWarning` as ``vpbo: warning: ...``.
"""

from __future__ import annotations

import sys
import warnings

import click

from vpbo.errors import TrackWarning, VpboError


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:  # type: ignore[no-untyped-def]
    if issubclass(category, TrackWarning):
        click.echo(f"vpbo: warning: {message}", err=True)
    else:
        _default_show(message, category, filename, lineno, file, line)


_default_show = warnings.showwarning


class _Group(click.Group):
    def invoke(self, ctx: click.Context):  # type: ignore[override]
        try:
            with warnings.catch_warnings():
                warnings.showwarning = _show_warning
                return super().invoke(ctx)
        except VpboError as exc:
            click.echo(f"vpbo: error: {exc}", err=True)
            sys.exit(2)


@click.group(cls=_Group)
@click.version_option(package_name="vpbo")
def cli() -> None:
    """vpbo: velocity-prediction MPCC racing for F1TENTH cars, tuned by Bayesian optimization."""


def _register() -> None:
    from vpbo.cli import (
        commands_car,
        commands_race,
        commands_raceline,
        commands_report,
        commands_tracks,
        commands_tune,
    )

    for module in (commands_tracks, commands_raceline, commands_race, commands_tune, commands_car, commands_report):
        for command in module.COMMANDS:
            cli.add_command(command)


def main() -> None:
    """Entry point of the ``vpbo`` console script."""
    _register()
    cli()
