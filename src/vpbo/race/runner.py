"""Closed-loop racing: a controller on the simulator, logged and measured.

:func:`run_race` drives any :class:`~vpbo.control.Controller` on the
:class:`~vpbo.sim.Simulator` for a number of laps and returns a
:class:`RaceLog`: every logged sample (time, state, command, progress,
deviation from the reference line, solve time, cost, status) and a
:class:`LapResult` per lap with the metrics of the paper's Table II.

Laps are counted on the track centerline's arc length (unwrapped), from the
start pose. A lap fails when the simulator reports an event (footprint off
the track, spin, non-finite state), when the car stalls (speed below
``stall_speed`` for ``stall_time``), or when it takes longer than
``lap_timeout``.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Literal

import numpy as np

from vpbo._config import Integer, Range, atomic_write_files, check_fields, checked, to_jsonable
from vpbo.control import Controller
from vpbo.errors import LogError
from vpbo.objective import LapObservation
from vpbo.raceline import Raceline
from vpbo.sim import Simulator
from vpbo.track import Track

if TYPE_CHECKING:
    from matplotlib.axes import Axes

_TRACK_WINDOW = 1.5
"""Half width [m] of the search for the car's foot point around the last one, per log step."""


@dataclass(frozen=True)
class RaceConfig:
    """Settings of a closed-loop run.

    A value outside its range raises :class:`~vpbo.errors.ConfigError`.

    Attributes
    ----------
    laps
        Laps to drive [-], an integer >= 1.
    control_period
        Time between controller calls [s], > 0.
    log_substeps
        Logged samples per control period [-], an integer >= 1 (logging at
        40 Hz keeps the spacing of trajectory points well under the drift
        threshold d_ub).
    start_speed
        Initial speed [m/s], >= 0; 0 is a standing start.
    start_s
        Arc length of the start pose on the reference line [m].
    lap_timeout
        Longest allowed lap [s], > 0.
    stall_speed, stall_time
        A stall is a speed below ``stall_speed`` [m/s], >= 0, for
        ``stall_time`` [s], > 0.
    """

    laps: int = checked(1, Integer(1))
    control_period: float = checked(0.05, Range(0.0, closed="neither"))
    log_substeps: int = checked(2, Integer(1))
    start_speed: float = checked(0.0, Range(0.0))
    start_s: float = 0.0
    lap_timeout: float = checked(60.0, Range(0.0, closed="neither"))
    stall_speed: float = checked(0.3, Range(0.0))
    stall_time: float = checked(2.0, Range(0.0, closed="neither"))

    def __post_init__(self) -> None:
        check_fields(self, what="race")


@dataclass(frozen=True)
class LapResult:
    """Metrics of one lap (the columns of the paper's Table II and more).

    Attributes
    ----------
    index
        Lap number, from 0.
    completed
        True when the lap was finished without failure.
    failure
        Failure reason (``off_track``, ``spin``, ``non_finite``, ``stall``,
        ``timeout``) or None.
    lap_time
        Lap time [s] (NaN if not completed).
    mean_vp
        Mean projected velocity D_ref / lap time [m/s].
    max_speed
        Largest speed [m/s].
    mean_solve_time, std_solve_time, max_solve_time
        Computation time per control tick [s].
    std_cost
        Standard deviation of the plan cost [-].
    std_ax
        Standard deviation of the longitudinal acceleration [m/s^2].
    max_abs_d
        Largest distance from the reference line [m].
    max_slip
        Largest absolute body slip angle [rad].
    fallbacks
        Control ticks that used the fallback plan.
    trajectory_length
        Length of the driven path [m].
    """

    index: int
    completed: bool
    failure: str | None
    lap_time: float
    mean_vp: float
    max_speed: float
    mean_solve_time: float
    std_solve_time: float
    max_solve_time: float
    std_cost: float
    std_ax: float
    max_abs_d: float
    max_slip: float
    fallbacks: int
    trajectory_length: float


_HTML_LAPS = 10
"""Laps listed in the HTML summary of a :class:`RaceLog`."""

LOG_FIELDS: tuple[str, ...] = (
    "t", "x", "y", "psi", "vx", "vy", "yaw_rate", "delta", "v_cmd", "delta_cmd",
    "progress", "d", "solve_time", "cost", "fallback", "lap",
)
"""Columns of :attr:`RaceLog.samples` (units: s, m, m, rad, m/s, m/s, rad/s,
rad, m/s, rad, m, m, s, -, 0/1, -)."""


@dataclass(frozen=True)
class RaceLog:
    """Everything recorded in one closed-loop run.

    Attributes
    ----------
    controller
        Name of the controller.
    track
        Track name.
    reference_length
        D_ref, the length of the reference line [m].
    samples
        Logged samples, shape (T, len(LOG_FIELDS)); solve time and cost are
        NaN on samples between control ticks.
    laps
        One entry per lap attempted.
    event
        Message of the terminating failure, or None.
    statuses
        Solver status of every control tick that was not ``"ok"``, with its time.
    """

    controller: str
    track: str
    reference_length: float
    samples: np.ndarray = field(repr=False)
    laps: tuple[LapResult, ...]
    event: str | None = None
    statuses: tuple[tuple[float, str], ...] = field(default=(), repr=False)

    def column(self, name: str) -> np.ndarray:
        """One column of :attr:`samples` by name, shape (T,)."""
        return self.samples[:, LOG_FIELDS.index(name)]

    @property
    def completed_laps(self) -> int:
        """Number of laps finished without failure."""
        return sum(1 for lap in self.laps if lap.completed)

    def lap_samples(self, index: int) -> np.ndarray:
        """Samples of lap ``index``, shape (T_lap, len(LOG_FIELDS))."""
        return np.asarray(self.samples[self.column("lap") == index])

    def summary(self) -> dict[str, Any]:
        """Run metrics over completed laps (the paper's Table II row), as plain types."""
        done = [lap for lap in self.laps if lap.completed]
        solve = self.column("solve_time")
        solve = solve[np.isfinite(solve)]
        cost = self.column("cost")
        cost = cost[np.isfinite(cost)]

        def mean(values: list[float]) -> float:
            return float(np.mean(values)) if values else float("nan")

        return {
            "controller": self.controller,
            "track": self.track,
            "reference_length": self.reference_length,
            "laps_attempted": len(self.laps),
            "laps_completed": len(done),
            "failure": next((lap.failure for lap in self.laps if lap.failure), None),
            "mean_lap_time": mean([lap.lap_time for lap in done]),
            "std_lap_time": float(np.std([lap.lap_time for lap in done])) if done else float("nan"),
            "mean_vp": mean([lap.mean_vp for lap in done]),
            "max_speed": max((lap.max_speed for lap in done), default=float("nan")),
            "mean_solve_time": float(np.mean(solve)) if solve.size else float("nan"),
            "std_solve_time": float(np.std(solve)) if solve.size else float("nan"),
            "p99_solve_time": float(np.percentile(solve, 99)) if solve.size else float("nan"),
            "max_solve_time": float(np.max(solve)) if solve.size else float("nan"),
            "std_cost": float(np.std(cost)) if cost.size else float("nan"),
            "std_ax": mean([lap.std_ax for lap in done]),
            "max_abs_d": max((lap.max_abs_d for lap in done), default=float("nan")),
            "max_slip": max((lap.max_slip for lap in done), default=float("nan")),
            "fallbacks": int(np.nansum(self.column("fallback"))),
            "event": self.event,
        }

    def write(self, directory: str | os.PathLike[str], context: dict[str, object] | None = None) -> tuple[Path, Path]:
        """Write ``summary.json`` (summary, laps and, if given, ``context`` under ``"race"``) and ``log.csv``.

        Parameters
        ----------
        directory
            Output directory, created if missing.
        context
            JSON-ready description of the race (track, planner, θ, the
            vehicle-limits row, versions; what ``vpbo race`` records for
            ``vpbo report``), or ``None``.
        """
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        summary: dict[str, object] = {"summary": self.summary(), "laps": [asdict(lap) for lap in self.laps]}
        if context is not None:
            summary["race"] = context
        js, path = out / "summary.json", out / "log.csv"

        def write_log(fh: IO[Any]) -> None:
            writer = csv.writer(fh)
            writer.writerow(LOG_FIELDS)
            writer.writerows(np.round(self.samples, 6).tolist())

        summary_text = json.dumps(to_jsonable(summary), indent=2) + "\n"
        atomic_write_files([(js, lambda fh: fh.write(summary_text)), (path, write_log)], text=True)
        return js, path

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> RaceLog:
        """Read a race written by :meth:`write` (``summary.json`` and ``log.csv``).

        Returns
        -------
        RaceLog
            The laps and samples (rounded to 6 decimals, as written); the
            solver statuses are not stored and come back empty.

        Raises
        ------
        LogError
            A missing or malformed file.
        """
        out = Path(directory)
        js, path = out / "summary.json", out / "log.csv"
        try:
            data = json.loads(js.read_text(encoding="utf-8"))
            s = data["summary"]
            fields: list[dict[str, Any]] = [  # JSON values, checked by LapResult's fields
                {k: (float("nan") if v is None and k != "failure" else v) for k, v in lap.items()}
                for lap in data["laps"]]
            laps = tuple(LapResult(**lap) for lap in fields)
            with open(path, newline="", encoding="utf-8") as fh:
                rows = list(csv.reader(fh))
        except FileNotFoundError as exc:
            raise LogError(f"{exc.filename}: not found; {out} is not a race's output directory") from None
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise LogError(f"{out}: not a valid race output ({type(exc).__name__}: {exc})") from None
        if not rows or tuple(rows[0]) != LOG_FIELDS:
            raise LogError(f"{path}: the header is not {','.join(LOG_FIELDS)}")
        try:
            samples = np.array(rows[1:], dtype=float).reshape(-1, len(LOG_FIELDS))
        except ValueError:
            raise LogError(f"{path}: a row is not {len(LOG_FIELDS)} numbers") from None
        return cls(str(s["controller"]), str(s["track"]), float(s["reference_length"]), samples, laps,
                   s.get("event"))

    def lap_observation(self, index: int) -> LapObservation:
        """The objective's observation ``z = {T_lap, d, P}`` of lap ``index``.

        The previous lap's last sample is prepended, so that the trajectory
        covers the whole lap.

        Parameters
        ----------
        index
            Lap number, from 0 (the lap from the start pose).

        Returns
        -------
        LapObservation
            Lap time [s] (``nan`` unless completed), distances ``d`` to the
            reference line [m], shape ``(N,)``, points ``P`` [m], shape
            ``(N, 2)``, and the failure (``"unfinished"`` for a lap cut short
            without one).

        Raises
        ------
        IndexError
            No lap ``index`` in the log.
        """
        if not 0 <= index < len(self.laps):
            raise IndexError(f"lap {index} is not in the log ({len(self.laps)} laps)")
        lap_col = self.column("lap")
        rows = self.samples[lap_col == index]
        if index > 0:
            before = self.samples[lap_col == index - 1]
            if before.shape[0]:
                rows = np.vstack([before[-1:], rows])
        ix, iy, idd = LOG_FIELDS.index("x"), LOG_FIELDS.index("y"), LOG_FIELDS.index("d")
        lap = self.laps[index]
        failure = lap.failure if lap.failure else (None if lap.completed else "unfinished")
        return LapObservation(
            lap_time=lap.lap_time if lap.completed else float("nan"),
            d=rows[:, idd],
            points=rows[:, [ix, iy]],
            failure=failure,
        )

    def __repr__(self) -> str:
        s = self.summary()
        text = (f"RaceLog({self.controller} on {self.track!r}: {s['laps_completed']}/{s['laps_attempted']} laps, "
                f"mean lap {s['mean_lap_time']:.3f} s, mean v_p {s['mean_vp']:.2f} m/s, "
                f"mean CT {1e3 * s['mean_solve_time']:.2f} ms")
        return text + (f"; stopped: {self.event})" if self.event else ")")

    def _repr_html_(self) -> str:
        from vpbo._format import fmt, html_table

        s = self.summary()
        title = (f"RaceLog: {self.controller} on {self.track}, {s['laps_completed']}/{s['laps_attempted']} laps, "
                 f"mean lap {fmt(s['mean_lap_time'], 3, 's')}, mean CT {fmt(1e3 * s['mean_solve_time'], 2, 'ms')}, "
                 f"p99 CT {fmt(1e3 * s['p99_solve_time'], 2, 'ms')}, fallbacks {s['fallbacks']}")
        if self.event:
            title += f"; stopped: {self.event}"
        shown = self.laps[:_HTML_LAPS]
        rows: list[tuple[object, ...]] = [
            (lap.index, "ok" if lap.completed else (lap.failure or "unfinished"), fmt(lap.lap_time, 3),
             fmt(lap.mean_vp, 2), fmt(lap.max_speed, 2), fmt(lap.max_abs_d, 3),
             fmt(1e3 * lap.mean_solve_time, 2), lap.fallbacks) for lap in shown]
        if len(self.laps) > len(shown):
            rows.append(("...", f"{len(self.laps) - len(shown)} more laps", "", "", "", "", "", ""))
        header = ("lap", "status", "lap time [s]", "mean v_p [m/s]", "max v [m/s]", "max |d| [m]",
                  "mean CT [ms]", "fallbacks")
        return html_table(title, rows, header)

    def plot(
        self,
        ax: Axes | None = None,
        *,
        kind: Literal["trajectory", "speed", "solve_time", "cost"] = "trajectory",
        track: Track | None = None,
        reference: Raceline | None = None,
        lap: int | None = None,
        limits: Raceline | None = None,
    ) -> Axes:
        """Draw the run.

        Parameters
        ----------
        ax
            Axes to draw onto; a new pyplot figure when ``None``.
        kind
            ``"trajectory"``: the driven path coloured by speed [m/s] on
            ``track`` (:func:`vpbo.viz.race.plot_trajectory`);
            ``"speed"``: speed [m/s] over the progress in each lap [m], with
            ``reference``'s profile, the RVP, over the same progress when
            ``track`` is given (:func:`vpbo.viz.race.plot_speed_over_s`);
            ``"solve_time"``: histogram of the computation time per control
            tick [ms] (:func:`vpbo.viz.race.plot_solve_times`);
            ``"cost"``: plan cost over time [s] (:func:`vpbo.viz.race.plot_cost`).
        track
            The track drawn under the trajectory (``None``: the path alone).
        reference
            The reference line whose profile is drawn with the speed.
        lap
            Only this lap (all laps when ``None``), for ``"trajectory"`` and
            ``"speed"``.
        limits
            The vehicle-limits line, whose profile ``"speed"`` draws too.

        Returns
        -------
        matplotlib.axes.Axes
        """
        from vpbo.viz.figure import axes_for
        from vpbo.viz.race import plot_cost, plot_solve_times, plot_speed_over_s, plot_trajectory

        if kind == "trajectory":
            return plot_trajectory(self, track, axes_for(ax, (7.0, 5.6), pyplot=True), lap, reference=reference)
        if kind == "speed":
            return plot_speed_over_s(self, reference, axes_for(ax, (7.0, 3.2), pyplot=True), lap, track=track,
                                     limits=limits)
        if kind == "solve_time":
            return plot_solve_times(self, axes_for(ax, (6.0, 3.2), pyplot=True))
        if kind == "cost":
            return plot_cost(self, axes_for(ax, (7.0, 3.2), pyplot=True))
        raise ValueError(f"kind must be 'trajectory', 'speed', 'solve_time' or 'cost', got {kind!r}")


def _lap_result(
    index: int, rows: np.ndarray, lap_time: float, failure: str | None, d_ref: float
) -> LapResult:
    col = {name: i for i, name in enumerate(LOG_FIELDS)}
    completed = failure is None and math.isfinite(lap_time)
    if rows.shape[0] == 0:
        nan = float("nan")
        return LapResult(index, False, failure, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, 0, 0.0)
    solve = rows[:, col["solve_time"]]
    solve = solve[np.isfinite(solve)]
    cost = rows[:, col["cost"]]
    cost = cost[np.isfinite(cost)]
    speed = np.hypot(rows[:, col["vx"]], rows[:, col["vy"]])
    t = rows[:, col["t"]]
    ax = np.gradient(rows[:, col["vx"]], t) if rows.shape[0] > 2 else np.zeros(1)
    slip = np.arctan2(rows[:, col["vy"]], np.maximum(np.abs(rows[:, col["vx"]]), 0.5))
    xy = rows[:, [col["x"], col["y"]]]
    return LapResult(
        index=index,
        completed=completed,
        failure=failure,
        lap_time=float(lap_time) if completed else float("nan"),
        mean_vp=float(d_ref / lap_time) if completed else float("nan"),
        max_speed=float(speed.max()),
        mean_solve_time=float(solve.mean()) if solve.size else float("nan"),
        std_solve_time=float(solve.std()) if solve.size else float("nan"),
        max_solve_time=float(solve.max()) if solve.size else float("nan"),
        std_cost=float(cost.std()) if cost.size else float("nan"),
        std_ax=float(np.std(ax)),
        max_abs_d=float(np.max(np.abs(rows[:, col["d"]]))),
        max_slip=float(np.max(np.abs(slip))),
        fallbacks=int(np.nansum(rows[:, col["fallback"]])),
        trajectory_length=float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1))),
    )


def run_race(
    controller: Controller,
    simulator: Simulator,
    track: Track,
    reference: Raceline,
    config: RaceConfig = RaceConfig(),
    on_lap: Callable[[LapResult], None] | None = None,
) -> RaceLog:
    """Race ``controller`` on ``simulator`` for ``config.laps`` laps.

    Parameters
    ----------
    controller
        Any controller; reset at the start pose.
    simulator
        The plant; reset here to the start pose on ``reference``.
    track
        The track (lap counting on its centerline).
    reference
        The controller's reference line: start pose, D_ref and the deviation d.
    config
        Run settings.
    on_lap
        Called after every lap (progress bars).

    Returns
    -------
    The run's :class:`RaceLog`; it stops at the first failure.
    """
    curve = reference.curve
    s0 = float(curve.wrap(config.start_s))
    p0 = curve.position(s0)
    simulator.reset(float(p0[0]), float(p0[1]), float(curve.heading(s0)), v=config.start_speed)
    controller.reset(simulator.observe())
    L = track.length
    c_s, _ = track.project(np.asarray(p0, dtype=float))
    c_prev = float(c_s)
    progress = 0.0
    r_s = s0
    rows: list[list[float]] = []
    laps: list[LapResult] = []
    statuses: list[tuple[float, str]] = []
    lap_index, lap_start_t, lap_start_row = 0, 0.0, 0
    stall_since: float | None = None
    event: str | None = None
    failure: str | None = None
    dt_log = config.control_period / config.log_substeps
    while lap_index < config.laps:
        obs = simulator.observe()
        out = controller.step(obs)
        if out.status != "ok":
            statuses.append((obs.t, out.status))
        for sub in range(config.log_substeps):
            res = simulator.step(out.command, dt_log)
            st = res.state
            c_u, _ = track.centerline.locate(st.x, st.y, c_prev, _TRACK_WINDOW)
            progress += c_u - c_prev
            c_prev = c_u % L
            r_u, d = curve.locate(st.x, st.y, r_s, _TRACK_WINDOW)
            r_s = r_u % curve.length
            first = sub == 0
            rows.append([
                st.t, st.x, st.y, st.psi, st.vx, st.vy, st.r, st.delta,
                out.command.v, out.command.delta, progress, float(d),
                out.solve_time if first else np.nan, out.cost if first else np.nan,
                float(out.fallback) if first else 0.0, lap_index,
            ])
            if res.event is not None:
                event, failure = res.event.message, res.event.kind
                break
            if st.vx < config.stall_speed and st.t > 1.0:
                stall_since = st.t if stall_since is None else stall_since
                if st.t - stall_since >= config.stall_time:
                    event = (f"stall: speed below {config.stall_speed} m/s for "
                             f"{config.stall_time} s at t={st.t:.2f} s")
                    failure = "stall"
                    break
            else:
                stall_since = None
            if st.t - lap_start_t > config.lap_timeout:
                event, failure = f"timeout: lap {lap_index} longer than {config.lap_timeout} s", "timeout"
                break
            if progress >= (lap_index + 1) * L:
                lap_time = st.t - lap_start_t
                lap = _lap_result(lap_index, np.asarray(rows[lap_start_row:]), lap_time, None,
                                  reference.length)
                laps.append(lap)
                if on_lap is not None:
                    on_lap(lap)
                lap_index += 1
                lap_start_t, lap_start_row = st.t, len(rows)
                if lap_index >= config.laps:
                    break
        if failure is not None:
            lap = _lap_result(lap_index, np.asarray(rows[lap_start_row:]), float("nan"), failure,
                              reference.length)
            laps.append(lap)
            if on_lap is not None:
                on_lap(lap)
            break
    samples = np.asarray(rows, dtype=float).reshape(-1, len(LOG_FIELDS))
    return RaceLog(
        controller=getattr(controller, "name", type(controller).__name__),
        track=track.name,
        reference_length=reference.length,
        samples=samples,
        laps=tuple(laps),
        event=event,
        statuses=tuple(statuses),
    )
