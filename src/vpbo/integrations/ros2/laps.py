"""Lap counting and lap records of a run driven through ROS, apart from ROS.

:class:`LapCounter` counts laps as :func:`vpbo.race.run_race` does: on the track centerline's
arc length, unwrapped, from the car's position at the start. :class:`RunRecorder` keeps what a
run on the car measured (every odometry sample, every control tick) and makes of each lap a
:class:`~vpbo.race.LapResult` with the paper's Table II figures, computed as the runner
computes them, and the lap log of the run so far (:class:`~vpbo.tuning.laplog.LapLog`, the
file ``vpbo tell --lap-log`` scores).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from vpbo.race import LapResult
from vpbo.raceline import Raceline
from vpbo.track import Track
from vpbo.tuning.laplog import LapLog

__all__ = ["LapCounter", "LapDone", "RunRecorder", "lap_record"]

TRACK_WINDOW = 1.5
"""Half width [m] of the search for the car's foot point around the previous one."""


@dataclass(frozen=True)
class LapDone:
    """A lap just finished: its index (from 0), lap time [s] and the time it ended [s]."""

    index: int
    lap_time: float
    t: float


class LapCounter:
    """Laps on ``track``, counted on the centerline from the first position given.

    Parameters
    ----------
    track
        The track.
    """

    def __init__(self, track: Track) -> None:
        self.track = track
        self._c: float | None = None
        self.progress = 0.0
        self.laps = 0
        self._lap_start = 0.0

    def start(self, t: float, x: float, y: float) -> None:
        """Start counting at time ``t`` [s] from the position ``(x, y)`` [m]."""
        self._c = float(self.track.project(np.array([x, y], dtype=float))[0])
        self.progress, self.laps, self._lap_start = 0.0, 0, float(t)

    @property
    def started(self) -> bool:
        """True after :meth:`start`."""
        return self._c is not None

    @property
    def lap_start(self) -> float:
        """Time the current lap began [s]."""
        return self._lap_start

    def update(self, t: float, x: float, y: float) -> LapDone | None:
        """Advance to the position ``(x, y)`` [m] at ``t`` [s]; a :class:`LapDone` when a lap ends here."""
        if self._c is None:
            self.start(t, x, y)
            return None
        length = self.track.length
        c_u, _ = self.track.centerline.locate(x, y, self._c, TRACK_WINDOW)
        self.progress += float(c_u) - self._c
        self._c = float(c_u) % length
        if self.progress >= (self.laps + 1) * length:
            done = LapDone(self.laps, float(t) - self._lap_start, float(t))
            self.laps += 1
            self._lap_start = float(t)
            return done
        return None


ODOM_COLUMNS = ("t", "x", "y", "psi", "vx", "vy", "yaw_rate", "d")
"""Columns of the odometry samples of :class:`RunRecorder` (s, m, m, rad, m/s, m/s, rad/s, m)."""

TICK_COLUMNS = ("t", "v_cmd", "delta_cmd", "solve_time", "cost", "fallback")
"""Columns of the control ticks of :class:`RunRecorder` (s, m/s, rad, s, -, 0/1)."""


class RunRecorder:
    """What one run measured, lap by lap, with the time counted from the release.

    Parameters
    ----------
    track
        The track (lap counting).
    reference
        The controller's reference line (D_ref and the distance ``d`` to it).
    """

    def __init__(self, track: Track, reference: Raceline) -> None:
        self.track, self.reference = track, reference
        self.counter = LapCounter(track)
        self.t0: float | None = None
        self._odom: list[tuple[float, ...]] = []
        self._ticks: list[tuple[float, ...]] = []
        self._r_s: float | None = None
        self.laps: list[LapResult] = []
        self._lap_row = 0
        self._lap_tick = 0

    @property
    def released(self) -> bool:
        """True once the run has started (the first driving tick)."""
        return self.t0 is not None

    def release(self, t: float) -> None:
        """The car is released at ``t`` [s] (clock time): the run's time 0."""
        if self.t0 is None:
            self.t0 = float(t)

    def add_odometry(self, t: float, x: float, y: float, psi: float, vx: float, vy: float,
                     yaw_rate: float) -> LapResult | None:
        """Record a sample at clock time ``t`` [s] (ignored before the release); a lap's record when one ends."""
        if self.t0 is None:
            return None
        tr = float(t) - self.t0
        if self._odom and tr <= self._odom[-1][0]:
            return None
        curve = self.reference.curve
        if self._r_s is None:
            self._r_s = float(curve.project(np.array([x, y], dtype=float))[0])
        r_u, d = curve.locate(x, y, self._r_s, TRACK_WINDOW)
        self._r_s = float(r_u) % curve.length
        self._odom.append((tr, x, y, psi, vx, vy, yaw_rate, float(d)))
        done = self.counter.update(tr, x, y)
        if done is None:
            return None
        rows = np.asarray(self._odom[max(self._lap_row - 1, 0):], dtype=float)
        ticks = np.asarray(self._ticks[self._lap_tick:], dtype=float).reshape(-1, len(TICK_COLUMNS))
        lap = lap_record(done.index, rows, ticks, done.lap_time, self.reference.length)
        self.laps.append(lap)
        self._lap_row, self._lap_tick = len(self._odom), len(self._ticks)
        return lap

    def add_tick(self, t: float, v_cmd: float, delta_cmd: float, solve_time: float, cost: float,
                 fallback: bool) -> None:
        """Record a control tick at clock time ``t`` [s] (ignored before the release)."""
        if self.t0 is not None:
            self._ticks.append((float(t) - self.t0, v_cmd, delta_cmd, solve_time, cost, float(fallback)))

    def lap_log(self) -> LapLog | None:
        """The lap log of the run so far (time from the release, the CG position, yaw, forward speed)."""
        if len(self._odom) < 2:
            return None
        a = np.asarray(self._odom, dtype=float)
        return LapLog(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4], source="vpbo drive")

    def ticks(self) -> np.ndarray:
        """Every control tick since the release, shape (T, len(TICK_COLUMNS))."""
        return np.asarray(self._ticks, dtype=float).reshape(-1, len(TICK_COLUMNS))


def lap_record(index: int, rows: np.ndarray, ticks: np.ndarray, lap_time: float, d_ref: float) -> LapResult:
    """A lap's Table II figures from its odometry samples and its control ticks.

    Parameters
    ----------
    index
        Lap number, from 0.
    rows
        The lap's odometry samples, shape (T, len(ODOM_COLUMNS)) (the previous lap's last first).
    ticks
        The lap's control ticks, shape (K, len(TICK_COLUMNS)).
    lap_time
        Lap time [s].
    d_ref
        Length of the reference line [m].

    Returns
    -------
    LapResult
        As :func:`vpbo.race.run_race` reports a completed lap: mean v_p = D_ref / lap time, the
        largest speed, the solve times of the ticks, std of the plan cost, std of the
        longitudinal acceleration (the gradient of v_x over time), largest distance to the
        reference line and body slip, fallbacks and the driven length.
    """
    col = {name: i for i, name in enumerate(ODOM_COLUMNS)}
    t, vx, vy = rows[:, col["t"]], rows[:, col["vx"]], rows[:, col["vy"]]
    solve = ticks[:, 3][np.isfinite(ticks[:, 3])] if ticks.size else np.zeros(0)
    cost = ticks[:, 4][np.isfinite(ticks[:, 4])] if ticks.size else np.zeros(0)
    ax = np.gradient(vx, t) if rows.shape[0] > 2 else np.zeros(1)
    slip = np.arctan2(vy, np.maximum(np.abs(vx), 0.5))
    xy = rows[:, [col["x"], col["y"]]]

    def stat(values: np.ndarray, fn: str) -> float:
        return float(getattr(np, fn)(values)) if values.size else math.nan

    return LapResult(
        index=index, completed=True, failure=None, lap_time=float(lap_time),
        mean_vp=float(d_ref / lap_time), max_speed=float(np.max(np.hypot(vx, vy))),
        mean_solve_time=stat(solve, "mean"), std_solve_time=stat(solve, "std"), max_solve_time=stat(solve, "max"),
        std_cost=stat(cost, "std"), std_ax=float(np.std(ax)), max_abs_d=float(np.max(np.abs(rows[:, col["d"]]))),
        max_slip=float(np.max(np.abs(slip))), fallbacks=int(np.sum(ticks[:, 5])) if ticks.size else 0,
        trajectory_length=float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1))),
    )


def lap_json(lap: LapResult, limits_lap_time: float) -> dict[str, object]:
    """A lap's record as JSON-ready data, with ``vs_limit``: (lap time − limits lap time) / lap time [-]."""
    data: dict[str, object] = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                               for k, v in asdict(lap).items()}
    data["vs_limit"] = (lap.lap_time - limits_lap_time) / lap.lap_time
    return data
