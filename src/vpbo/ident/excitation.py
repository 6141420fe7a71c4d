"""What the logs excite: which parameters the data can determine, and why not the others.

Every test looks at the fitted segment states of the current car (their predictions) and the
commands that drove them:

* the drive limit, the braking limit and the rate limit of the steering are determined only
  where they bound (for at least :data:`MIN_BINDING` s of the fitted segments), the speed servo's
  time constants only where the servo was not saturated, the drop of the drive limit with speed
  only where it bound over a range of speeds;
* a Magic-Formula axle gets all four factors when its slip passed the peak of its curve, ``B``
  and the peak ``mu d`` when it reached half the peak slip, ``B`` alone (the cornering
  stiffness) from a tenth of it, and nothing below (:func:`tyre_plan`); linear tyres get their
  stiffness from a slip of 0.01 rad on.
"""

from __future__ import annotations

import numpy as np

from vpbo.ident.model import Car, lateral_force, simulate_segments, slip_angles, substep_for
from vpbo.ident.segments import LogData

__all__ = ["MIN_BINDING", "Excitation", "excitation", "peak_slip", "tyre_plan"]

MIN_BINDING = 0.3
"""Time a limit must bind, or a servo work unsaturated, to be determined [s]."""

MIN_STEER_GAP = 0.02
"""The steering servo is determined from moments when the command is this far from the angle [rad]."""


class Excitation:
    """Per-sample predicted states and delayed commands of every fit segment.

    Attributes
    ----------
    states
        Predicted states, shape (P, 7).
    v_cmd, d_cmd
        The commands acting at those samples [m/s, rad], shape (P,).
    dt
        Sample spacing [s].
    """

    def __init__(self, states: np.ndarray, v_cmd: np.ndarray, d_cmd: np.ndarray, dt: float) -> None:
        self.states, self.v_cmd, self.d_cmd, self.dt = states, v_cmd, d_cmd, dt

    def seconds(self, mask: np.ndarray) -> float:
        """Time [s] the samples of ``mask`` (booleans over the log's samples, shape (T,)) cover."""
        return float(np.count_nonzero(mask)) * self.dt


def excitation(car: Car, data: list[LogData], states: tuple[np.ndarray, ...] | list[np.ndarray],
               steps: int, dt: float) -> Excitation:
    """The predicted states of the fit segments under ``car`` and the commands that act on them.

    ``states`` holds each log's segment initial states, shape (S, 7) per log.
    """
    xs, vs, ds = [], [], []
    substeps = max(substep_for(car, dt), 2)
    for d, x0 in zip(data, states, strict=True):
        if x0.shape[0] == 0:
            continue
        t0 = d.grid.t[d.fit_starts]
        skip = min(steps - 1, round(0.1 / dt))  # the initial state's transient
        pred = simulate_segments(car, d.commands, t0, x0, steps, dt, substeps)[:, skip:-1, :]
        times = (t0[:, None] + dt * np.arange(skip, steps)[None, :]).ravel()
        xs.append(pred.reshape(-1, 7))
        vs.append(d.commands.mean(times, dt, car.latency, 0))
        ds.append(d.commands.mean(times, dt, car.latency + car.vehicle.steer_delay, 1))
    if not xs:
        return Excitation(np.zeros((0, 7)), np.zeros(0), np.zeros(0), dt)
    return Excitation(np.vstack(xs), np.concatenate(vs), np.concatenate(ds), dt)


def peak_slip(car: Car, axle: int) -> float:
    """Slip angle [rad] at the peak of the axle's curve (1.5 when it rises all the way)."""
    a = np.linspace(0.0, 1.5, 3001)
    return float(a[int(np.argmax(lateral_force(car, a, axle)))])


def slip_reached(car: Car, ex: Excitation, axle: int) -> float:
    """The 99th percentile of the axle's absolute slip angle over samples faster than 1 m/s [rad]."""
    fast = ex.states[:, 3] > 1.0
    if not fast.any():
        return 0.0
    a = slip_angles(car, ex.states[fast])[axle]
    return float(np.percentile(np.abs(a), 99))


def tyre_plan(car: Car, ex: Excitation) -> tuple[list[str], dict[str, str]]:
    """Which tyre parameters to fit, and the reasons for the rest.

    Returns
    -------
    names, reasons
        The parameters to fit; for each one left out, why.
    """
    names: list[str] = []
    reasons: dict[str, str] = {}
    if car.vehicle.linear_tyres:
        for axle, name in ((0, "mu_c_sf"), (1, "mu_c_sr")):
            reached = slip_reached(car, ex, axle)
            if reached >= 0.01:
                names.append(name)
            else:
                reasons[name] = f"the slip reached {reached:.4f} rad only: the axle hardly cornered"
        return names, reasons
    for axle, tag, word in ((0, "f", "front"), (1, "r", "rear")):
        reached, peak = slip_reached(car, ex, axle), peak_slip(car, axle)
        where = f"the {word} slip reached {reached:.3f} rad, the curve's peak is near {peak:.3f} rad"
        if reached < 0.1 * peak:
            for p in (f"b_{tag}", f"c_{tag}", f"e_{tag}", f"mu_d_{tag}"):
                reasons[p] = f"{where}: the {word} axle hardly cornered"
        elif reached >= peak:
            names += [f"b_{tag}", f"c_{tag}", f"e_{tag}", f"mu_d_{tag}"]
        elif reached >= 0.5 * peak:
            names += [f"b_{tag}", f"mu_d_{tag}"]
            for p in (f"c_{tag}", f"e_{tag}"):
                reasons[p] = f"{where}: the shape at and beyond the peak is not determined"
        else:
            names.append(f"b_{tag}")
            for p in (f"c_{tag}", f"e_{tag}", f"mu_d_{tag}"):
                reasons[p] = f"{where}: only the cornering stiffness B C mu d is determined"
    return names, reasons


def longitudinal_plan(car: Car, ex: Excitation) -> tuple[list[str], dict[str, str]]:
    """Which longitudinal parameters to fit (the latency and drag always), and the reasons for the rest."""
    vp = car.vehicle
    vx = ex.states[:, 3]
    gap = ex.v_cmd - vx
    a_drive = (gap / vp.speed_time_constant)
    a_brake = (gap / vp.brake_tau)
    limit = np.asarray(vp.drive_accel_limit(np.maximum(vx, 0.0)), dtype=float)
    drive_bound = (gap > 0) & (a_drive > limit)
    brake_bound = (gap < 0) & (a_brake < -vp.brake_max)
    names = ["latency", "drag"]
    reasons: dict[str, str] = {}
    if ex.seconds(drive_bound) >= MIN_BINDING:
        names.append("accel_max")
        fall = "accel_switch_speed" if vp.accel_switch_speed > 0 else "accel_zero_speed"
        span = float(np.ptp(vx[drive_bound]))
        if span >= 3.0:
            names.append(fall)
        else:
            reasons[fall] = f"the drive limit bound over {span:.1f} m/s of speed only (3 m/s needed)"
    else:
        reasons["accel_max"] = "the drive limit never bound (no full acceleration)"
        reasons["accel_zero_speed" if vp.accel_switch_speed <= 0 else "accel_switch_speed"] = reasons["accel_max"]
    if ex.seconds(brake_bound) >= MIN_BINDING:
        names.append("brake_max")
    else:
        reasons["brake_max"] = "the braking limit never bound (no full braking)"
    free_drive = (gap > 0.2) & ~drive_bound
    free_brake = (gap < -0.2) & ~brake_bound
    for name, mask, what in (("speed_time_constant", free_drive, "accelerating"),
                             ("brake_time_constant", free_brake, "braking")):
        if ex.seconds(mask) >= MIN_BINDING:
            names.append(name)
        else:
            reasons[name] = f"the speed servo never worked unsaturated while {what}"
    return names, reasons


def steering_plan(car: Car, ex: Excitation) -> tuple[list[str], dict[str, str]]:
    """Which steering-servo parameters to fit, and the reasons for the rest."""
    vp = car.vehicle
    fast = ex.states[:, 3] > 1.0
    gap = ex.d_cmd - ex.states[:, 6]
    moving = fast & (np.abs(gap) > MIN_STEER_GAP)
    if ex.seconds(moving) < 0.1:
        why = f"the steering command hardly changed while driving (by more than {MIN_STEER_GAP} rad for " \
              f"{ex.seconds(moving):.2f} s)"
        return [], {n: why for n in ("steer_time_constant", "steer_delay", "steer_rate_max")}
    names = ["steer_time_constant", "steer_delay"]
    reasons: dict[str, str] = {}
    tau = max(vp.steer_time_constant, 0.01)
    if ex.seconds(fast & (np.abs(gap) / tau > vp.steer_rate_max)) >= 0.1:
        names.append("steer_rate_max")
    else:
        reasons["steer_rate_max"] = "the steering never moved at its rate limit"
    return names, reasons
