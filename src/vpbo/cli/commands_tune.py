"""``vpbo tune``: tune a planner's θ by Bayesian optimization in closed loop with the simulator."""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

import click

from vpbo.errors import LogError, VpboError

COMMANDS: list[click.Command] = []
"""CLI commands (registered by :mod:`vpbo.cli`)."""

OBJECTIVES = ("ofr", "baseline", "ablation1", "ablation2", "ablation3")


def _stored_run(out: Path) -> dict[str, Any] | None:
    from vpbo.tuning import SETTINGS_NAME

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


def _fmt(value: float | None, digits: int = 3, unit: str = "") -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value:.{digits}f}{unit}"


def _dask_executor(address: str) -> tuple[Any, Any, int]:
    try:
        from distributed import Client
    except ImportError:
        raise VpboError(
            "--scheduler needs Dask's distributed package: pip install 'vpbo[distributed]'"
        ) from None
    try:
        client = Client(address, timeout="20s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise VpboError(f"cannot connect to the Dask scheduler at {address}: {exc}") from None
    threads = sum(client.nthreads().values())
    return client, client.get_executor(pure=False), max(1, threads)


def _print_summary(result: Any, out: Path) -> None:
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
        laps = ", ".join(_fmt(t, 3) for t in best["lap_times"])
        theta = " ".join(
            f"{k}={v}" if isinstance(v, int) else f"{k}={v:.4g}" for k, v in best["theta"].items()
        )
        click.echo(f"best J                 {_fmt(best['J'], 4)} (iteration {best['iteration']})")
        click.echo(f"best lap time          {_fmt(best['lap_time'], 3, ' s')} (mean of the timed laps; "
                   f"all laps {laps})")
        click.echo(f"best θ                 {theta}")
        click.echo(f"convergence iteration  {s['convergence_iteration']}")
    share = s["compile_share"] * 100.0
    click.echo(f"compile time           {_fmt(s['compile_time'], 2, ' s')} of "
               f"{_fmt(s['evaluation_time'], 1, ' s')} evaluation time ({share:.2f} %)")
    click.echo(f"median evaluation      {_fmt(s['median_evaluation_time'], 2, ' s')}")
    click.echo(f"wall time              {_fmt(s['session_wall_time'], 1, ' s')} "
               f"({s['session_evaluations']} evaluations in this session)")
    click.echo(f"files in               {out}")


@click.command("tune")
@click.argument("track")
@click.option("--iterations", type=click.IntRange(0, None), default=200, show_default=True,
              help="Total evaluations of the run (a resumed log's count included).")
@click.option("--objective", type=click.Choice(OBJECTIVES), default=None,
              help="Objective (default: the config's, else ofr).")
@click.option("--planner", type=click.Choice(["vpmpcc", "mpcc"]), default=None,
              help="Planner to tune (default: the resumed run's, else vpmpcc).")
@click.option("--workers", type=click.IntRange(1, None), default=None,
              help="Evaluations in parallel: a local process pool (default 1: in this process); "
                   "with --scheduler, the evaluations in flight (default: the cluster's threads).")
@click.option("--scheduler", default=None, metavar="ADDR",
              help="Run the evaluations on a Dask distributed cluster at this scheduler address.")
@click.option("--seed", type=click.IntRange(0, None), default=None,
              help="Seed of the optimizer (default: the config's, else 0).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Directory of the run's files (default: tune-TRACK-PLANNER-OBJECTIVE).")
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
def tune(track: str, iterations: int, objective: str | None, planner: str | None, workers: int | None,
         scheduler: str | None, seed: int | None, out_dir: str | None, resume: bool, config_path: str | None,
         initial: int | None, no_friction_limit: bool, as_printed: bool, validate_laps: int,
         validate_top: int) -> None:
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

    from vpbo.race import make_setup
    from vpbo.track import load_track
    from vpbo.tuning import TuningSettings, TuningStudy, process_pool

    trk = load_track(track)
    from_config = TuningSettings.from_yaml(config_path) if config_path else None
    kind = objective or (from_config.objective_kind if from_config else "ofr")
    out = Path(out_dir) if out_dir else Path(f"tune-{trk.name}-{planner or 'vpmpcc'}-{kind}")
    stored = _stored_run(out) if resume else None
    if from_config is not None:
        settings = from_config
    elif stored is not None and isinstance(stored.get("settings"), dict):
        settings = TuningSettings.from_mapping(stored["settings"], f"{out}/settings.json")
    else:
        settings = TuningSettings()
    settings = settings.with_options(objective=objective, seed=seed, n_initial=initial)
    if no_friction_limit:
        settings = dataclasses.replace(settings, setup=dataclasses.replace(settings.setup, friction_aware=False))
    if as_printed:
        settings = dataclasses.replace(settings, setup=dataclasses.replace(settings.setup, as_printed=True))
    stored_planner = stored.get("planner") if stored else None
    name = planner or (stored_planner if stored_planner in ("vpmpcc", "mpcc") else "vpmpcc")
    setup = make_setup(trk, name, options=settings.setup)

    def warn(msg: str) -> None:
        click.echo(f"vpbo: warning: {msg}", err=True)

    client = None
    executor = None
    in_flight = 1
    if scheduler is not None:
        client, executor, threads = _dask_executor(scheduler)
        in_flight = workers if workers is not None else threads
    elif workers is not None and workers > 1:
        executor = process_pool(workers)
        in_flight = workers
    try:
        with TuningStudy(setup, settings, out, resume=resume, on_warning=warn) as study:
            bar = tqdm(total=iterations, initial=min(study.n_evaluations, iterations), unit="eval",
                       desc=f"tune {name}", file=sys.stderr, dynamic_ncols=True)

            def progress(record: Any, st: Any) -> None:
                bar.update(1)
                best = st.best
                if best is None:
                    bar.set_postfix_str("no successful lap yet")
                else:
                    bar.set_postfix_str(f"best J {best.J:.3f}, lap {_fmt(best.lap_time, 2, ' s')}")

            if study.best is not None:
                bar.set_postfix_str(f"best J {study.best.J:.3f}, lap {_fmt(study.best.lap_time, 2, ' s')}")
            try:
                result = study.run(iterations, executor, in_flight, progress)
            except KeyboardInterrupt:
                bar.close()
                click.echo(f"vpbo: interrupted after {study.n_evaluations} evaluations; "
                           f"continue with: vpbo tune {track} --out {out} --resume", err=True)
                sys.exit(130)
            bar.close()
    finally:
        if executor is not None and client is None:
            executor.shutdown(wait=True, cancel_futures=True)
        if client is not None:
            client.close()
    _print_summary(result, out)
    if validate_laps > 0 and result.best is not None:
        from vpbo.tuning import validate_candidates, write_validation

        validation = validate_candidates(result, setup, validate_top, validate_laps, settings.simulator,
                                         settings.plants)
        path = write_validation(out, result, validation)
        n = len(validation.candidates)
        if validation.validated:
            click.echo(f"validation: iteration {validation.record.iteration} (J {validation.record.J:.3f}) "
                       f"completed {validate_laps}/{validate_laps} laps, candidate {n}; best.json is it ({path})")
        else:
            click.echo(f"validation: none of the {n} best evaluations completed {validate_laps} laps; "
                       f"best.json keeps the lowest J ({path})")


COMMANDS.append(tune)
