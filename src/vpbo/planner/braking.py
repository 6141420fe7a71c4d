"""The largest planned speed decrease per stage of a car whose braking can destabilize it.

A car with :attr:`~vpbo.vehicle.VehicleParams.stable_braking` carries its braking limit over speed
(:meth:`~vpbo.vehicle.VehicleParams.brake_limit`) in :attr:`vpbo.planner.spec.CarLimits.brake_curve`;
each stage of the plan may then lower the commanded speed by no more than that limit at the
stage's planned speed times the prediction step, as the velocity profile does.
"""

from __future__ import annotations

import numpy as np

from vpbo.vehicle import VehicleParams

__all__ = ["brake_curve", "brake_table", "speed_drops"]

_CURVE_STEP = 0.5
"""Speed step of a braking curve [m/s]."""


def brake_curve(vehicle: VehicleParams, v_max: float) -> tuple[tuple[float, float], ...]:
    """``(speed [m/s], largest deceleration [m/s^2])`` from 0 to ``v_max`` every 0.5 m/s; ``()`` without
    :attr:`~vpbo.vehicle.VehicleParams.stable_braking`."""
    if not vehicle.stable_braking:
        return ()
    speeds = np.append(np.arange(0.0, v_max, _CURVE_STEP), v_max)
    return tuple((float(v), float(vehicle.brake_limit(float(v)))) for v in speeds)


def brake_table(curve: tuple[tuple[float, float], ...]) -> tuple[np.ndarray, np.ndarray]:
    """A braking curve as its speeds [m/s] and decelerations [m/s^2], shape (M,) each (``curve`` not empty)."""
    speeds, limits = (np.array(c, dtype=float) for c in zip(*curve, strict=True))
    return speeds, limits


def speed_drops(table: tuple[np.ndarray, np.ndarray], v: np.ndarray, t_s: float) -> np.ndarray:
    """The largest speed decrease of each stage [m/s], shape (N+1,) for planned speeds ``v`` (N,) [m/s].

    The deceleration of the :func:`brake_table` ``table`` at each stage's planned speed (linear
    interpolation, held beyond its ends) times the step ``t_s`` [s]; the last stage repeats the one
    before.
    """
    drop = np.interp(v, *table) * t_s
    return np.append(drop, drop[-1])
