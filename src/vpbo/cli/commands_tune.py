"""``vpbo tune``: tune a planner's θ by Bayesian optimization in closed loop with the simulator."""

from __future__ import annotations

import dataclasses
import json
import signal
import sys
from pathlib import Path
from typing import Any

import click

from vpbo._format import fmt
from vpbo.cli.options import planner_variant_options, setup_additions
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


def _print_validation(result: Any, laps: int, path: Path) -> None:
    validation = result.validation
    n = len(validation.candidates)
    if validation.validated:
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
@planner_variant_options
def tune(track: str, iterations: int, objective: str | None, planner: str | None, workers: int | None,
         scheduler: str | None, seed: int | None, out_dir: str | None, resume: bool, config_path: str | None,
         initial: int | None, no_friction_limit: bool, as_printed: bool, validate_laps: int,
         validate_top: int, previous_planner: bool, with_additions: tuple[str, ...], without: tuple[str, ...],
         latency: float | None) -> None:
    """Tune the planner's θ on TRACK (a built-in name or a track file).

    Every evaluation races θ on the simulator (warm-up lap, then timed laps)
    and is appended to DIR/evaluations.jsonl at once; best.json (for
    `vpbo race --params`), summary.json and convergence.png are written into
    DIR too. Interrupted runs continue with --resume. At the end the best
    evaluations are raced --validate-laps laps each, lowest J first, and the
    first that completes them all becomes best.json (validation.json lists
    every candidate raced).
    """
    from tqdm import tqdm

    from vpbo.track import load_track
    from vpbo.tuning.executors import dask_executor
    from vpbo.tuning.robust import VALIDATION_NAME
    from vpbo.tuning.run import run_tuning
    from vpbo.tuning.settings import TuningSettings

    trk = load_track(track)
    from_config = TuningSettings.from_yaml(config_path) if config_path else None
    kind = objective or (from_config.objective_kind if from_config else "ofr")
    out = Path(out_dir) if out_dir else Path(f"tune-{trk.name}-{planner or 'vpmpcc'}-{kind}")
    stored = _stored_run(out) if resume else None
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
    additions = setup_additions(previous_planner, with_additions, without)
    if additions is not None:
        settings = dataclasses.replace(settings, setup=dataclasses.replace(settings.setup, additions=additions))
    if latency is not None:
        settings = dataclasses.replace(
            settings, setup=dataclasses.replace(settings.setup, latency=latency),
            simulator=dataclasses.replace(settings.simulator, latency=latency))
    stored_planner = stored.get("planner") if stored else None
    name = planner or (stored_planner if stored_planner in OCP_PLANNERS else "vpmpcc")

    def warn(msg: str) -> None:
        click.echo(f"vpbo: warning: {msg}", err=True)

    bars: list[Any] = []
    studies: list[Any] = []

    def start(study: Any) -> None:
        studies.append(study)
        bar = tqdm(total=iterations, initial=min(study.n_evaluations, iterations), unit="eval",
                   desc=f"tune {name}", file=sys.stderr, dynamic_ncols=True)
        bars.append(bar)
        if study.best is not None:
            bar.set_postfix_str(f"best J {study.best.J:.3f}, lap {_lap(study.best.lap_time)}")

    def progress(record: Any, study: Any) -> None:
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

    client = None
    executor = None
    in_flight = None
    if scheduler is not None:
        client, executor, threads = dask_executor(scheduler)
        in_flight = workers if workers is not None else threads
    class Terminated(BaseException):
        """SIGTERM, raised in the main thread so that run_tuning unwinds (pool shut down, summary written)."""

    def terminated(signum: int, frame: Any) -> None:
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, terminated)
    try:
        result = run_tuning(
            trk, settings, planner=name, iterations=iterations, out_dir=out, resume=resume, workers=workers or 1,
            executor=executor, max_in_flight=in_flight, callback=progress, on_start=start, on_warning=warn,
            on_tuned=tuned, validate_laps=validate_laps, validate_top=validate_top,
        )
    except (KeyboardInterrupt, Terminated) as exc:
        for bar in bars:
            bar.close()
        done = studies[0].n_evaluations if studies else 0
        what = "terminated" if isinstance(exc, Terminated) else "interrupted"
        click.echo(f"vpbo: {what} after {done} evaluations; "
                   f"continue with: vpbo tune {track} --out {out} --resume", err=True)
        sys.exit(143 if isinstance(exc, Terminated) else 130)
    finally:
        signal.signal(signal.SIGTERM, previous)
        if client is not None:
            client.close()
    if result.validation is not None:
        _print_validation(result, validate_laps, out / VALIDATION_NAME)


COMMANDS.append(tune)
