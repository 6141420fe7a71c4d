"""Progress on stderr for the commands: timed steps, bars that stay, warnings, and ``--quiet``.

Every step of a command that takes more than about a second (building the
set-up, connecting to a cluster, racing, validating, writing a report) shows
either a step line (``set-up: reference line and vehicle limits ... 2.3 s``)
or a tqdm bar that stays on the screen when it ends. ``--quiet`` silences
both; warnings and errors are always printed.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import click

quiet_option = click.option("--quiet", "-q", is_flag=True,
                            help="No progress bars or step lines on stderr (results and warnings still print).")
"""``--quiet``: no progress output (parameter ``quiet``)."""


@dataclass(frozen=True)
class Progress:
    """Progress output of one command.

    Attributes
    ----------
    quiet
        Print no steps and no bars.
    """

    quiet: bool = False

    @contextlib.contextmanager
    def step(self, message: str) -> Iterator[None]:
        """Print ``message ...`` on stderr, run the block, then its duration [s] on the same line."""
        if self.quiet:
            yield
            return
        click.echo(f"{message} ...", err=True, nl=False)
        t0 = time.perf_counter()
        try:
            yield
        except BaseException:
            click.echo(" failed", err=True)
            raise
        click.echo(f" {time.perf_counter() - t0:.1f} s", err=True)

    def bar(self, total: int, desc: str, unit: str, initial: int = 0) -> Any:
        """A tqdm bar on stderr that stays when closed (disabled when quiet)."""
        from tqdm import tqdm

        return tqdm(total=total, initial=initial, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True,
                    leave=True, disable=self.quiet)

    @staticmethod
    def warn(message: str) -> None:
        """Print ``vpbo: warning: message`` on stderr (also when quiet)."""
        click.echo(f"vpbo: warning: {message}", err=True)
