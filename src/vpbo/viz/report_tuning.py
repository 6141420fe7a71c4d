"""The HTML report of a tuning run: :func:`tuning_report` (the page: :mod:`vpbo.viz.page`).

Sections: the summary, θ of the best evaluation, of ``best.json`` (the
validated choice when the validation ran) and of the shipped parameters,
the convergence, parameter importance (:mod:`vpbo.tuning.analysis`), slice
and parallel-coordinate plots, the outcomes over the iterations, the
validation races, every evaluation, and the run's settings and versions.
"""

from __future__ import annotations

import html
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from vpbo._format import fmt
from vpbo.control import OCP_PLANNERS
from vpbo.errors import LogError, VpboError
from vpbo.planner.theta import ParamsFile, default_params
from vpbo.tuning.analysis import parameter_importance, run_arrays
from vpbo.tuning.result import BEST_NAME, VALIDATION_NAME, TuningResult
from vpbo.tuning.resume import StoredRun
from vpbo.tuning.validation import Validation, theta_of
from vpbo.viz.figure import new_figure
from vpbo.viz.page import Report, figure_html, table_html
from vpbo.viz.tuning import plot_convergence, plot_failures, plot_importance, plot_parallel, plot_slices

__all__ = ["tuning_report"]


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise LogError(f"{path}: not valid JSON") from None


def _reason(r: Any) -> str | None:
    return (r.reason.split(":")[0] if r.reason else "unknown") if r.failed else None


def _theta_section(result: TuningResult, best_file: ParamsFile | None) -> str:
    columns: list[tuple[str, dict[str, Any]]] = []
    best = result.best
    if best is not None:
        columns.append((f"best evaluation (iteration {best.iteration})", theta_of(best).to_dict()))
    if best_file is not None:
        info = best_file.info or {}
        state = (f"validated over {info.get('validated_laps')} laps" if info.get("validated") is True
                 else "not validated")
        columns.append((f"best.json (iteration {info.get('iteration')}, {state})", best_file.theta.to_dict()))
    if result.planner in OCP_PLANNERS:
        shipped = default_params(result.planner, result.track)
        columns.append((f"shipped θ ({shipped.track or 'generic'})", shipped.theta.to_dict()))
    if not columns:
        return "<p>No successful evaluation.</p>"
    names = list(columns[0][1])
    rows = [[n, *[c[1].get(n) for c in columns]] for n in names]
    return table_html(["parameter", *[c[0] for c in columns]], rows)


def _validation_section(validation: Validation | None) -> str:
    if validation is None:
        return "<p>No validation races in this directory (<code>--validate-laps 0</code>, or not run yet).</p>"
    if validation.kept:
        head = (f"None of this session's candidates completed {validation.laps} laps; best.json keeps the earlier "
                f"validated choice, iteration {validation.record.iteration}.")
    elif validation.validated:
        head = (f"Iteration {validation.record.iteration} (J {validation.record.J:.4f}) completed all "
                f"{validation.laps} laps and is best.json.")
    else:
        head = (f"None of the {len(validation.candidates)} candidates completed {validation.laps} laps; best.json "
                f"keeps the lowest J, iteration {validation.record.iteration}.")
    rows = [(c.iteration, c.J, f"{c.laps_completed}/{validation.laps}", c.failure or "-",
             c.mean_lap_time if np.isfinite(c.mean_lap_time) else None) for c in validation.candidates]
    return (f"<p>{html.escape(head)}</p>"
            + table_html(("iteration", "J [s]", "laps completed", "failure", "mean lap time [s]"), rows))


def _evaluations_table(result: TuningResult) -> str:
    rows = [(r.iteration, r.J, "ok" if r.ok else (r.reason or r.status), r.lap_time,
             " ".join(fmt(t, 3) for t in r.lap_times), r.wall_time, r.worker) for r in result.history]
    table = table_html(("iteration", "J [s]", "outcome", "lap time [s]", "laps [s]", "wall time [s]", "worker"),
                       rows)
    return f"<details><summary>{len(rows)} evaluations</summary>{table}</details>"


def tuning_report(directory: str | os.PathLike[str]) -> Report:
    """The report of a tuning run's directory (finished, interrupted or still running).

    Parameters
    ----------
    directory
        A run's ``out_dir``: ``settings.json`` and ``evaluations.jsonl``, and,
        when present, ``best.json`` and ``validation.json``.

    Returns
    -------
    Report
        Titled ``vpbo tune: PLANNER on TRACK, objective KIND``; the key line
        names the evaluations, the best ``J``, its lap time [s] and what
        ``best.json`` holds.

    Raises
    ------
    LogError
        Not a tuning run's directory, or a corrupt file in it.
    """
    import warnings

    d = Path(directory)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = TuningResult.load(d)
    run = StoredRun.read(d)  # TuningResult.load found it
    stored = dict(run.data) if run is not None else {}
    s = result.summary()
    best_file = None
    if (d / BEST_NAME).is_file():
        try:
            best_file = ParamsFile.load(d / BEST_NAME)
        except VpboError:
            best_file = None
    validation = None
    if (d / VALIDATION_NAME).is_file():
        validation = Validation.from_dict(_read_json(d / VALIDATION_NAME), result.history, str(d / VALIDATION_NAME))

    best = s["best"]
    key = f"{s['evaluations']} evaluations, {s['successful']} successful"
    if best is not None:
        key += (f"; best J {best['J']:.4f} (iteration {best['iteration']}), best lap time "
                f"{fmt(best['lap_time'], 3, 's')}")
    if best_file is not None:
        info = best_file.info or {}
        state = (f"validated over {info.get('validated_laps')} laps" if info.get("validated") is True
                 else "not validated")
        key += f"; best.json: iteration {info.get('iteration')}, {state}"
    fails = ", ".join(f"{k} {v}" for k, v in s["failures"].items()) or "none"
    summary_rows: list[tuple[str, Any]] = [
        ("track, planner, objective", f"{result.track}, {result.planner}, {result.objective}"),
        ("evaluations", s["evaluations"]), ("successful", s["successful"]), ("failures", fails),
        ("best J [s]", None if best is None else best["J"]),
        ("best iteration", None if best is None else best["iteration"]),
        ("best lap time [s] (mean of the timed laps)", None if best is None else best["lap_time"]),
        ("convergence iteration", s["convergence_iteration"]),
        ("evaluation time [worker-s]", s["evaluation_time"]),
        ("median evaluation [s]", s["median_evaluation_time"]),
        ("compile share", f"{100.0 * s['compile_share']:.2f} %"),
        ("seed", s["seed"]),
    ]
    sections: list[tuple[str, str]] = [("Summary", table_html(None, summary_rows))]
    sections.append(("θ of the best and validated evaluations", _theta_section(result, best_file)))
    if result.history:
        fig = new_figure((8.0, 4.2))
        plot_convergence(result.J, result.failed, fig.add_subplot(),
                         f"{result.planner} on {result.track}, objective {result.objective}")
        sections.append(("Convergence", figure_html(fig, "convergence")))
        names, X, J, failed = run_arrays(result.history)
        imp = parameter_importance(names, X, J, failed, seed=int(s["seed"] or 0))
        if imp.importance.sum() > 0:
            fig = new_figure((7.0, 3.8))
            plot_importance(imp, fig.add_subplot())
            rows = [(n, f"{100.0 * v:.1f} %", float(imp.length_scales[names.index(n)])) for n, v in imp.ranked()]
            body = (figure_html(fig, "parameter importance")
                    + table_html(("parameter", "importance", "length scale [unit range]"), rows)
                    + "<p class='note'>From a Gaussian process (Matérn 5/2, one length scale per parameter) "
                      "fitted to every evaluation on the observed ranges, failures at the worst successful J; "
                      "importance = (1/ℓ) / Σ(1/ℓ).</p>")
        else:
            body = "<p>Too few distinct evaluations to fit the parameter importance.</p>"
        sections.append(("Parameter importance", body))
        fig = new_figure((10.0, 2.6 * max(1, -(-len(names) // 3))))
        sections.append(("Slices", figure_html(plot_slices(names, X, J, failed, fig), "slices")))
        fig = new_figure((10.0, 4.4))
        plot_parallel(names, X, J, failed, fig.add_subplot())
        sections.append(("Parallel coordinates", figure_html(fig, "parallel coordinates")))
        fig = new_figure((8.0, 3.8))
        plot_failures([_reason(r) for r in result.history], fig.add_subplot())
        sections.append(("Failure reasons over the iterations", figure_html(fig, "outcomes")))
    sections.append(("Validation races", _validation_section(validation)))
    sections.append(("Evaluations", _evaluations_table(result)))
    versions = result.history[-1].versions if result.history else {}
    body = "<pre>" + html.escape(json.dumps(stored, indent=1)) + "</pre>"
    if versions:
        body = table_html(list(versions), [list(versions.values())]) + body
    sections.append(("Settings and versions", body))
    title = f"vpbo tune: {result.planner} on {result.track}, objective {result.objective}"
    return Report(title, key, tuple(sections), "tuning")
