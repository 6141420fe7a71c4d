"""The evaluation log ``evaluations.jsonl``: its record format, reading, repair and appending.

One JSON object per evaluation (:class:`EvaluationRecord`), appended,
flushed and fsync'd the moment the evaluation finishes (:class:`LogWriter`).
A run killed with SIGKILL loses at most the evaluations in flight. An
unparseable *last* line (a write cut short) is reported by :func:`read_log`
and cut off by :func:`repair_tail`; an unparseable line anywhere else is a
:class:`~vpbo.errors.LogError` naming the file and line.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from vpbo._config import to_jsonable
from vpbo.errors import LogError, show
from vpbo.tuning.evaluation import EvaluationOutcome

__all__ = [
    "LOG_NAME", "EvaluationRecord", "LogContents", "LogWriter", "TuningLogWarning", "read_log", "repair_tail",
    "theta_text",
]

LOG_NAME = "evaluations.jsonl"
"""File name of the evaluation log in a study's directory."""


class TuningLogWarning(UserWarning):
    """A recoverable problem with a tuning log (a truncated last line)."""


def theta_text(theta: Mapping[str, float]) -> str:
    """θ as ``name=value`` pairs (integers as they are, the rest with 4 significant digits)."""
    return " ".join(f"{k}={v}" if isinstance(v, int) else f"{k}={v:.4g}" for k, v in theta.items())


@dataclass(frozen=True)
class EvaluationRecord:
    """One line of ``evaluations.jsonl``.

    Attributes
    ----------
    iteration
        1-based position in the log (the order the optimizer was told).
    asked
        1-based order in which the point was proposed (differs from
        ``iteration`` only with several evaluations in flight).
    x
        The point of the search space, by dimension name.
    theta
        The planner's θ, by name (``N_p`` in stages).
    J
        Objective value [s] (``J_fail`` when failed).
    failed
        Whether the evaluation failed.
    status
        ``"ok"``, ``"failed"`` or ``"error"``.
    reason
        Failure reason, or ``None``.
    failed_lap
        Lap index of the failure (0 is the first warm-up lap), or ``None``.
    lap_time
        Mean lap time of the timed laps [s]; ``None`` when failed.
    lap_times
        Lap time of every lap driven, warm-up first [s] (``None`` unfinished).
    terms
        Objective terms of the lap that set ``J``.
    laps
        Per-lap scores (:meth:`LapScore.to_json`).
    wall_time, compile_time, load_time, build_time, race_time
        Timings of the evaluation in its worker [s].
    worker
        Worker identity.
    seed
        The run's seed.
    settings_hash
        Hash of the run's settings, track and planner.
    versions
        Package versions in the worker.
    finished
        UTC time the record was written (ISO 8601).
    """

    iteration: int
    asked: int
    x: dict[str, float]
    theta: dict[str, float]
    J: float
    failed: bool
    status: str
    reason: str | None
    failed_lap: int | None
    lap_time: float | None
    lap_times: tuple[float | None, ...]
    terms: dict[str, float | None]
    laps: tuple[dict[str, Any], ...]
    wall_time: float
    compile_time: float
    load_time: float
    build_time: float
    race_time: float
    worker: str
    seed: int
    settings_hash: str
    versions: dict[str, str]
    finished: str

    @classmethod
    def from_outcome(
        cls, outcome: EvaluationOutcome, *, iteration: int, asked: int, x: dict[str, float],
        theta: dict[str, float], seed: int, settings_hash: str, finished: str,
    ) -> EvaluationRecord:
        """The record of an evaluation's outcome.

        The fields the record shares with :class:`~vpbo.tuning.evaluation.EvaluationOutcome`
        are taken from ``outcome`` (lap scores and terms in their JSON form);
        ``lap_time`` is the mean of the timed laps (``None`` when failed) and
        ``lap_times`` the time of every lap driven.

        Parameters
        ----------
        outcome
            What the evaluator returned.
        iteration, asked
            1-based position in the log and in the order of proposals.
        x, theta
            The point of the space and the planner's θ, by name.
        seed, settings_hash
            The run's seed and settings hash.
        finished
            UTC time of the record (ISO 8601).
        """
        shared: dict[str, Any] = {name: getattr(outcome, name) for name in _OUTCOME_FIELDS}
        shared.update(
            J=float(outcome.J), failed=bool(outcome.failed), terms=to_jsonable(outcome.terms),
            laps=tuple(s.to_dict() for s in outcome.laps), versions=dict(outcome.versions),
        )
        timed = [s for s in outcome.laps if s.timed]
        lap_time = None
        if not outcome.failed and timed:
            lap_time = float(np.mean([s.lap_time for s in timed]))
        return cls(
            iteration=iteration, asked=asked, x=x, theta=theta, lap_time=lap_time,
            lap_times=tuple(s.lap_time if math.isfinite(s.lap_time) else None for s in outcome.laps),
            seed=seed, settings_hash=settings_hash, finished=finished, **shared,
        )

    def to_json(self) -> str:
        """The record as one JSON line (no trailing newline)."""
        return json.dumps(to_jsonable(asdict(self)), allow_nan=False, separators=(",", ":"))

    @classmethod
    def from_dict(cls, data: Any, where: str) -> EvaluationRecord:
        """Validate a parsed log line.

        Raises
        ------
        LogError
            A missing or ill-typed field; the message starts with ``where``.
        """
        if not isinstance(data, dict):
            raise LogError(f"{where}: expected a JSON object")
        names = [f.name for f in fields(cls)]
        missing = [n for n in names if n not in data]
        if missing:
            raise LogError(f"{where}: missing field {show(missing[0])}")
        try:
            J = float(data["J"])
            if not math.isfinite(J):
                raise ValueError("J")
            x = {str(k): float(v) for k, v in dict(data["x"]).items()}
            theta = {str(k): float(v) for k, v in dict(data["theta"]).items()}
            lap_time = None if data["lap_time"] is None else float(data["lap_time"])
            lap_times = tuple(None if v is None else float(v) for v in data["lap_times"])
            values = dict(data)
            values.update(
                iteration=int(data["iteration"]), asked=int(data["asked"]), x=x, theta=theta, J=J,
                failed=bool(data["failed"]), status=str(data["status"]),
                reason=None if data["reason"] is None else str(data["reason"]),
                failed_lap=None if data["failed_lap"] is None else int(data["failed_lap"]),
                lap_time=lap_time, lap_times=lap_times, terms=dict(data["terms"]),
                laps=tuple(dict(v) for v in data["laps"]), seed=int(data["seed"]),
                versions={str(k): str(v) for k, v in dict(data["versions"]).items()},
                settings_hash=str(data["settings_hash"]), worker=str(data["worker"]),
                finished=str(data["finished"]),
            )
            for key in ("wall_time", "compile_time", "load_time", "build_time", "race_time"):
                values[key] = float(data[key])
            extra = sorted(set(values) - set(names))
            if extra:
                raise LogError(f"{where}: unknown field {show(extra[0])}")
            return cls(**values)
        except LogError:
            raise
        except (TypeError, ValueError, AttributeError) as exc:
            raise LogError(f"{where}: invalid record ({exc})") from None

    @property
    def ok(self) -> bool:
        """Whether the evaluation succeeded."""
        return not self.failed

    def __repr__(self) -> str:
        status = f"failed: {self.reason}" if self.failed else "ok"
        lap = "" if self.lap_time is None else f", lap {self.lap_time:.3f} s"
        theta = theta_text(self.theta)
        return f"EvaluationRecord(iteration {self.iteration}: J {self.J:.3f}, {status}{lap}; θ {theta})"


_OUTCOME_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(EvaluationOutcome))
"""The fields a record shares with :class:`~vpbo.tuning.evaluation.EvaluationOutcome`."""

_missing = sorted(set(_OUTCOME_FIELDS) - {f.name for f in fields(EvaluationRecord)})
if _missing:  # pragma: no cover - a programming error caught at import
    raise TypeError(f"EvaluationRecord lacks the outcome field(s) {', '.join(_missing)}")


@dataclass(frozen=True)
class LogContents:
    """A parsed evaluation log.

    Attributes
    ----------
    records
        The valid records, in file order.
    good_bytes
        Length of the valid prefix of the file [bytes].
    truncated_line
        1-based number of an unparseable last line that was dropped, or ``None``.
    """

    records: tuple[EvaluationRecord, ...]
    good_bytes: int
    truncated_line: int | None


def read_log(path: str | os.PathLike[str]) -> LogContents:
    """Read an evaluation log.

    Parameters
    ----------
    path
        The JSONL file.

    Returns
    -------
    The records; an unparseable last line (a write cut short by a crash) is
    dropped and reported in :attr:`LogContents.truncated_line`.

    Raises
    ------
    LogError
        The file cannot be read, or a line other than the last is not a
        valid record (the message names the file and the line number).
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        return LogContents((), 0, None)
    except OSError as exc:
        raise LogError(f"{p}: cannot read ({exc.strerror})") from None
    records: list[EvaluationRecord] = []
    pos = 0
    line_no = 0
    while pos < len(data):
        end = data.find(b"\n", pos)
        last = end < 0 or data[end + 1:].strip(b"\x00 \t\r\n") == b""
        chunk = data[pos:] if end < 0 else data[pos:end]
        line_no += 1
        where = f"{p}: line {line_no}"
        try:
            text = chunk.decode("utf-8")
            parsed = json.loads(text)
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
            if last:
                return LogContents(tuple(records), pos, line_no)
            raise LogError(f"{where}: not a valid JSON record") from None
        # A write cut short never leaves a whole JSON object: a record that
        # parses but is incomplete or wrong is damage, not a torn write.
        record = EvaluationRecord.from_dict(parsed, where)
        if record.iteration != len(records) + 1:
            raise LogError(f"{where}: iteration {record.iteration}, expected {len(records) + 1}")
        records.append(record)
        if end < 0:
            pos = len(data)
            break
        pos = end + 1
        if last:
            break
    return LogContents(tuple(records), pos if pos <= len(data) else len(data), None)


def repair_tail(path: Path, good_bytes: int) -> None:
    """Cut ``path`` to its valid prefix and make it end with a newline.

    Parameters
    ----------
    path
        The log.
    good_bytes
        Length of its valid prefix [bytes] (:attr:`LogContents.good_bytes`).
    """
    with open(path, "r+b") as fh:
        size = fh.seek(0, os.SEEK_END)
        changed = False
        if good_bytes < size:
            fh.truncate(good_bytes)
            changed = True
        if good_bytes > 0:
            fh.seek(good_bytes - 1)
            if fh.read(1) != b"\n":
                fh.seek(0, os.SEEK_END)
                fh.write(b"\n")
                changed = True
        if changed:
            fh.flush()
            os.fsync(fh.fileno())


class LogWriter:
    """Appends records to the log with flush + fsync, holding an advisory lock."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fh = open(path, "ab")
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not on POSIX
            return
        try:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._fh.close()
            raise LogError(f"{path}: another process is writing this log") from None

    def append(self, record: EvaluationRecord) -> None:
        """Write ``record`` as one line and make it durable (flush + fsync)."""
        self._fh.write(record.to_json().encode("utf-8") + b"\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        """Close the file (and release the lock)."""
        self._fh.close()
