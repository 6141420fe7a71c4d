"""Click options shared by several commands."""

from __future__ import annotations

import click

psi_option = click.option(
    "--psi",
    "psi_zero",
    type=click.Choice(["east", "north"]),
    default="east",
    show_default=True,
    help="Heading convention of the raceline CSV: psi = 0 along +x (east) or along +y (north, the TUM convention).",
)
"""``--psi``: heading convention of an F1TENTH raceline CSV (parameter ``psi_zero``)."""

vehicle_option = click.option(
    "--vehicle",
    "vehicle_spec",
    default="f1tenth",
    show_default=True,
    help="Vehicle preset name, or a YAML file of overrides on the F1TENTH preset.",
)
"""``--vehicle``: a preset name or a YAML file of overrides (parameter ``vehicle_spec``)."""

friction_scale_option = click.option(
    "--friction-scale",
    type=float,
    default=1.0,
    show_default=True,
    help="Fraction of mu*g the raceline's velocity profile uses, in (0, 1]; 1.0 gives the vehicle limits.",
)
"""``--friction-scale``: the grip fraction of a raceline's velocity profile (parameter ``friction_scale``)."""
