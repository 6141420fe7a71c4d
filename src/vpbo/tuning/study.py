"""The closed-loop tuning loop: θ → race on the simulator → J → Bayesian optimizer.

One *evaluation* of a parameter vector θ builds the planner for θ (the
compiled stage functions come from the on-disk cache, see
:func:`vpbo.planner.load_stage_functions`), races it on a fresh simulator for
``laps.warmup`` warm-up laps followed by ``laps.timed`` timed laps, and scores
every lap with the objective (:func:`vpbo.objective.evaluate`); see
:mod:`vpbo.tuning.evaluation` and, for how the laps combine into ``J``,
:mod:`vpbo.tuning.scoring`.

Files
-----
A study with an output directory keeps

``evaluations.jsonl``
    One JSON object per evaluation, appended, flushed and fsync'd the moment
    the evaluation finishes (see :class:`~vpbo.tuning.log.EvaluationRecord`). A run killed with
    SIGKILL loses at most the evaluations in flight. Resuming re-reads it and
    rebuilds the optimizer with
    :meth:`~vpbo.bo.BayesianOptimizer.from_observations`, evaluating
    nothing again; an unparseable *last* line (a write cut short) is reported
    and cut off, an unparseable line anywhere else is a
    :class:`~vpbo.errors.LogError` naming the file and line.
``settings.json``
    The resolved settings of the run; a resume with different settings is
    refused, naming the first differing key.
``best.json``
    The best successful θ as a :class:`~vpbo.planner.theta.ParamsFile` (what
    ``vpbo race --params`` reads, ``info.validated`` false), replaced
    atomically after every improvement, until the long-race validation of
    :func:`~vpbo.tuning.run.run_tuning` writes its choice there
    (``info.validated`` true). A resumed run keeps a validated ``best.json``
    (:attr:`TuningStudy.validated_best`): only a new validation replaces it.
``summary.json``
    Written at the end of a run (also after an interruption).
``convergence.png``
    Drawn by :mod:`vpbo.viz.tuning` at the end of :func:`~vpbo.tuning.run.run_tuning`
    (also after an interruption), or by :meth:`TuningStudy.write_outputs`.

Parallel evaluations
--------------------
:meth:`TuningStudy.run` keeps up to ``max_in_flight`` evaluations running on
any :class:`concurrent.futures.Executor` (a process pool, Dask's
``Client.get_executor()``, ...); points proposed while others are running
get the optimizer's pending-point strategy (kriging believer by default). With
one evaluation in flight the sequence of θ depends on the seed only.

Compile share
-------------
Every evaluation records the wall time its process spent compiling the stage
functions (:attr:`~vpbo.planner.StageFunctions.compile_time`, 0 on a cache
hit). The compile share is the summed compile time over the summed
evaluation wall time (both in worker-seconds), i.e. the fraction of the
workers' busy time spent compiling. The study's evaluator keeps the loaded
stage functions in each worker process between evaluations (a
:class:`~vpbo.tuning.evaluation.SetupCache`, the same on every kind of
executor), so a worker's first evaluation records the compile and load time
and the later ones none.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import datetime as _dt
import json
import os
import time
import warnings
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vpbo._config import Integer, atomic_write_text, check_value, to_jsonable
from vpbo.bo import BayesianOptimizer, Trial
from vpbo.errors import ConfigError, LogError, ParamsError, VpboError
from vpbo.planner.theta import default_params
from vpbo.race import RaceSetup
from vpbo.tuning.evaluation import ClosedLoopEvaluator, EvaluationOutcome, Evaluator, SetupCache
from vpbo.tuning.executors import InlineExecutor, is_worker_death
from vpbo.tuning.log import LOG_NAME, EvaluationRecord, LogWriter, TuningLogWarning, read_log, repair_tail
from vpbo.tuning.problem import TuningProblem
from vpbo.tuning.result import (
    BEST_NAME,
    FIGURE_NAME,
    SUMMARY_NAME,
    TuningResult,
    best_index,
    params_file,
    validated_best,
)
from vpbo.tuning.resume import SETTINGS_NAME, StoredRun, settings_digest
from vpbo.tuning.settings import TuningSettings

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["TuningStudy"]

WORKER_RETRIES = 1
"""Times an evaluation whose worker process died is evaluated again before it is recorded as failed [-]."""


@dataclass
class _Flight:
    """The evaluations of :meth:`TuningStudy.run` in flight.

    Attributes
    ----------
    pending
        Running evaluations: future → ``(asked, trial)``.
    deaths
        Worker deaths per evaluation (by ``asked``) [-].
    retries
        Evaluations whose worker died, to run again alone.
    """

    pending: dict[cf.Future[EvaluationOutcome], tuple[int, Trial]] = field(default_factory=dict)
    deaths: dict[int, int] = field(default_factory=dict)
    retries: list[tuple[int, Trial]] = field(default_factory=list)


class TuningStudy:
    """A tuning run: optimizer, log, best parameters and summary.

    Parameters
    ----------
    setup
        The racing set-up (track, planner, reference line).
    settings
        The run's settings.
    out_dir
        Directory of the run's files; ``None`` keeps everything in memory.
    resume
        Continue the log in ``out_dir`` (its settings must match). Without
        it, an existing log is an error.
    evaluator
        Evaluates a point (default :class:`ClosedLoopEvaluator`); must be
        picklable for process pools.
    on_warning
        Receives warnings about the log and the search space (a horizon grid
        that cannot follow the paper's fraction on a long track; default:
        :func:`warnings.warn` with :class:`TuningLogWarning`).

    Attributes
    ----------
    validated_best
        ``(record, laps)`` when a resumed run's ``best.json`` is the
        validated choice of an earlier session (:func:`~vpbo.tuning.result.validated_best`):
        the study then leaves ``best.json`` alone. ``None`` otherwise.

    Raises
    ------
    LogError
        An existing log without ``resume``, a corrupt log, or a log written
        with other settings.
    """

    def __init__(
        self,
        setup: RaceSetup,
        settings: TuningSettings = TuningSettings(),
        out_dir: str | os.PathLike[str] | None = None,
        *,
        resume: bool = False,
        evaluator: Evaluator | None = None,
        on_warning: Callable[[str], None] | None = None,
    ) -> None:
        if setup.options != settings.setup:
            raise ConfigError(
                "the set-up was built with other options than the settings' setup section "
                f"({setup.options} against {settings.setup}); build it with "
                "make_setup(track, planner, options=settings.setup)"
            )
        if setup.vehicle != settings.vehicle:
            raise ConfigError(
                "the set-up was built for another car than the settings' vehicle; build it with "
                "make_setup(track, planner, settings.vehicle, options=settings.setup)"
            )
        self.setup = setup
        self._warn = on_warning or (lambda msg: warnings.warn(msg, TuningLogWarning, stacklevel=3))
        self.problem = TuningProblem.from_settings(setup, settings)
        note = settings.space.horizon_note(setup.reference_length, setup.planner)
        if note is not None:
            self._warn(note)
        self.settings = settings
        self.track_name = setup.track.name
        self.planner = setup.planner
        self._settings_map: dict[str, Any] = {
            "track": self.track_name, "planner": self.planner, "settings": settings.to_dict(),
        }
        optimizer_config = settings.optimizer
        if settings.start_from_default:
            x0 = self.problem.point(default_params(setup.planner).theta)
            pts = (tuple(float(v) for v in x0),) + optimizer_config.initial_points
            optimizer_config = replace(optimizer_config, initial_points=pts)
        self.evaluator: Evaluator = (evaluator if evaluator is not None
                                     else ClosedLoopEvaluator(self.problem, SetupCache()))
        if setup.track.smooth is not None:  # a smoothed track: recorded, so that a resume must smooth it too
            self._settings_map["track_smooth"] = setup.track.smooth
        self.settings_hash = settings_digest(self.track_name, self.planner, self._settings_map["settings"],
                                              setup.track.smooth)
        self.out_dir = None if out_dir is None else Path(out_dir)
        self._history: list[EvaluationRecord] = []
        self._writer: LogWriter | None = None
        self.validated_best: tuple[EvaluationRecord, int] | None = None
        self._asked = 0
        self._session_wall = 0.0
        self._session_evals = 0
        if self.out_dir is not None:
            self._open_dir(resume)
        self.optimizer = BayesianOptimizer.from_observations(
            self.problem.space, optimizer_config,
            [self._x_vector(r).tolist() for r in self._history], [r.J for r in self._history],
            [r.failed for r in self._history],
        )
        self._asked = max((r.asked for r in self._history), default=0)

    # -- files -------------------------------------------------------------

    @property
    def log_path(self) -> Path | None:
        """Path of ``evaluations.jsonl``, or ``None`` in memory."""
        return None if self.out_dir is None else self.out_dir / LOG_NAME

    def _open_dir(self, resume: bool) -> None:
        assert self.out_dir is not None
        out = self.out_dir
        log = out / LOG_NAME
        if out.exists() and not out.is_dir():
            raise LogError(f"{out}: exists and is not a directory")
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise LogError(f"{out}: cannot create the output directory ({exc.strerror or exc})") from None
        if log.exists() and not resume:
            raise LogError(
                f"{log} already exists; pass --resume to continue that run, or choose another --out"
            )
        if not log.exists():
            if any(out.iterdir()):
                raise LogError(
                    f"{out}: the directory is not empty and holds no tuning run ({LOG_NAME}); "
                    "choose a new or empty directory for --out"
                )
            try:
                with open(log, "xb"):
                    pass
            except FileExistsError:
                raise LogError(f"{log} already exists; pass --resume to continue that run") from None
            except OSError as exc:
                raise LogError(f"{log}: cannot create the log ({exc.strerror or exc})") from None
        # The lock comes first: a second process resuming the same run must not
        # touch settings.json or the log before it is refused.
        self._writer = LogWriter(log)
        try:
            stored = StoredRun.read(out)
            if stored is not None:
                stored.check(to_jsonable(self._settings_map), log)
            contents = read_log(log)
            for r in contents.records:
                self._check_record(r, log)
            if contents.truncated_line is not None:
                self._warn(
                    f"{log}: line {contents.truncated_line} is incomplete (an interrupted write); "
                    "it is dropped and will be overwritten"
                )
            repair_tail(log, contents.good_bytes)
            self._history = list(contents.records)
            self.validated_best = validated_best(out, self._history)
            atomic_write_text(out / SETTINGS_NAME, json.dumps(
                to_jsonable({**self._settings_map, "settings_hash": self.settings_hash}), indent=2) + "\n")
        except BaseException:
            self.close()
            raise
        best = best_index(self._history)
        if best is not None:
            self._write_best(self._history[best])

    def _check_record(self, r: EvaluationRecord, log: Path) -> None:
        where = f"{log}: line {r.iteration}"
        if r.settings_hash != self.settings_hash:
            raise LogError(f"{where}: written with other settings (hash {r.settings_hash}, now "
                           f"{self.settings_hash}); resume with the original options")
        names = self.problem.space.names
        if tuple(r.x) != names:
            raise LogError(f"{where}: parameters {', '.join(r.x)} do not match the space ({', '.join(names)})")
        try:
            self.problem.space.validate(self._x_vector(r))
        except ParamsError as exc:
            raise LogError(f"{where}: {exc}") from None

    def _x_vector(self, r: EvaluationRecord) -> np.ndarray:
        return np.array([r.x[n] for n in self.problem.space.names], dtype=float)

    def _write_best(self, record: EvaluationRecord) -> None:
        if self.out_dir is not None and self.validated_best is None:
            params_file(record, self.planner, self.track_name, self.settings.objective_kind).save(
                self.out_dir / BEST_NAME
            )

    def write_summary(self) -> None:
        """Write ``summary.json`` (nothing in memory)."""
        if self.out_dir is None:
            return
        atomic_write_text(self.out_dir / SUMMARY_NAME, json.dumps(self.result().summary(), indent=2) + "\n")

    def write_outputs(self) -> None:
        """Write ``summary.json`` and ``convergence.png`` (nothing in memory).

        The figure is drawn by :mod:`vpbo.viz.tuning` through
        :meth:`TuningResult.save_figure <vpbo.tuning.result.TuningResult.save_figure>`;
        :meth:`run` writes only the summary.
        """
        if self.out_dir is None:
            return
        self.write_summary()
        result = self.result()
        if result.history:
            result.save_figure(self.out_dir / FIGURE_NAME)

    def close(self) -> None:
        """Release the log file."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self) -> TuningStudy:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        best = self.best
        where = "in memory" if self.out_dir is None else str(self.out_dir)
        text = (f"TuningStudy({self.planner} on {self.track_name!r}, {self.settings.objective_kind}: "
                f"{self.n_evaluations} evaluations")
        if best is not None:
            text += f", best J {best.J:.3f} at iteration {best.iteration}"
        return text + f"; {where})"

    def _repr_html_(self) -> str:
        where = "in memory" if self.out_dir is None else str(self.out_dir)
        return self.result()._repr_html_(f"TuningStudy: {self.planner} on {self.track_name}, "
                                         f"objective {self.settings.objective_kind} ({where})")

    def plot(self, ax: Axes | None = None, *, title: str | None = None) -> Axes:
        """Draw the convergence of the run so far (see :meth:`TuningResult.plot`).

        Parameters
        ----------
        ax
            Axes to draw onto; a new pyplot figure when ``None``.
        title
            Axes title; by default planner, track and objective.

        Returns
        -------
        matplotlib.axes.Axes
        """
        return self.result().plot(ax, title=title)

    # -- state -------------------------------------------------------------

    @property
    def history(self) -> tuple[EvaluationRecord, ...]:
        """Every evaluation so far, in log order."""
        return tuple(self._history)

    @property
    def n_evaluations(self) -> int:
        """Number of finished evaluations."""
        return len(self._history)

    @property
    def best(self) -> EvaluationRecord | None:
        """The best successful evaluation so far."""
        i = best_index(self._history)
        return None if i is None else self._history[i]

    def result(self) -> TuningResult:
        """The run so far as a :class:`TuningResult`."""
        return TuningResult(
            self.track_name, self.planner, self.settings.objective_kind, tuple(self._history),
            self._session_wall, self._session_evals, self.out_dir,
        )

    # -- the loop ----------------------------------------------------------

    def _record(self, asked: int, x: np.ndarray, outcome: EvaluationOutcome) -> EvaluationRecord:
        return EvaluationRecord.from_outcome(
            outcome, iteration=len(self._history) + 1, asked=asked, x=self.problem.x_by_name(x),
            theta=self.problem.theta(x).to_dict(), seed=self.settings.optimizer.seed,
            settings_hash=self.settings_hash,
            finished=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        )

    def record_outcome(self, asked: int, x: Trial | np.ndarray, outcome: EvaluationOutcome) -> EvaluationRecord:
        """Tell the optimizer an evaluation made outside :meth:`run` and append it to the log.

        Parameters
        ----------
        asked
            1-based order in which the point was proposed.
        x
            The optimizer's pending trial (it stops being pending), or the point,
            shape ``(d,)``, exactly as the optimizer proposed it.
        outcome
            Its evaluation.

        Returns
        -------
        EvaluationRecord
            The record appended (``best.json`` is replaced when it improves).
        """
        record = self._record(asked, x.x if isinstance(x, Trial) else x, outcome)
        self._accept(record, x)
        self._session_evals += 1
        return record

    def _accept(self, record: EvaluationRecord, x: Trial | np.ndarray) -> bool:
        previous = self.best
        self.optimizer.tell(x, record.J, record.failed)
        if self._writer is not None:
            self._writer.append(record)
        self._history.append(record)
        improved = record.ok and (previous is None or record.J < previous.J)
        if improved:
            self._write_best(record)
        return improved

    def _submit(self, ex: cf.Executor, x: np.ndarray) -> cf.Future[EvaluationOutcome]:
        try:
            return ex.submit(self.evaluator, tuple(float(v) for v in x))
        except BrokenProcessPool as exc:
            raise VpboError(
                f"a worker process died ({exc}); the log holds {len(self._history)} evaluations, "
                "continue with --resume"
            ) from None

    def _fill(self, ex: cf.Executor, flight: _Flight, limit: int, iterations: int) -> bool:
        """Submit evaluations up to ``limit`` in flight and ``iterations`` in all; whether any is in flight.

        An evaluation to retry after its worker died runs alone: it is submitted
        once nothing else is in flight, and nothing new is asked meanwhile.
        """
        if flight.retries:
            if not flight.pending:
                asked, trial = flight.retries.pop(0)
                flight.pending[self._submit(ex, trial.x)] = (asked, trial)
            return bool(flight.pending)
        while len(flight.pending) < limit and len(self._history) + len(flight.pending) < iterations:
            (trial,) = self.optimizer.ask(1)
            self._asked += 1
            flight.pending[self._submit(ex, trial.x)] = (self._asked, trial)
        return bool(flight.pending)

    def _outcome(
        self, fut: cf.Future[EvaluationOutcome], asked: int, trial: Trial, flight: _Flight
    ) -> EvaluationOutcome | None:
        """The outcome of a finished evaluation; ``None`` when its worker died and it is to be retried.

        A broken process pool fails every evaluation in flight, not only the one
        that killed it, so each is evaluated again alone (:data:`WORKER_RETRIES`
        times): a second death is then certainly its own, and it is recorded as
        failed.
        """
        try:
            return fut.result()
        except Exception as exc:
            if not is_worker_death(exc):
                raise
            death = exc
        flight.deaths[asked] = flight.deaths.get(asked, 0) + 1
        if flight.deaths[asked] <= WORKER_RETRIES:
            self._warn(f"a worker process died during evaluation {asked} ({death}); evaluating it again, alone")
            flight.retries.append((asked, trial))
            return None
        self._warn(f"a worker process died again during evaluation {asked}, which ran "
                   "alone; it is recorded as failed (reason: worker died)")
        return EvaluationOutcome(
            J=float(self.problem.objective.J_fail), failed=True, status="error",
            reason=f"worker died: {type(death).__name__}: {death}"[:500], worker="dead")

    def run(
        self,
        iterations: int,
        executor: cf.Executor | None = None,
        max_in_flight: int | None = None,
        callback: Callable[[EvaluationRecord, TuningStudy], None] | None = None,
    ) -> TuningResult:
        """Evaluate until the log holds ``iterations`` evaluations.

        Parameters
        ----------
        iterations
            Total number of evaluations of the run (those already in a resumed
            log count).
        executor
            Where evaluations run; ``None`` runs them one by one in this
            process. The caller owns the executor.
        max_in_flight
            Evaluations running at once (default: the executor's ``workers``
            attribute, as :class:`~vpbo.tuning.executors.ProcessPool` has, else 1).
        callback
            Called after every evaluation with its record and the study.

        Returns
        -------
        The run so far (also after an interruption, the exception re-raised);
        ``summary.json`` is written in both cases.
        """
        check_value(iterations, Integer(0), "iterations")
        ex: cf.Executor = executor if executor is not None else InlineExecutor()
        limit = max_in_flight if max_in_flight is not None else int(getattr(ex, "workers", 1) or 1)
        if limit < 1:
            raise ConfigError(f"max_in_flight must be >= 1, got {limit}")
        t0 = time.perf_counter()
        flight = _Flight()
        finished = False
        try:
            while self._fill(ex, flight, limit, iterations):
                done, _ = cf.wait(list(flight.pending), return_when=cf.FIRST_COMPLETED)
                for fut in sorted(done, key=lambda f: flight.pending[f][0]):
                    asked, trial = flight.pending.pop(fut)
                    outcome = self._outcome(fut, asked, trial, flight)
                    if outcome is None:
                        continue
                    record = self._record(asked, trial.x, outcome)
                    self._accept(record, trial)
                    self._session_evals += 1
                    if callback is not None:
                        callback(record, self)
            finished = True
        finally:
            for fut in flight.pending:
                fut.cancel()
            self.optimizer.forget_pending()
            self._session_wall += time.perf_counter() - t0
            if finished:
                self.write_summary()
            else:
                with contextlib.suppress(Exception):
                    self.write_summary()
        return self.result()
