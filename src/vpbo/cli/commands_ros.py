"""``vpbo drive`` and ``vpbo sim-node``: the ROS 2 nodes (:mod:`vpbo.integrations.ros2`)."""

from __future__ import annotations

import sys

import click

from vpbo.control import PLANNER_NAMES

COMMANDS: list[click.Command] = []
"""CLI commands (registered by :mod:`vpbo.cli`)."""

_ROS_ARGS = {"ignore_unknown_options": True, "allow_extra_args": True}


@click.command("drive", context_settings=_ROS_ARGS)
@click.option("--track", "track", default=None, help="Track file or built-in name (parameter track).")
@click.option("--params", "params", type=click.Path(dir_okay=False), default=None,
              help="Params file of θ, e.g. best.json or a proposal of `vpbo ask` (parameter params; "
                   "default: the shipped θ).")
@click.option("--vehicle", "vehicle", default=None,
              help="Vehicle preset or YAML file (parameter vehicle; default f1tenth).")
@click.option("--planner", type=click.Choice(list(PLANNER_NAMES)), default=None,
              help="Controller (parameter planner; default: the params file's, else vpmpcc).")
@click.option("--laps", type=click.IntRange(0, None), default=None,
              help="Stop after this many laps (parameter laps; default 0: until stopped).")
@click.option("--out", "out", type=click.Path(file_okay=False), default=None,
              help="Directory of laps.csv, laps.jsonl and summary.json (parameter out; default drive_out).")
@click.argument("ros_args", nargs=-1, type=click.UNPROCESSED)
def drive(track: str | None, params: str | None, vehicle: str | None, planner: str | None, laps: int | None,
          out: str | None, ros_args: tuple[str, ...]) -> None:
    """Drive the car: the planner as a ROS 2 node (odometry in, AckermannDriveStamped out).

    Every setting is a ROS parameter of the node vpbo_drive (docs/car.md lists them with their
    defaults); give them after --ros-args, with -p NAME:=VALUE or --params-file FILE. The options
    here set the parameters of the same name, over the parameter files. The node starts disabled
    (zero speed) until true is published on /vpbo/enable (parameter start_enabled). Exit status:
    0 after a stop by signal or the laps done, 1 after an exception (a stop is published either
    way), 2 on a user error (before anything is published).
    """
    from vpbo.integrations.ros2 import run_drive

    given = {"track": track, "params": params, "vehicle": vehicle, "planner": planner, "laps": laps, "out": out}
    sys.exit(run_drive(list(ros_args), given))


@click.command("sim-node", context_settings=_ROS_ARGS)
@click.option("--track", "track", default=None, help="Track file or built-in name (parameter track; "
                                                     "default four_corners).")
@click.option("--vehicle", "vehicle", default=None,
              help="Vehicle preset or YAML file (parameter vehicle; default f1tenth).")
@click.option("--laps", type=click.IntRange(0, None), default=None,
              help="Exit after this many laps (parameter laps; default 0: until stopped).")
@click.option("--out", "out", type=click.Path(dir_okay=False), default=None,
              help="JSON summary written at exit (parameter out; default: none).")
@click.argument("ros_args", nargs=-1, type=click.UNPROCESSED)
def sim_node(track: str | None, vehicle: str | None, laps: int | None, out: str | None,
             ros_args: tuple[str, ...]) -> None:
    """vpbo's simulator as a ROS 2 node: odometry out, AckermannDriveStamped in, laps counted.

    Every setting is a ROS parameter of the node vpbo_sim (docs/car.md); give them after
    --ros-args. Without a command for drive_timeout the car brakes. Exit status: 0 after a
    signal or the laps done, 1 after an exception, 2 on a user error.
    """
    from vpbo.integrations.ros2 import run_sim_node

    given = {"track": track, "vehicle": vehicle, "laps": laps, "out": out}
    sys.exit(run_sim_node(list(ros_args), given))


COMMANDS.extend([drive, sim_node])
