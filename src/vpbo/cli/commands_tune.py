"""``vpbo tune``: tune a planner's θ by Bayesian optimization in closed loop with the simulator."""

from __future__ import annotations

import shlex
import signal
import sys
from pathlib import Path
from typing import Any

import click
from click.core import ParameterSource

from vpbo._format import fmt
from vpbo.cli.options import planner_variant_options, race_limit_options, setup_additions, smooth_option
from vpbo.cli.progress import Progress, quiet_option
from vpbo.control import OCP_PLANNERS
from vpbo.objective import KINDS

COMMANDS: list[click.Command] = []
"""CLI commands (registered by :mod:`vpbo.cli`)."""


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
              help="YAML settings: objective, optimizer, space, laps, race, simulator, setup, plants, tracks, "
                   "vehicle, opponents, overtake_space, start_from_default, compile (docs/formats.md).")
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
    from vpbo.tuning.resume import StoredRun, named_additions
    from vpbo.tuning.run import RunOptions, TuningHooks, run_tuning
    from vpbo.tuning.settings import TuningSettings
    from vpbo.tuning.validation import VALIDATION_NAME
    from vpbo.vehicle import VehicleParams

    progress = Progress(quiet)
    vehicle = VehicleParams.load(vehicle_spec) if vehicle_spec is not None else None
    trk = load_track(track, smooth=smooth)
    from_config = TuningSettings.from_yaml(config_path) if config_path else None
    kind = objective or (from_config.objective_kind if from_config else "ofr")
    out = Path(out_dir) if out_dir else Path(f"tune-{trk.name}-{planner or 'vpmpcc'}-{kind}")
    check_output_directory(out)  # before the set-up: a bad --out is reported at once
    stored = StoredRun.read(out) if resume else None
    if smooth is None and stored is not None and stored.track_smooth is not None:
        trk = load_track(track, smooth=stored.track_smooth)  # the run's smoothing, recorded in settings.json
    base = from_config or (stored.tuning_settings() if stored is not None else None) or TuningSettings()
    settings, unnamed = named_additions(base.with_options(
        objective=objective, seed=seed, n_initial=initial, friction_aware=False if no_friction_limit else None,
        as_printed=True if as_printed else None, additions=setup_additions(planner_version, with_additions, without),
        latency=latency, vehicle=vehicle, lap_timeout=lap_timeout, margin=margin,
    ), stored)
    if unnamed is not None:
        progress.warn(unnamed)
    name = planner or (stored.planner_name() if stored is not None else None) or "vpmpcc"
    again = continue_command(click.get_current_context(), out)
    bars = _Bars(progress, name, iterations, validate_laps, out)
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
        options = RunOptions(planner=name, iterations=iterations, out_dir=out, resume=resume, workers=workers or 1,
                             max_in_flight=in_flight, validate_laps=validate_laps, validate_top=validate_top)
        hooks = TuningHooks(on_evaluation=bars.step, on_start=bars.start, on_warning=progress.warn,
                            on_tuned=bars.tuned, on_validation_lap=bars.validation_lap)
        result = run_tuning(setup, settings, options, executor=executor, hooks=hooks)
    except (KeyboardInterrupt, Terminated) as exc:
        bars.close()
        done = bars.study.n_evaluations if bars.study is not None else 0
        if bars.study is not None:
            _write_report(out, progress, interrupted=True)
        what = "terminated" if isinstance(exc, Terminated) else "interrupted"
        click.echo(f"vpbo: {what} after {done} evaluations; continue with: {again}", err=True)
        sys.exit(143 if isinstance(exc, Terminated) else 130)
    finally:
        signal.signal(signal.SIGTERM, previous)
        if client is not None:
            client.close()
    bars.close()
    if result.validation is not None:
        _print_validation(result, out / VALIDATION_NAME)
    _write_report(out, progress)


class _Bars:
    """The progress bars and lines of ``vpbo tune``: the tuning bar, then one bar per validation race."""

    def __init__(self, progress: Progress, planner: str, iterations: int, validate_laps: int, out: Path) -> None:
        self.progress, self.planner, self.iterations = progress, planner, iterations
        self.validate_laps, self.out = validate_laps, out
        self.study: Any = None
        self.bar: Any = None
        self.race_bar: Any = None
        self.raced = 0
        self.key: int | None = None
        self.index = -1

    def start(self, study: Any) -> None:
        self.study = study
        self.bar = self.progress.bar(self.iterations, f"tune {self.planner}", "eval",
                                     initial=min(study.n_evaluations, self.iterations))
        if study.best is not None:
            self.bar.set_postfix_str(f"best J {study.best.J:.3f}, lap {_lap(study.best.lap_time)}", refresh=False)

    def step(self, record: Any, study: Any) -> None:
        self.bar.update(1)
        best = study.best
        if best is None:
            self.bar.set_postfix_str("no successful lap yet")
        else:
            self.bar.set_postfix_str(f"best J {best.J:.3f}, lap {_lap(best.lap_time)}")

    def tuned(self, result: Any) -> None:
        if self.bar is not None:
            self.bar.close()
        _print_summary(result, self.out)
        held = self.study.validated_best if self.study is not None else None
        if held is not None:
            click.echo(f"best.json              iteration {held[0].iteration}, validated over {held[1]} laps "
                       "in an earlier session (kept until a validation chooses another)")

    def validation_lap(self, record: Any, lap: Any) -> None:
        if self.race_bar is None or self.key != record.iteration or lap.index < self.index:
            if self.race_bar is not None:
                self.race_bar.close()
            self.raced += 1
            self.race_bar = self.progress.bar(self.validate_laps, f"validate #{self.raced}: iteration "
                                              f"{record.iteration}", "lap")
            self.key = record.iteration
        self.index = lap.index
        self.race_bar.update(1)
        if not lap.completed:
            self.race_bar.set_postfix_str(f"stopped: {lap.failure}")

    def close(self) -> None:
        for bar in (self.bar, self.race_bar):
            if bar is not None:
                bar.close()


def _write_report(out: Path, progress: Progress, interrupted: bool = False) -> None:
    """Write the run's ``report.html`` (its line on stderr after an interruption).

    The report is a view of the run's files, which are written by then: a
    failure to draw it is a warning, not an error of the run.
    """
    from vpbo._outputs import record_outputs
    from vpbo.tuning.result import REPORT_NAME
    from vpbo.viz.report_tuning import tuning_report

    try:
        with progress.step("report"):
            path = tuning_report(out).save(out / REPORT_NAME)
        record_outputs([path])  # vpbo report may replace it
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
