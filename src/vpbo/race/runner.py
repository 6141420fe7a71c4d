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
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Literal

import numpy as np

from vpbo._config import atomic_write_files, to_jsonable
from vpbo.control import Controller
from vpbo.errors import LogError
from vpbo.objective import LapObservation
from vpbo.race.stepper import LOG_FIELDS, CarStepper, LapResult, RaceConfig
from vpbo.raceline import Raceline
from vpbo.sim import Simulator
from vpbo.track import Track

if TYPE_CHECKING:
    from matplotlib.axes import Axes

_HTML_LAPS = 10
"""Laps listed in the HTML summary of a :class:`RaceLog`."""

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
    car = CarStepper(controller, simulator, track, reference, config, on_lap=on_lap)
    while not car.stopped:
        obs = car.observe()
        car.command(controller.step(obs), obs.t)
        for sub in range(config.log_substeps):
            if car.substep(sub == 0):
                break
    return log_of(car)


def log_of(car: CarStepper) -> RaceLog:
    """The :class:`RaceLog` of a car's run so far."""
    return RaceLog(
        controller=getattr(car.controller, "name", type(car.controller).__name__),
        track=car.track.name,
        reference_length=car.reference.length,
        samples=car.samples(),
        laps=tuple(car.laps),
        event=car.event,
        statuses=tuple(car.statuses),
    )
