"""``vpbo ask`` and ``vpbo tell``: tuning on the car, one proposal and one driven lap log at a time."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import click

from vpbo._outputs import check_outputs, record_outputs
from vpbo.cli.options import smooth_option
from vpbo.cli.outputs import force_option
from vpbo.control import OCP_PLANNERS
from vpbo.errors import ConfigError

COMMANDS: list[click.Command] = []
"""CLI commands (registered by :mod:`vpbo.cli`)."""


@click.command("ask")
@click.argument("run_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--track", default=None, help="Start a new run on this track (a file or a built-in name).")
@click.option("--planner", type=click.Choice(list(OCP_PLANNERS)), default=None,
              help="Planner of a new run (default vpmpcc).")
@click.option("--config", "config_path", type=click.Path(dir_okay=False), default=None,
              help="YAML settings of a new run (as vpbo tune --config); without it the run starts from the "
                   "shipped θ (start_from_default).")
@click.option("--seed", type=click.IntRange(0, None), default=None, help="Seed of the optimizer of a new run.")
@click.option("--count", type=click.IntRange(0, 100), default=1, show_default=True,
              help="Number of θ to propose (they stay outstanding until told); 0 proposes nothing and prints "
                   "the run's summary and the outstanding proposals.")
@smooth_option
def ask(run_dir: Path, track: str | None, planner: str | None, config_path: str | None, seed: int | None,
        count: int, smooth: float | None) -> None:
    """Propose the next θ to drive on the car, as RUN_DIR/proposals/<ID>.json.

    The first ask starts the run (give --track, and --config as for vpbo tune);
    later asks read RUN_DIR. Drive the params file on the car, then score the
    car's log with `vpbo tell RUN_DIR ID --lap-log FILE`.
    """
    from vpbo.tuning.car import CAR_NAME, CarRun
    from vpbo.tuning.resume import named_additions
    from vpbo.tuning.settings import TuningSettings

    new = not (run_dir / CAR_NAME).exists()
    if new:
        if track is None:
            raise ConfigError(f"{run_dir}: not a car run yet; start it with --track TRACK")
        settings = (TuningSettings.from_yaml(config_path) if config_path
                    else dataclasses.replace(TuningSettings(), start_from_default=True))
        settings = settings.with_options(seed=seed)
        settings, _ = named_additions(settings, None)  # a new run: the additions by name, as vpbo tune
        run = CarRun.create(run_dir, track, settings, planner or "vpmpcc", smooth)
    else:
        given = [name for name, v in (("--track", track), ("--planner", planner), ("--config", config_path),
                                      ("--seed", seed), ("--smooth", smooth)) if v is not None]
        if given:
            raise ConfigError(f"{run_dir}: a run already; {given[0]} only starts a new one")
        run = CarRun(run_dir)
    if count == 0:
        from vpbo.cli.commands_tune import _print_summary

        _print_summary(run.result(), run_dir)
        click.echo(f"outstanding: {', '.join(p.id for p in run.outstanding) or 'none'}")
        return
    for p in run.ask(count):
        click.echo(f"{p.id}  {p.path}")
    waiting = run.outstanding
    if len(waiting) > count:
        click.echo(f"outstanding: {', '.join(p.id for p in waiting)}")


@click.command("tell")
@click.argument("run_dir", type=click.Path(file_okay=False, path_type=Path))
@click.argument("proposal_id", metavar="ID")
@click.option("--lap-log", "lap_log", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="The car's log of the laps driven with proposal ID: CSV with time,x,y,yaw,speed.")
@click.option("--failed", default=None, metavar="REASON",
              help="The run failed (crash, off_track, spin, ...): J_fail, with the laps of --lap-log before it.")
def tell(run_dir: Path, proposal_id: str, lap_log: Path | None, failed: str | None) -> None:
    """Score the laps driven with proposal ID and add them to the run in RUN_DIR.

    The lap log is scored with the objective of vpbo tune: laps counted from the
    start line, warm-up then timed laps, J the worst timed lap. The record is
    appended to RUN_DIR/evaluations.jsonl; best.json and summary.json are
    brought up to date. A bad log changes nothing.
    """
    from vpbo.cli.commands_tune import _print_summary
    from vpbo.tuning.car import CarRun

    if lap_log is None and not failed:
        raise ConfigError("give --lap-log FILE, or --failed REASON for a run that produced no log")
    run = CarRun(run_dir)
    record = run.tell(proposal_id, lap_log, failed)
    status = f"failed: {record.reason}" if record.failed else f"lap {record.lap_time:.3f} s"
    click.echo(f"{proposal_id}: J {record.J:.4f} ({status}), iteration {record.iteration}")
    _print_summary(run.result(), run_dir)


@click.command("lap-log")
@click.argument("bag", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Lap log CSV to write (time,x,y,yaw,speed).")
@click.option("--topic", default=None, help="The nav_msgs/Odometry topic (default: the bag's only one).")
@click.option("--release-speed", type=click.FloatRange(0.0, None, min_open=True), default=0.1, show_default=True,
              help="Speed [m/s] above which the car has left the start line; time counts from the message before.")
@force_option
def lap_log(bag: Path, out: Path, topic: str | None, release_speed: float, force: bool) -> None:
    """Convert the car's odometry in a ROS bag BAG (rosbag2 sqlite3/MCAP, or ROS 1) into a lap log.

    Needs the rosbags package (pip install 'vpbo[ros]'). The recording must
    start with the car standing at the start line. An existing --out that vpbo
    did not write is replaced only with --force.
    """
    from vpbo.export import check_output_directory
    from vpbo.tuning.bag import lap_log_from_bag

    check_output_directory(out.parent)
    check_outputs([out], force=force)
    log = lap_log_from_bag(bag, topic, release_speed)
    log.write(out)
    record_outputs([out])
    click.echo(f"{len(log.time)} samples over {log.time[-1]:.2f} s -> {out}")


COMMANDS.extend([ask, tell, lap_log])
