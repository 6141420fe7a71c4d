"""One car driven lap by lap: the stepping, the failure checks and the lap counting of a race.

:class:`CarStepper` holds what a closed-loop run of one car needs between
control ticks: the controller, the plant, the progress along the track's
centerline, the logged rows and the laps. :func:`vpbo.race.run_race` drives
one of them; :func:`vpbo.race.multi.run_multi_race` drives several in step,
one log substep at a time, so that their footprints can be compared at
every logged instant.

Laps are counted on the track centerline's arc length (unwrapped), from the
start pose plus ``progress_offset``. A lap fails when the simulator reports
an event (footprint off the track, spin, non-finite state), when the car
stalls (speed below ``stall_speed`` for ``stall_time``), or when it takes
longer than ``lap_timeout``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vpbo._config import Integer, Range, check_fields, checked
from vpbo.control import Command, Controller, ControlOutput, Observation
from vpbo.raceline import Raceline
from vpbo.sim import Simulator
from vpbo.sim.simulator import CarState
from vpbo.track import Track

TRACK_WINDOW = 1.5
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
        ``timeout``; ``contact`` in a race of several cars that stops at
        the first contact) or None.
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


LOG_FIELDS: tuple[str, ...] = (
    "t", "x", "y", "psi", "vx", "vy", "yaw_rate", "delta", "v_cmd", "delta_cmd",
    "progress", "d", "solve_time", "cost", "fallback", "lap",
)
"""Columns of :attr:`RaceLog.samples` (units: s, m, m, rad, m/s, m/s, rad/s,
rad, m/s, rad, m, m, s, -, 0/1, -)."""



def lap_result(
    index: int, rows: np.ndarray, lap_time: float, failure: str | None, d_ref: float
) -> LapResult:
    """The metrics of lap ``index`` from its logged ``rows`` (shape (T, len(LOG_FIELDS))).

    ``lap_time`` [s] is NaN for an unfinished lap, ``failure`` its reason or None,
    ``d_ref`` [m] the reference line's length (mean v_p = D_ref / lap time).
    """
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


class CarStepper:
    """One car in a closed-loop run, advanced one log substep at a time.

    Parameters
    ----------
    controller
        Any controller; reset at the start pose.
    simulator
        The plant; reset here to the start pose, ``config.start_s`` on
        ``reference``, at ``config.start_speed``.
    track
        The track (lap counting on its centerline).
    reference
        The controller's reference line: start pose, D_ref and the deviation d.
    config
        Run settings.
    progress_offset
        Progress [m] along the centerline at the start pose: a lap ends at
        ``progress = k L`` (``L`` the centerline's length), so a car that
        starts ``a`` metres ahead of the line has ``progress_offset = a``
        and a first lap ``a`` shorter.
    on_lap
        Called after every lap (progress bars).

    Notes
    -----
    A control period is :meth:`observe`, the controller's step, :meth:`command`
    and then :meth:`substep` ``config.log_substeps`` times, stopping early when
    it returns True: the car has finished its laps or failed.
    """

    def __init__(
        self,
        controller: Controller,
        simulator: Simulator,
        track: Track,
        reference: Raceline,
        config: RaceConfig,
        *,
        progress_offset: float = 0.0,
        on_lap: Callable[[LapResult], None] | None = None,
    ) -> None:
        self.controller, self.simulator, self.track, self.reference = controller, simulator, track, reference
        self.config, self.on_lap = config, on_lap
        curve = reference.curve
        s0 = float(curve.wrap(config.start_s))
        p0 = curve.position(s0)
        simulator.reset(float(p0[0]), float(p0[1]), float(curve.heading(s0)), v=config.start_speed)
        controller.reset(simulator.observe())
        c_s, _ = track.project(np.asarray(p0, dtype=float))
        self.c_prev = float(c_s)
        self.progress = float(progress_offset)
        self._r_s = s0
        self.rows: list[list[float]] = []
        self.laps: list[LapResult] = []
        self.statuses: list[tuple[float, str]] = []
        self.lap_index, self._lap_start_t, self._lap_start_row = 0, 0.0, 0
        self._stall_since: float | None = None
        self.event: str | None = None
        self.failure: str | None = None
        self.state: CarState = simulator.state
        self._out = ControlOutput(Command(0.0, 0.0))
        self._dt = config.control_period / config.log_substeps

    @property
    def stopped(self) -> bool:
        """True once the car has finished its laps or failed."""
        return self.failure is not None or self.lap_index >= self.config.laps

    def observe(self) -> Observation:
        """The plant's measurement now (:meth:`vpbo.sim.Simulator.observe`)."""
        return self.simulator.observe()

    def command(self, out: ControlOutput, t: float) -> None:
        """Hold the controller's output ``out``, computed at time ``t`` [s], for the next substeps."""
        if out.status != "ok":
            self.statuses.append((t, out.status))
        self._out = out

    def substep(self, first: bool) -> bool:
        """Integrate one log substep, log it and check for failures and laps.

        Parameters
        ----------
        first
            The first substep of the control period (the one that logs the
            solve time and cost).

        Returns
        -------
        bool
            True when the car stopped in this substep (its last lap done, or
            a failure; the failed lap is recorded).
        """
        out, config = self._out, self.config
        res = self.simulator.step(out.command, self._dt)
        st = res.state
        self.state = st
        track, curve = self.track, self.reference.curve
        c_u, _ = track.centerline.locate(st.x, st.y, self.c_prev, TRACK_WINDOW)
        self.progress += c_u - self.c_prev
        self.c_prev = c_u % track.length
        r_u, d = curve.locate(st.x, st.y, self._r_s, TRACK_WINDOW)
        self._r_s = r_u % curve.length
        self.rows.append([
            st.t, st.x, st.y, st.psi, st.vx, st.vy, st.r, st.delta,
            out.command.v, out.command.delta, self.progress, float(d),
            out.solve_time if first else np.nan, out.cost if first else np.nan,
            float(out.fallback) if first else 0.0, self.lap_index,
        ])
        if res.event is not None:
            return self.fail(res.event.kind, res.event.message)
        if st.vx < config.stall_speed and st.t > 1.0:
            self._stall_since = st.t if self._stall_since is None else self._stall_since
            if st.t - self._stall_since >= config.stall_time:
                return self.fail("stall", f"stall: speed below {config.stall_speed} m/s for "
                                 f"{config.stall_time} s at t={st.t:.2f} s")
        else:
            self._stall_since = None
        if st.t - self._lap_start_t > config.lap_timeout:
            return self.fail("timeout", f"timeout: lap {self.lap_index} longer than {config.lap_timeout} s")
        if self.progress >= (self.lap_index + 1) * track.length:
            self._record(lap_result(self.lap_index, np.asarray(self.rows[self._lap_start_row:]),
                                    st.t - self._lap_start_t, None, self.reference.length))
            self.lap_index += 1
            self._lap_start_t, self._lap_start_row = st.t, len(self.rows)
            return self.lap_index >= config.laps
        return False

    def fail(self, failure: str, message: str) -> bool:
        """Stop the car with ``failure`` (a :class:`LapResult` failure name) and ``message``; return True."""
        self.event, self.failure = message, failure
        self._record(lap_result(self.lap_index, np.asarray(self.rows[self._lap_start_row:]), float("nan"),
                                failure, self.reference.length))
        return True

    def samples(self) -> np.ndarray:
        """The logged rows, shape (T, len(LOG_FIELDS))."""
        return np.asarray(self.rows, dtype=float).reshape(-1, len(LOG_FIELDS))

    def _record(self, lap: LapResult) -> None:
        self.laps.append(lap)
        if self.on_lap is not None:
            self.on_lap(lap)
