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
workers' busy time spent compiling. Loading the stage functions from the
disk cache takes about 15 ms, so every evaluation loads them itself: no
process-wide state, exact accounting, and the same behaviour on every kind
of executor.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import datetime as _dt
import hashlib
import json
import os
import time
import warnings
from collections.abc import Callable, Mapping
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vpbo._config import atomic_write_text, to_jsonable
from vpbo.bo import BayesianOptimizer, Trial
from vpbo.errors import ConfigError, LogError, ParamsError, VpboError, show
from vpbo.planner.theta import default_params
from vpbo.race import RaceSetup
from vpbo.tuning.evaluation import ClosedLoopEvaluator, EvaluationOutcome, Evaluator
from vpbo.tuning.executors import InlineExecutor, is_worker_death
from vpbo.tuning.log import LOG_NAME, EvaluationRecord, LogWriter, TuningLogWarning, read_log, repair_tail
from vpbo.tuning.problem import TuningProblem
from vpbo.tuning.result import (
    BEST_NAME,
    FIGURE_NAME,
    SETTINGS_NAME,
    SUMMARY_NAME,
    TuningResult,
    best_index,
    params_file,
    validated_best,
)
from vpbo.tuning.settings import TuningSettings

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["TuningStudy"]

WORKER_RETRIES = 1
"""Times an evaluation whose worker process died is evaluated again before it is recorded as failed [-]."""


def _settings_digest(track: str, planner: str, settings: Mapping[str, Any], smooth: float | None = None) -> str:
    extra = {} if smooth is None else {"track_smooth": smooth}
    body = json.dumps({"track": track, "planner": planner, "settings": settings, **extra}, sort_keys=True)
    return hashlib.sha256(body.encode()).hexdigest()[:16]


def _first_difference(a: Any, b: Any, prefix: str = "") -> str | None:
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        for key in sorted(set(a) | set(b)):
            where = f"{prefix}.{key}" if prefix else str(key)
            if key not in a or key not in b:
                return where
            diff = _first_difference(a[key], b[key], where)
            if diff is not None:
                return diff
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return prefix
        for i, (u, v) in enumerate(zip(a, b)):
            diff = _first_difference(u, v, f"{prefix}[{i}]")
            if diff is not None:
                return diff
        return None
    return None if a == b else prefix


def _lookup(data: Any, path: str) -> Any:
    cur = data
    for part in path.replace("[", ".[").split("."):
        if not part:
            continue
        try:
            cur = cur[int(part[1:-1])] if part.startswith("[") else cur[part]
        except (KeyError, IndexError, TypeError, ValueError):
            return "<absent>"
    return cur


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
        Receives warnings about the log (default: :func:`warnings.warn` with
        :class:`TuningLogWarning`).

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
        self.problem = TuningProblem.from_settings(setup, settings)
        self.settings = settings
        self.track_name = setup.track.name
        self.planner = setup.planner
        self._settings_map = {
            "track": self.track_name, "planner": self.planner, "settings": settings.to_dict(),
        }
        optimizer_config = settings.optimizer
        if settings.start_from_default:
            x0 = self.problem.point(default_params(setup.planner).theta)
            pts = (tuple(float(v) for v in x0),) + optimizer_config.initial_points
            optimizer_config = replace(optimizer_config, initial_points=pts)
        self.evaluator: Evaluator = evaluator if evaluator is not None else ClosedLoopEvaluator(self.problem)
        self._warn = on_warning or (lambda msg: warnings.warn(msg, TuningLogWarning, stacklevel=3))
        if setup.track.smooth is not None:  # a smoothed track: recorded, so that a resume must smooth it too
            self._settings_map["track_smooth"] = setup.track.smooth
        self.settings_hash = _settings_digest(self.track_name, self.planner, self._settings_map["settings"],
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
            [self._x_vector(r) for r in self._history], [r.J for r in self._history],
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
            self._check_settings(out / SETTINGS_NAME, log)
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

    def _check_settings(self, path: Path, log: Path) -> None:
        if path.exists():
            try:
                stored = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                raise LogError(f"{path}: not a valid settings file") from None
            keys = ("track", "planner", "settings", "track_smooth")
            stored = {k: stored[k] for k in keys if k in stored}
            diff = _first_difference(stored, to_jsonable(self._settings_map))
            if diff is not None:
                raise LogError(
                    f"{log}: the run was started with {diff} = {json.dumps(_lookup(stored, diff))}, now "
                    f"{json.dumps(_lookup(to_jsonable(self._settings_map), diff))}; resume with the original options"
                )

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
            Evaluations running at once (default: the executor's
            ``_max_workers`` if it has one, else 1).
        callback
            Called after every evaluation with its record and the study.

        Returns
        -------
        The run so far (also after an interruption, the exception re-raised);
        ``summary.json`` is written in both cases.
        """
        if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 0:
            raise ConfigError(f"iterations must be an integer >= 0, got {show(iterations)}")
        ex: cf.Executor = executor if executor is not None else InlineExecutor()
        limit = max_in_flight if max_in_flight is not None else int(getattr(ex, "_max_workers", 1) or 1)
        if limit < 1:
            raise ConfigError(f"max_in_flight must be >= 1, got {limit}")
        t0 = time.perf_counter()
        pending: dict[cf.Future[EvaluationOutcome], tuple[int, Trial]] = {}
        deaths: dict[int, int] = {}
        # Evaluations whose worker died. A broken process pool fails every evaluation in
        # flight, not only the one that killed it, so each is evaluated again alone: a
        # second death is then certainly its own.
        retries: list[tuple[int, Trial]] = []
        finished = False
        try:
            while True:
                if retries:
                    if not pending:
                        asked, trial = retries.pop(0)
                        pending[self._submit(ex, trial.x)] = (asked, trial)
                else:
                    while len(pending) < limit and len(self._history) + len(pending) < iterations:
                        (trial,) = self.optimizer.ask(1)
                        self._asked += 1
                        pending[self._submit(ex, trial.x)] = (self._asked, trial)
                if not pending:
                    break
                done, _ = cf.wait(list(pending), return_when=cf.FIRST_COMPLETED)
                for fut in sorted(done, key=lambda f: pending[f][0]):
                    asked, trial = pending.pop(fut)
                    try:
                        outcome = fut.result()
                    except Exception as exc:
                        if not is_worker_death(exc):
                            raise
                        deaths[asked] = deaths.get(asked, 0) + 1
                        if deaths[asked] <= WORKER_RETRIES:
                            self._warn(f"a worker process died during evaluation {asked} ({exc}); "
                                       "evaluating it again, alone")
                            retries.append((asked, trial))
                            continue
                        outcome = EvaluationOutcome(
                            J=float(self.problem.objective.J_fail), failed=True, status="error",
                            reason=f"worker died: {type(exc).__name__}: {exc}"[:500], worker="dead")
                        self._warn(f"a worker process died again during evaluation {asked}, which ran "
                                   "alone; it is recorded as failed (reason: worker died)")
                    record = self._record(asked, trial.x, outcome)
                    self._accept(record, trial)
                    self._session_evals += 1
                    if callback is not None:
                        callback(record, self)
            finished = True
        finally:
            for fut in pending:
                fut.cancel()
            self.optimizer.forget_pending()
            self._session_wall += time.perf_counter() - t0
            if finished:
                self.write_summary()
            else:
                with contextlib.suppress(Exception):
                    self.write_summary()
        return self.result()
