"""``vpbo tune``: tune a planner's θ by Bayesian optimization in closed loop with the simulator."""

from __future__ import annotations

import dataclasses
import json
import shlex
import signal
import sys
from pathlib import Path
from typing import Any

import click
from click.core import ParameterSource

from vpbo._format import fmt
from vpbo.cli.options import (
    planner_variant_options,
    race_limit_options,
    recorded_additions,
    setup_additions,
    smooth_option,
)
from vpbo.cli.progress import Progress, quiet_option
from vpbo.control import OCP_PLANNERS
from vpbo.errors import LogError
from vpbo.objective import KINDS

COMMANDS: list[click.Command] = []
"""CLI commands (registered by :mod:`vpbo.cli`)."""


def _stored_run(out: Path) -> dict[str, Any] | None:
    from vpbo.tuning.result import SETTINGS_NAME

    path = out / SETTINGS_NAME
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise LogError(f"{path}: not a valid settings file") from None
    if not isinstance(data, dict):
        raise LogError(f"{path}: not a valid settings file")
    return data


def _lap(value: float | None) -> str:
    """A lap time of the progress bar, ``"-"`` when there is none."""
    return fmt(value, 2, "s")


def _print_summary(result: Any, out: Path) -> None:
    from vpbo.tuning.log import theta_text

    s = result.summary()
    fails = ", ".join(f"{k} {v}" for k, v in s["failures"].items())
    click.echo(
        f"{s['planner']} on {s['track']}, objective {s['objective']}: {s['evaluations']} evaluations, "
        f"{s['successful']} successful" + (f" (failed: {fails})" if fails else "")
    )
    best = s["best"]
    if best is None:
        click.echo("no successful evaluation: best.json not written")
    else:
        laps = ", ".join(fmt(t, 3) for t in best["lap_times"])
        click.echo(f"best J                 {best['J']:.4f} (iteration {best['iteration']})")
        click.echo(f"best lap time          {fmt(best['lap_time'], 3, 's')} (mean of the timed laps; "
                   f"all laps {laps})")
        click.echo(f"best θ                 {theta_text(best['theta'])}")
        click.echo(f"convergence iteration  {s['convergence_iteration']}")
    share = s["compile_share"] * 100.0
    click.echo(f"compile time           {fmt(s['compile_time'], 2, 's')} of "
               f"{fmt(s['evaluation_time'], 1, 's')} evaluation time ({share:.2f} %)")
    click.echo(f"median evaluation      {fmt(s['median_evaluation_time'], 2, 's')}")
    click.echo(f"wall time              {fmt(s['session_wall_time'], 1, 's')} "
               f"({s['session_evaluations']} evaluations in this session)")
    click.echo(f"files in               {out}")


def _print_validation(result: Any, path: Path) -> None:
    validation = result.validation
    n = len(validation.candidates)
    laps = validation.laps
    if validation.kept:
        click.echo(f"validation: none of the {n} best evaluations completed {laps} laps; best.json keeps "
                   f"iteration {validation.record.iteration}, validated in an earlier session ({path})")
    elif validation.validated:
        click.echo(f"validation: iteration {validation.record.iteration} (J {validation.record.J:.3f}) "
                   f"completed {laps}/{laps} laps, candidate {n}; best.json is it ({path})")
    else:
        click.echo(f"validation: none of the {n} best evaluations completed {laps} laps; "
                   f"best.json keeps the lowest J ({path})")


@click.command("tune")
@click.argument("track")
@click.option("--iterations", type=click.IntRange(0, None), default=200, show_default=True,
              help="Total evaluations of the run (a resumed log's count included).")
@click.option("--objective", type=click.Choice(KINDS), default=None,
              help="Objective (default: the config's, else ofr).")
@click.option("--planner", type=click.Choice(list(OCP_PLANNERS)), default=None,
              help="Planner to tune (default: the resumed run's, else vpmpcc).")
@click.option("--workers", type=click.IntRange(1, None), default=None,
              help="Evaluations in parallel: a local process pool (default 1: in this process); "
                   "with --scheduler, the evaluations in flight (default: the cluster's threads).")
@click.option("--scheduler", default=None, metavar="ADDR",
              help="Run the evaluations on a Dask distributed cluster at this scheduler address.")
@click.option("--seed", type=click.IntRange(0, None), default=None,
              help="Seed of the optimizer (default: the config's, else 0).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Directory of the run's files (default: tune-TRACK-PLANNER-OBJECTIVE): new, empty, "
                   "or the directory of a tuning run.")
@click.option("--resume", is_flag=True, help="Continue the run whose log is in --out.")
@click.option("--config", "config_path", type=click.Path(dir_okay=False), default=None,
              help="YAML settings: objective, optimizer, space, laps, race, simulator, setup.")
@click.option("--initial", type=click.IntRange(0, None), default=None,
              help="Size of the initial quasi-random design (default: the config's, else 10).")
@click.option("--no-friction-limit", is_flag=True,
              help="Tune the planner without its lateral-acceleration limit (recorded in settings.json).")
@click.option("--as-printed", is_flag=True,
              help="Tune the paper's eq. (6) exactly as printed: no friction limit and none of the planner's "
                   "additions (recorded in settings.json).")
@click.option("--validate-laps", type=click.IntRange(0, 1000), default=25, show_default=True,
              help="After the run, race the best evaluations this many laps each and write the first "
                   "that completes them all as best.json (0: keep the lowest J unchecked).")
@click.option("--validate-top", type=click.IntRange(1, None), default=30, show_default=True,
              help="Largest number of best evaluations raced by the validation.")
@click.option("--vehicle", "vehicle_spec", default=None,
              help="Vehicle preset name, or a YAML file of overrides on the F1TENTH preset (default: the "
                   "config's vehicle, else the resumed run's, else f1tenth; recorded in settings.json).")
@race_limit_options
@smooth_option
@planner_variant_options
@quiet_option
def tune(track: str, iterations: int, objective: str | None, planner: str | None, workers: int | None,
         scheduler: str | None, seed: int | None, out_dir: str | None, resume: bool, config_path: str | None,
         initial: int | None, no_friction_limit: bool, as_printed: bool, validate_laps: int,
         validate_top: int, vehicle_spec: str | None, lap_timeout: float | None, margin: float | None,
         smooth: float | None, planner_version: str | None, with_additions: tuple[str, ...],
         without: tuple[str, ...], latency: float | None, quiet: bool) -> None:
    """Tune the planner's θ on TRACK (a built-in name or a track file).

    Every evaluation races θ on the simulator (warm-up lap, then timed laps)
    and is appended to DIR/evaluations.jsonl at once; best.json (for
    `vpbo race --params`), summary.json and convergence.png are written into
    DIR too. Interrupted runs continue with --resume (Ctrl-C prints the
    command, with the options given). At the end the best evaluations are
    raced --validate-laps laps each, lowest J first, and the first that
    completes them all becomes best.json, marked "validated": true
    (validation.json lists every candidate raced); a resumed run keeps a
    validated best.json unless a new validation chooses another. Last,
    DIR/report.html is written (see `vpbo report`).
    """
    from vpbo.export import check_output_directory
    from vpbo.race import make_setup
    from vpbo.track import load_track
    from vpbo.tuning.executors import dask_executor
    from vpbo.tuning.robust import VALIDATION_NAME
    from vpbo.tuning.run import run_tuning
    from vpbo.tuning.settings import TuningSettings
    from vpbo.vehicle import VehicleParams

    progress = Progress(quiet)
    vehicle = VehicleParams.load(vehicle_spec) if vehicle_spec is not None else None
    trk = load_track(track, smooth=smooth)
    from_config = TuningSettings.from_yaml(config_path) if config_path else None
    kind = objective or (from_config.objective_kind if from_config else "ofr")
    out = Path(out_dir) if out_dir else Path(f"tune-{trk.name}-{planner or 'vpmpcc'}-{kind}")
    check_output_directory(out)  # before the set-up: a bad --out is reported at once
    stored = _stored_run(out) if resume else None
    if smooth is None and stored is not None and stored.get("track_smooth") is not None:
        trk = load_track(track, smooth=stored["track_smooth"])  # the run's smoothing, recorded in settings.json
    if from_config is not None:
        settings = from_config
    elif stored is not None and isinstance(stored.get("settings"), dict):
        settings = TuningSettings.from_dict(stored["settings"], f"{out}/settings.json")
    else:
        settings = TuningSettings()
    settings = settings.with_options(objective=objective, seed=seed, n_initial=initial)
    if no_friction_limit:
        settings = dataclasses.replace(settings, setup=dataclasses.replace(settings.setup, friction_aware=False))
    if as_printed:
        settings = dataclasses.replace(settings, setup=dataclasses.replace(settings.setup, as_printed=True))
    additions = setup_additions(planner_version, with_additions, without)
    if additions is not None:
        settings = dataclasses.replace(settings, setup=dataclasses.replace(settings.setup, additions=additions))
    else:
        settings, unnamed = recorded_additions(settings, stored)
        if unnamed is not None:
            progress.warn(f"{out}/{unnamed}")
    if latency is not None:
        settings = dataclasses.replace(
            settings, setup=dataclasses.replace(settings.setup, latency=latency),
            simulator=dataclasses.replace(settings.simulator, latency=latency))
    if vehicle is not None:
        settings = dataclasses.replace(settings, vehicle=vehicle)
    if lap_timeout is not None:
        settings = dataclasses.replace(settings, race=dataclasses.replace(settings.race, lap_timeout=lap_timeout))
    if margin is not None:
        settings = dataclasses.replace(settings, setup=dataclasses.replace(settings.setup, raceline_margin=margin))
    stored_planner = stored.get("planner") if stored else None
    name = planner or (stored_planner if stored_planner in OCP_PLANNERS else "vpmpcc")
    again = continue_command(click.get_current_context(), out)

    bars: list[Any] = []
    studies: list[Any] = []

    def start(study: Any) -> None:
        studies.append(study)
        bar = progress.bar(iterations, f"tune {name}", "eval", initial=min(study.n_evaluations, iterations))
        bars.append(bar)
        if study.best is not None:
            bar.set_postfix_str(f"best J {study.best.J:.3f}, lap {_lap(study.best.lap_time)}", refresh=False)

    def step(record: Any, study: Any) -> None:
        bar = bars[0]
        bar.update(1)
        best = study.best
        if best is None:
            bar.set_postfix_str("no successful lap yet")
        else:
            bar.set_postfix_str(f"best J {best.J:.3f}, lap {_lap(best.lap_time)}")

    def tuned(result: Any) -> None:
        for bar in bars:
            bar.close()
        _print_summary(result, out)
        held = studies[0].validated_best if studies else None
        if held is not None:
            click.echo(f"best.json              iteration {held[0].iteration}, validated over {held[1]} laps "
                       "in an earlier session (kept until a validation chooses another)")

    raced: dict[str, Any] = {}

    def validation_lap(record: Any, lap: Any) -> None:
        bar = raced.get("bar")
        if bar is None or raced.get("key") != record.iteration or lap.index < raced.get("index", -1):
            if bar is not None:
                bar.close()
            raced["n"] = raced.get("n", 0) + 1
            bar = raced["bar"] = progress.bar(validate_laps, f"validate #{raced['n']}: iteration "
                                              f"{record.iteration}", "lap")
            raced["key"] = record.iteration
        raced["index"] = lap.index
        bar.update(1)
        if not lap.completed:
            bar.set_postfix_str(f"stopped: {lap.failure}")

    client = None
    executor = None
    in_flight = None

    class Terminated(BaseException):
        """SIGTERM, raised in the main thread so that run_tuning unwinds (pool shut down, summary written)."""

    def terminated(signum: int, frame: Any) -> None:
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, terminated)
    try:
        with progress.step(f"set-up: reference line and vehicle limits of {trk.name}"):
            setup = make_setup(trk, name, settings.vehicle, options=settings.setup)
        if scheduler is not None:
            with progress.step(f"connecting to the Dask scheduler at {scheduler}"):
                client, executor, threads = dask_executor(scheduler)
            in_flight = workers if workers is not None else threads
        result = run_tuning(
            setup, settings, iterations=iterations, out_dir=out, resume=resume, workers=workers or 1,
            executor=executor, max_in_flight=in_flight, callback=step, on_start=start, on_warning=progress.warn,
            on_tuned=tuned, validate_laps=validate_laps, validate_top=validate_top,
            on_validation_lap=validation_lap,
        )
    except (KeyboardInterrupt, Terminated) as exc:
        for bar in (*bars, *([raced["bar"]] if "bar" in raced else [])):
            bar.close()
        done = studies[0].n_evaluations if studies else 0
        if studies:
            _write_report(out, progress, interrupted=True)
        what = "terminated" if isinstance(exc, Terminated) else "interrupted"
        click.echo(f"vpbo: {what} after {done} evaluations; continue with: {again}", err=True)
        sys.exit(143 if isinstance(exc, Terminated) else 130)
    finally:
        signal.signal(signal.SIGTERM, previous)
        if client is not None:
            client.close()
    if "bar" in raced:
        raced["bar"].close()
    if result.validation is not None:
        _print_validation(result, out / VALIDATION_NAME)
    _write_report(out, progress)


def _write_report(out: Path, progress: Progress, interrupted: bool = False) -> None:
    """Write the run's ``report.html`` (its line on stderr after an interruption).

    The report is a view of the run's files, which are written by then: a
    failure to draw it is a warning, not an error of the run.
    """
    from vpbo.tuning.result import REPORT_NAME
    from vpbo.viz.report_tuning import tuning_report

    try:
        with progress.step("report"):
            path = tuning_report(out).save(out / REPORT_NAME)
    except Exception as exc:
        progress.warn(f"{out / REPORT_NAME} was not written ({type(exc).__name__}: {exc})")
        return
    click.echo(f"report                 {path}", err=interrupted)


def continue_command(ctx: click.Context, out: Path) -> str:
    """The command line that continues this ``vpbo tune`` run: every option given, ``--out`` and ``--resume``.

    Options are repeated as they were given on the command line (their
    defaults need no repeating: a resume reads them the same way), and
    ``--iterations`` always, so that copying the line continues to the same
    total.
    """
    args = ["vpbo", "tune", str(ctx.params["track"])]
    for param in ctx.command.params:
        if not isinstance(param, click.Option) or param.name in ("out_dir", "resume") or param.name is None:
            continue
        source = ctx.get_parameter_source(param.name)
        if param.name != "iterations" and source is not ParameterSource.COMMANDLINE:
            continue
        value = ctx.params[param.name]
        flag = param.opts[0]
        if param.is_flag:
            if value:
                args.append(flag)
        elif param.multiple:
            for v in value:
                args += [flag, str(v)]
        elif value is not None:
            args += [flag, str(value)]
    args += ["--out", str(out), "--resume"]
    return shlex.join(args)


COMMANDS.append(tune)
