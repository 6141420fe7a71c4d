"""``--force``, the option of every command that writes files (the rule is :mod:`vpbo._outputs`)."""

from __future__ import annotations

import click

force_option = click.option(
    "--force", is_flag=True,
    help="Replace existing output files that vpbo did not write (its own earlier outputs are replaced anyway).",
)
"""``--force``: replace files that are not vpbo's own earlier output (parameter ``force``)."""
