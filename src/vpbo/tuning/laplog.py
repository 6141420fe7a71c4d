"""Lap logs of a real car: the CSV format, and scoring one with the objective of ``vpbo tune``.

A lap log is a CSV file with a header line naming at least the columns

``time``
    Seconds since the car was released, standing, at the start line (the start of the reference line,
    where the simulator starts too): 0 at the release, increasing.
``x``, ``y``
    Position of the car's reference point [m] in the track's frame (the map frame of a track made
    with ``vpbo tracks from-map``).
``yaw``
    Heading [rad] (read and checked; the objective does not use it).
``speed``
    Forward speed [m/s].

in any order (other columns are ignored), one row per sample, at least :data:`MIN_ROWS` rows,
every value finite. Log often enough that a fast lap moves less than the objective's drift bound
``d_ub`` (0.6 m) between rows: at 12 m/s, more than 20 rows per second. Rows missing from a log (a
gap longer than :data:`GAP_FACTOR` times the median interval, over which the car moved no further
than its speed allows) are filled in by straight lines at the median interval before the log is
scored (:func:`fill_gaps`): a dropped message is not a jump of the localisation, which the drift
bound is there to catch; a step longer than the speed allows is kept, and over ``d_ub`` the lap fails
with ``drift``.

:func:`score_lap_log` scores a log exactly as an evaluation on the simulator is scored
(:class:`~vpbo.tuning.evaluation.ClosedLoopEvaluator`, :func:`~vpbo.tuning.scoring.score_race`):
laps are counted on the track's centerline from the start line, the distance to the reference
line is measured along the way, a lap fails when the car's reference point leaves the track
(``off_track``), when the car stalls (slower than the stall speed for the stall time) or when a
lap takes longer than the lap timeout; the first ``laps.warmup + laps.timed`` laps are scored and
the rest of the log is ignored. :func:`write_lap_log` writes the log of a simulated race in this
format (full precision), which scores to the same value as the race itself.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vpbo._config import atomic_write_text
from vpbo._config.tables import read_number_table
from vpbo.errors import LogError
from vpbo.objective import LapObservation
from vpbo.race import RaceLog
from vpbo.race.stepper import TRACK_WINDOW as _TRACK_WINDOW
from vpbo.tuning.evaluation import EvaluationOutcome, package_versions
from vpbo.tuning.problem import TuningProblem
from vpbo.tuning.scoring import score_observations

__all__ = ["GAP_FACTOR", "LAP_LOG_COLUMNS", "MIN_ROWS", "LapLog", "fill_gaps", "read_lap_log", "score_lap_log",
           "write_lap_log"]

LAP_LOG_COLUMNS = ("time", "x", "y", "yaw", "speed")
"""The columns a lap log must have (units s, m, m, rad, m/s)."""

MIN_ROWS = 10
"""Fewest rows of a lap log [-]."""

GAP_FACTOR = 2.0
"""An interval between rows longer than this many median intervals is a gap (:func:`fill_gaps`) [-]."""

_GAP_SLACK = 0.05
"""Distance [m] beyond the speed's reach within which a step over a gap counts as driven (noise)."""


@dataclass(frozen=True, eq=False)
class LapLog:
    """A lap log (format in the module docstring).

    Attributes
    ----------
    time, x, y, yaw, speed
        (T,) columns [s, m, m, rad, m/s].
    source
        The file, for messages.
    """

    time: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    speed: np.ndarray
    source: str = "<lap log>"

    def write(self, path: str | os.PathLike[str]) -> None:
        """Write the log as CSV (full precision), atomically.

        Parameters
        ----------
        path
            Destination file.
        """
        cols = np.column_stack([self.time, self.x, self.y, self.yaw, self.speed])
        lines = [",".join(LAP_LOG_COLUMNS)] + [",".join(repr(float(v)) for v in row) for row in cols]
        atomic_write_text(path, "\n".join(lines) + "\n")


def read_lap_log(path: str | os.PathLike[str]) -> LapLog:
    """Read and check a lap log.

    Parameters
    ----------
    path
        The CSV file.

    Returns
    -------
    LapLog

    Raises
    ------
    LogError
        Unreadable file, a missing column, a value that is not a finite number, fewer than
        :data:`MIN_ROWS` rows, or times that do not increase from a start in ``[0, ∞)``; the
        message names the file (and the line).
    """
    p = Path(path)
    where = f"lap log {p}"
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise LogError(f"{where}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise LogError(f"{where}: cannot read ({exc})") from None
    arr = read_number_table(text, where, LAP_LOG_COLUMNS, min_rows=MIN_ROWS)
    t = arr[:, 0]
    if t[0] < 0:
        raise LogError(f"{where}: time starts at {t[0]:g} s; it must be seconds since the car was released (>= 0)")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        raise LogError(f"{where}: line {int(bad[0]) + 3}: time {t[bad[0] + 1]:g} s does not increase "
                       f"(previous {t[bad[0]]:g} s)")
    return LapLog(t, arr[:, 1], arr[:, 2], arr[:, 3], arr[:, 4], where)


def write_lap_log(log: RaceLog, path: str | os.PathLike[str]) -> None:
    """Write the lap log of a simulated race (every logged sample, full precision), atomically.

    Parameters
    ----------
    log
        The race.
    path
        Destination CSV file.
    """
    t, x, y, psi, vx = (log.column(n) for n in ("t", "x", "y", "psi", "vx"))
    LapLog(t, x, y, psi, vx, source=log.controller).write(path)


def fill_gaps(lap_log: LapLog) -> LapLog:
    """``lap_log`` with its gaps filled: rows at the median interval on the straight line (and the linear speed and
    heading) between two rows more than :data:`GAP_FACTOR` median intervals apart, where the step between them is
    at most what the faster of their speeds covers in the interval, 1.5 times over, plus 5 cm.

    Returns
    -------
    LapLog
        ``lap_log`` itself when it has no such gap, else a new log with the rows added (the source kept).
    """
    t = lap_log.time
    if t.size < 3:
        return lap_log
    dt = np.diff(t)
    nominal = float(np.median(dt))
    step = np.hypot(np.diff(lap_log.x), np.diff(lap_log.y))
    reach = 1.5 * np.maximum(np.abs(lap_log.speed[:-1]), np.abs(lap_log.speed[1:])) * dt + _GAP_SLACK
    gaps = np.nonzero((dt > GAP_FACTOR * nominal) & (step <= reach))[0]
    if not nominal > 0.0 or gaps.size == 0:
        return lap_log
    cols = [lap_log.time, lap_log.x, lap_log.y, np.unwrap(lap_log.yaw), lap_log.speed]
    pieces: list[list[np.ndarray]] = [[] for _ in cols]
    start = 0
    for i in (int(g) for g in gaps):
        k = int(math.ceil(dt[i] / nominal))
        w = np.arange(1, k) / k
        for piece, col in zip(pieces, cols):
            piece.append(col[start: i + 1])
            piece.append(col[i] + w * (col[i + 1] - col[i]))
        start = i + 1
    for piece, col in zip(pieces, cols):
        piece.append(col[start:])
    time, x, y, yaw, speed = (np.concatenate(piece) for piece in pieces)
    return LapLog(time, x, y, yaw, speed, lap_log.source)


def _observations(problem: TuningProblem, lap_log: LapLog, n_laps: int) -> tuple[list[LapObservation], int, bool]:
    """The observations of the laps in the log, the number completed, and whether the last one failed."""
    setup, race = problem.setup, problem.race
    track, curve = setup.track, setup.reference.curve
    s0 = float(curve.wrap(race.start_s))
    c_prev = float(track.project(np.asarray(curve.position(s0), dtype=float))[0])
    r_s, progress, length = s0, 0.0, track.length
    lap_index, lap_start_t, lap_start_row = 0, 0.0, 0
    stall_since: float | None = None
    points: list[tuple[float, float, float]] = []
    laps: list[tuple[int, int, float, str | None]] = []  # (first row, end row, lap time, failure)
    failure: str | None = None
    for t, x, y, v in zip(lap_log.time, lap_log.x, lap_log.y, lap_log.speed):
        t, x, y = float(t), float(x), float(y)
        c_u, _ = track.centerline.locate(x, y, c_prev, _TRACK_WINDOW)
        progress += c_u - c_prev
        c_prev = c_u % length
        r_u, d = curve.locate(x, y, r_s, _TRACK_WINDOW)
        r_s = r_u % curve.length
        points.append((x, y, float(d)))
        if not bool(track.is_inside(np.array([x, y]), s_hint=np.array(c_prev))):
            failure = "off_track"
        elif v < race.stall_speed and t > 1.0:
            stall_since = t if stall_since is None else stall_since
            if t - stall_since >= race.stall_time:
                failure = "stall"
        else:
            stall_since = None
        if failure is None and t - lap_start_t > race.lap_timeout:
            failure = "timeout"
        if failure is not None:
            laps.append((lap_start_row, len(points), math.nan, failure))
            break
        if progress >= (lap_index + 1) * length:
            laps.append((lap_start_row, len(points), t - lap_start_t, None))
            lap_index += 1
            lap_start_t, lap_start_row = t, len(points)
            if lap_index >= n_laps:
                break
    completed = sum(1 for lap in laps if lap[3] is None)
    ended_failed = failure is not None
    if not ended_failed and completed < n_laps and lap_start_row < len(points):
        laps.append((lap_start_row, len(points), math.nan, "unfinished"))
    arr = np.array(points).reshape(-1, 3)
    obs = []
    for start, end, lap_time, why in laps:
        rows = arr[max(start - 1, 0):end]
        obs.append(LapObservation(lap_time=lap_time, d=rows[:, 2], points=rows[:, :2], failure=why))
    return obs, completed, ended_failed


def score_lap_log(problem: TuningProblem, lap_log: LapLog | None, failed: str | None = None) -> EvaluationOutcome:
    """Score a lap log of θ driven on the car, as :class:`~vpbo.tuning.evaluation.ClosedLoopEvaluator` scores a race.

    Parameters
    ----------
    problem
        The tuning problem (track, reference line, objective, laps, closed-loop limits).
    lap_log
        The log, or ``None`` with ``failed``.
    failed
        Why the run failed (``"off_track"``, ``"spin"``, ``"crash"``, ...), as told by the team, or
        ``None``. With a log, the laps it completed are scored and the lap after them fails with
        this reason; without a log the evaluation fails with it and has no laps.

    Returns
    -------
    EvaluationOutcome
        ``J``, failure, terms and the lap scores; ``wall_time`` and ``race_time`` are the log's
        duration [s], ``worker`` names the log.

    Raises
    ------
    LogError
        Neither a log nor a reason, a log with no completed lap, or, without ``failed``, a log
        that ends before the run's laps are done without a failure in it.
    """
    versions = package_versions()
    n_laps = problem.laps.warmup + problem.laps.timed
    if lap_log is None:
        if not failed:
            raise LogError("give a lap log or a failure reason")
        return EvaluationOutcome(J=float(problem.objective.J_fail), failed=True, status="failed", reason=failed,
                                 worker="car", versions=versions)
    obs, completed, ended_failed = _observations(problem, fill_gaps(lap_log), n_laps)
    where = lap_log.source
    if failed:
        if obs and obs[-1].failure is not None:
            obs[-1] = LapObservation(obs[-1].lap_time, obs[-1].d, obs[-1].points, failed)
        elif completed < n_laps or not obs:
            obs.append(LapObservation(math.nan, np.zeros(0), np.zeros((0, 2)), failed))
        else:
            obs[-1] = LapObservation(math.nan, obs[-1].d, obs[-1].points, failed)
    elif completed == 0 and not ended_failed:
        raise LogError(f"{where}: no completed lap (the car covered {_covered(obs):.1f} m of the "
                       f"{problem.setup.track.length:.1f} m lap from the start line); "
                       "check the start and the frame, or tell --failed REASON")
    elif completed < n_laps and not ended_failed:
        raise LogError(f"{where}: {completed} completed laps, the run scores {n_laps} "
                       f"({problem.laps.warmup} warm-up + {problem.laps.timed} timed); "
                       "drive them all, or tell --failed REASON")
    score = score_observations(obs, problem.objective, problem.laps)
    duration = float(lap_log.time[-1])
    return EvaluationOutcome(
        J=score.J, failed=score.failed, status="failed" if score.failed else "ok", reason=score.reason,
        failed_lap=score.failed_lap, terms=score.terms, laps=score.laps, wall_time=duration, race_time=duration,
        worker=f"car: {Path(where.removeprefix('lap log ')).name}", versions=versions,
    )


def _covered(obs: list[LapObservation]) -> float:
    pts = np.vstack([o.points for o in obs]) if obs else np.zeros((0, 2))
    return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1))) if len(pts) > 1 else 0.0
