"""The outcome of a tuning run: :class:`TuningResult`, its summary and its params file.

The figure and the HTML table of a result are drawn by :mod:`vpbo.viz.tuning`;
:meth:`TuningResult.plot`, :meth:`TuningResult.save_figure` and the Jupyter
view only forward to it.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vpbo._config import to_jsonable
from vpbo.bo import convergence_iteration
from vpbo.errors import LogError, VpboError
from vpbo.planner import Theta
from vpbo.planner.theta import ParamsFile
from vpbo.tuning.log import LOG_NAME, EvaluationRecord, TuningLogWarning, read_log
from vpbo.tuning.resume import SETTINGS_NAME, StoredRun

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = [
    "BEST_NAME", "FIGURE_NAME", "REPORT_NAME", "SETTINGS_NAME", "SUMMARY_NAME", "Candidate", "TuningResult",
    "VALIDATION_NAME", "Validation", "best_index",
    "params_file", "validated_best",
]

BEST_NAME = "best.json"
"""File of the best successful θ, a :class:`~vpbo.planner.theta.ParamsFile`."""

SUMMARY_NAME = "summary.json"
"""File of :meth:`TuningResult.summary`."""

FIGURE_NAME = "convergence.png"
"""File of the convergence figure (:meth:`TuningResult.save_figure`)."""

VALIDATION_NAME = "validation.json"
"""File of the long-race validation (:func:`vpbo.tuning.validation.write_validation`)."""

REPORT_NAME = "report.html"
"""File of the run's HTML report (``vpbo report``, written by ``vpbo tune`` at the end)."""


def best_index(history: Sequence[EvaluationRecord]) -> int | None:
    """Index of the successful record with the lowest ``J`` (the first on ties), or ``None``."""
    best: int | None = None
    for i, r in enumerate(history):
        if r.ok and (best is None or r.J < history[best].J):
            best = i
    return best


@dataclass(frozen=True)
class Candidate:
    """One evaluation raced by the validation.

    Attributes
    ----------
    iteration
        The evaluation's iteration in the tuning log [-].
    J
        Its objective value [s].
    laps_completed
        Consecutive laps it completed [-].
    failure
        Why the race stopped early, or ``None``.
    mean_lap_time
        Mean lap time of the completed laps [s] (``nan`` if none).
    """

    iteration: int
    J: float
    laps_completed: int
    failure: str | None
    mean_lap_time: float


@dataclass(frozen=True)
class Validation:
    """Outcome of :func:`validate_candidates`.

    Attributes
    ----------
    record
        The chosen evaluation: the first candidate that completed every lap,
        else the lowest-``J`` evaluation.
    laps
        Laps each candidate raced [-].
    candidates
        Every candidate raced, lowest ``J`` first.
    validated
        Whether ``record`` completed all ``laps``.
    kept
        ``record`` is the validated choice of an earlier session of the run
        (:func:`keep_validated`), kept because none of this session's
        candidates completed the laps; ``laps`` are then that validation's.
    """

    record: EvaluationRecord
    laps: int
    candidates: tuple[Candidate, ...]
    validated: bool
    kept: bool = False

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready mapping (the content of ``validation.json``)."""
        out: dict[str, Any] = to_jsonable({
            "chosen_iteration": self.record.iteration,
            "chosen_J": self.record.J,
            "theta": dict(self.record.theta),
            "validated": self.validated,
            "kept": self.kept,
            "laps": self.laps,
            "candidates": [c.__dict__ for c in self.candidates],
        })
        return out

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], history: tuple[EvaluationRecord, ...], source: str = VALIDATION_NAME
    ) -> Validation:
        """Read the content of ``validation.json`` back, with the run's evaluations.

        Parameters
        ----------
        data
            The parsed file.
        history
            The run's evaluations, in which the chosen iteration is looked up.
        source
            Name of the file, for errors.

        Raises
        ------
        LogError
            A malformed file, or a chosen iteration that is not in ``history``.
        """
        try:
            chosen = int(data["chosen_iteration"])
            names = [f.name for f in fields(Candidate)]
            candidates = tuple(Candidate(**{n: c[n] for n in names}) for c in data["candidates"])
            laps, validated, kept = int(data["laps"]), bool(data["validated"]), bool(data.get("kept", False))
        except (KeyError, TypeError, ValueError):
            raise LogError(f"{source}: not a valid validation file") from None
        record = next((r for r in history if r.iteration == chosen), None)
        if record is None:
            raise LogError(f"{source}: iteration {chosen} is not in the run's log")
        return cls(record, laps, candidates, validated, kept)


@dataclass(frozen=True)
class TuningResult:
    """The outcome of a tuning run.

    Attributes
    ----------
    track
        Track name.
    planner
        ``"vpmpcc"`` or ``"mpcc"``.
    objective
        Objective kind.
    history
        Every evaluation, in log order.
    wall_time
        Wall time of this session of the run [s].
    session_evaluations
        Evaluations done in this session [-].
    out_dir
        The study's directory, or ``None``.
    validation
        The long-race validation of the best evaluations
        (:func:`~vpbo.tuning.validation.validate_candidates`), when
        :func:`~vpbo.tuning.run.run_tuning` ran it; else ``None``.
    """

    track: str
    planner: str
    objective: str
    history: tuple[EvaluationRecord, ...]
    wall_time: float = 0.0
    session_evaluations: int = 0
    out_dir: Path | None = None
    validation: Validation | None = None

    @property
    def J(self) -> np.ndarray:
        """Objective values in log order, shape ``(n,)`` [s]."""
        return np.array([r.J for r in self.history], dtype=float)

    @property
    def failed(self) -> np.ndarray:
        """Failure flags in log order, shape ``(n,)``."""
        return np.array([r.failed for r in self.history], dtype=bool)

    @property
    def best(self) -> EvaluationRecord | None:
        """The successful evaluation with the lowest ``J`` (the first on ties)."""
        i = best_index(self.history)
        return None if i is None else self.history[i]

    @property
    def best_params(self) -> ParamsFile | None:
        """:attr:`best` as the params file ``vpbo race --params`` reads."""
        best = self.best
        if best is None:
            return None
        return params_file(best, self.planner, self.track, self.objective)

    @property
    def convergence_iteration(self) -> int:
        """Last iteration at which the best successful ``J`` improved (0 if none succeeded)."""
        y = np.where(self.failed, np.inf, self.J)
        return convergence_iteration(y)

    def summary(self) -> dict[str, Any]:
        """Run summary as plain JSON-ready types (the content of ``summary.json``).

        ``best`` is the lowest-``J`` successful evaluation; ``validation`` (when
        :attr:`validation` is set) names the evaluation that ``best.json`` holds.
        """
        hist = self.history
        best = self.best
        reasons: dict[str, int] = {}
        for r in hist:
            if r.failed:
                key = r.reason.split(":")[0] if r.reason else "unknown"
                reasons[key] = reasons.get(key, 0) + 1
        eval_time = float(sum(r.wall_time for r in hist))
        compile_time = float(sum(r.compile_time for r in hist))
        walls = [r.wall_time for r in hist]
        out: dict[str, Any] = to_jsonable({
            "track": self.track,
            "planner": self.planner,
            "objective": self.objective,
            "evaluations": len(hist),
            "successful": sum(1 for r in hist if r.ok),
            "failures": dict(sorted(reasons.items())),
            "best": None if best is None else {
                "iteration": best.iteration, "J": best.J, "theta": best.theta, "lap_time": best.lap_time,
                "lap_times": list(best.lap_times),
            },
            "convergence_iteration": self.convergence_iteration,
            "compile_time": compile_time,
            "evaluation_time": eval_time,
            "compile_share": compile_time / eval_time if eval_time > 0 else 0.0,
            "median_evaluation_time": float(np.median(walls)) if walls else None,
            "session_wall_time": self.wall_time,
            "session_evaluations": self.session_evaluations,
            "seed": hist[0].seed if hist else None,
            "validation": None if self.validation is None else {
                "chosen_iteration": self.validation.record.iteration, "validated": self.validation.validated,
                "kept": self.validation.kept, "laps": self.validation.laps,
                "candidates": len(self.validation.candidates),
            },
        })
        return out

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> TuningResult:
        """Read a study's directory (``settings.json`` and ``evaluations.jsonl``) without opening the study.

        Parameters
        ----------
        directory
            The ``out_dir`` of a run; it may be finished, interrupted or
            still running.

        Returns
        -------
        TuningResult
            Every evaluation in the log; ``wall_time`` and
            ``session_evaluations`` are 0. An unparseable last line is
            dropped with a :class:`TuningLogWarning`.

        Raises
        ------
        LogError
            No readable ``settings.json``, or a corrupt log.
        """
        out = Path(directory)
        run = StoredRun.read(out)
        if run is None:
            raise LogError(f"{out / SETTINGS_NAME}: not found; {out} is not a tuning run's directory")
        if run.settings is None:
            raise LogError(f"{run.path}: not a valid settings file")
        stored = run.data
        objective = run.settings.get("objective") or {}
        contents = read_log(out / LOG_NAME)
        if contents.truncated_line is not None:
            warnings.warn(f"{out / LOG_NAME}: line {contents.truncated_line} is incomplete and was skipped",
                          TuningLogWarning, stacklevel=2)
        return cls(str(stored.get("track", "")), str(stored.get("planner", "")),
                   str(objective.get("kind", "ofr")), contents.records, out_dir=out)

    def __repr__(self) -> str:
        s = self.summary()
        text = (f"TuningResult({self.planner} on {self.track!r}, {self.objective}: {s['evaluations']} evaluations, "
                f"{s['successful']} successful")
        best = s["best"]
        if best is None:
            return text + ", none successful)"
        lap = "" if best["lap_time"] is None else f", lap {best['lap_time']:.3f} s"
        return (text + f"; best J {best['J']:.3f} at iteration {best['iteration']}{lap}; "
                f"converged at iteration {s['convergence_iteration']})")

    def _repr_html_(self, title: str | None = None) -> str:
        """HTML summary table (:func:`vpbo.viz.tuning.result_html`); ``title`` defaults to planner, track and
        objective."""
        from vpbo.viz.tuning import result_html

        return result_html(self, title or f"TuningResult: {self.planner} on {self.track}, objective {self.objective}")

    def plot(self, ax: Axes | None = None, *, title: str | None = None) -> Axes:
        """Draw the convergence: ``J`` per evaluation and the best successful ``J`` so far.

        Parameters
        ----------
        ax
            Axes to draw onto; a new pyplot figure when ``None``.
        title
            Axes title; by default planner, track and objective.

        Returns
        -------
        matplotlib.axes.Axes
            Iteration (1-based) against ``J`` [s]
            (:func:`vpbo.viz.tuning.plot_convergence`).
        """
        from vpbo.viz.tuning import plot_result

        return plot_result(self, ax, title=title)

    def save_figure(self, path: str | os.PathLike[str]) -> None:
        """Write the convergence figure (``convergence.png``) to ``path``
        (:func:`vpbo.viz.tuning.save_convergence_figure`)."""
        from vpbo.viz.tuning import save_convergence_figure

        save_convergence_figure(self, path)


def params_file(
    record: EvaluationRecord, planner: str, track: str, objective: str, validated_laps: int | None = None
) -> ParamsFile:
    """The params file (``best.json``) of an evaluation of a ``planner`` tuned on ``track`` with ``objective``.

    Parameters
    ----------
    record
        The evaluation.
    planner, track, objective
        What was tuned, where, and with which objective.
    validated_laps
        Laps [-] the evaluation completed in the long-race validation
        (:mod:`vpbo.tuning.validation`), or ``None`` when it was not validated.
        ``info.validated`` is ``True`` exactly when it is given, and
        ``info.validated_laps`` holds it.

    Returns
    -------
    ParamsFile
    """
    theta = Theta.from_dict(dict(record.theta), "best θ")
    info: dict[str, Any] = {
        "source": "vpbo tune",
        "objective": objective,
        "J": record.J,
        "lap_time": record.lap_time,
        "lap_times": list(record.lap_times),
        "iteration": record.iteration,
        "seed": record.seed,
        "settings_hash": record.settings_hash,
        "versions": record.versions,
        "validated": validated_laps is not None,
    }
    if validated_laps is not None:
        info["validated_laps"] = int(validated_laps)
    return ParamsFile(planner=planner, theta=theta, track=track, info=to_jsonable(info))


def validated_best(
    directory: str | os.PathLike[str], history: Sequence[EvaluationRecord]
) -> tuple[EvaluationRecord, int] | None:
    """The evaluation of a run's ``best.json`` when that file is a validated choice of this run.

    Parameters
    ----------
    directory
        The run's directory.
    history
        The run's evaluations.

    Returns
    -------
    ``(record, laps)``: the evaluation of ``history`` that ``best.json`` holds
    and the laps it completed in the validation, when ``best.json`` says
    ``info.validated`` and its iteration, settings hash and θ match that
    evaluation; else ``None`` (no file, an unreadable one, an unvalidated one).
    """
    path = Path(directory) / BEST_NAME
    if not path.is_file():
        return None
    try:
        pf = ParamsFile.load(path)
    except VpboError:
        return None
    info = pf.info or {}
    if info.get("validated") is not True:
        return None
    iteration, laps = info.get("iteration"), info.get("validated_laps")
    if not isinstance(iteration, int) or not isinstance(laps, int):
        return None
    for r in history:
        if r.iteration == iteration:
            ok = r.ok and r.settings_hash == info.get("settings_hash") and dict(r.theta) == pf.theta.to_dict()
            return (r, laps) if ok else None
    return None
