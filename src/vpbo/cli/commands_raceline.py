"""CLI commands (registered by :mod:`vpbo.cli`)."""

from __future__ import annotations

import click

COMMANDS: list[click.Command] = []
