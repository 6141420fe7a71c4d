"""Click options shared by several commands."""

from __future__ import annotations

from typing import Any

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


def race_limit_options(func: Any) -> Any:
    """``--lap-timeout SECONDS`` and ``--margin METRES`` (parameters ``lap_timeout`` and ``margin``)."""
    func = click.option(
        "--margin", type=click.FloatRange(0.0, 5.0, max_open=True), default=None, metavar="METRES",
        help="Clearance the reference line keeps from the boundaries beyond half the car width [m] "
             "(default 0.3; lower it for narrow tracks).",
    )(func)
    return click.option(
        "--lap-timeout", type=click.FloatRange(0.0, None, min_open=True), default=None, metavar="SECONDS",
        help="Longest allowed lap [s] (default: 3 times the vehicle-limits lap time of the track and car).",
    )(func)


smooth_option = click.option(
    "--smooth",
    type=click.FloatRange(0.0, None, min_open=True),
    default=None,
    metavar="TOL",
    help="Smooth a noisy centerline: a periodic smoothing spline whose RMS distance from the track's points "
         "is at most TOL [m] (e.g. 0.05); overrides the track file's 'smooth' key.",
)
"""``--smooth TOL``: load the track with a smoothing spline (parameter ``smooth``)."""


def planner_variant_options(func: Any) -> Any:
    """``--planner-version VERSION``, ``--with ADDITION``, ``--without ADDITION`` (repeatable) and
    ``--latency SECONDS``.

    Parameters ``planner_version``, ``with_additions``, ``without`` and ``latency``;
    :func:`setup_additions` turns the first three into :attr:`vpbo.race.SetupOptions.additions`.
    """
    from vpbo.planner.spec import ADDITIONS, PLANNER_VERSION, PLANNER_VERSIONS

    func = click.option(
        "--latency", type=click.FloatRange(0.0, 1.0, max_open=True), default=None,
        help="Actuation delay of the car [s]: the plant's latency, and what the planner plans for.",
    )(func)
    func = click.option(
        "--without", multiple=True, default=(), type=click.Choice(list(ADDITIONS)),
        help="Leave out one of the planner version's additions (repeatable; the ablations).",
    )(func)
    func = click.option(
        "--with", "with_additions", multiple=True, default=(), type=click.Choice(list(ADDITIONS)),
        help="Add one of the planner's optional additions to the planner version (repeatable).",
    )(func)
    return click.option(
        "--planner-version", type=click.Choice(list(PLANNER_VERSIONS)), default=None,
        help=f"The planner of a vpbo version: 0.1 the kinematic model without additions, 0.2 the kinematic "
             f"model with them, 0.3 the dynamic model, 0.4 its boundary rows on the car's footprint "
             f"(default {PLANNER_VERSION}).",
    )(func)


def setup_additions(
    planner_version: str | None, with_additions: tuple[str, ...], without: tuple[str, ...]
) -> tuple[str, ...] | None:
    """:attr:`vpbo.race.SetupOptions.additions` for the options: the additions of ``planner_version``
    (default: the default version's) with ``--with`` added and ``--without`` removed; ``None`` (the
    defaults) when no option is given."""
    from vpbo.planner.spec import ADDITIONS, PLANNER_VERSION, version_additions

    if planner_version is None and not with_additions and not without:
        return None
    base = version_additions(PLANNER_VERSION if planner_version is None else planner_version)
    chosen = (set(base) | set(with_additions)) - set(without)
    return tuple(n for n in ADDITIONS if n in chosen)
