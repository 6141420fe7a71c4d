"""From odometry to a vpbo :class:`~vpbo.control.Observation`, and back, apart from ROS.

A ``nav_msgs/Odometry`` gives the pose of one point of the car in the map frame (the F1TENTH
``base_link`` sits at the rear-axle centre; f1tenth_gym_ros reports the centre of gravity) and
its twist in the car's own frame at that point. vpbo's controllers observe the centre of
gravity: the CG lies ``offset`` ahead of the pose point along the heading, and its lateral
velocity is the point's plus ``offset · r`` (rigid body). Odometry measures no steering angle:
:class:`SteeringEstimate` follows the commands through the car's steering servo (first-order
lag under the rate limit of :class:`~vpbo.vehicle.VehicleParams`).
"""

from __future__ import annotations

import math

from vpbo.control import Observation
from vpbo.geometry.angles import wrap_angle
from vpbo.vehicle import VehicleParams

__all__ = ["SteeringEstimate", "YawTracker", "pose_offset", "quaternion_from_yaw", "to_cg", "to_point",
           "yaw_from_quaternion"]


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """The yaw [rad] of a unit quaternion (rotation about z), in (-pi, pi]."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_from_yaw(psi: float) -> tuple[float, float, float, float]:
    """The quaternion ``(x, y, z, w)`` of a rotation by ``psi`` [rad] about z."""
    return 0.0, 0.0, math.sin(0.5 * psi), math.cos(0.5 * psi)


def pose_offset(pose_point: str, vehicle: VehicleParams) -> float:
    """Distance [m] from the odometry's pose point forward to the CG: ``l_r`` for ``"rear_axle"``, 0 for ``"cg"``."""
    return float(vehicle.l_r) if pose_point == "rear_axle" else 0.0


def to_cg(x: float, y: float, psi: float, vy: float, r: float, offset: float) -> tuple[float, float, float]:
    """The CG's ``(x, y, vy)`` [m, m, m/s] from a point ``offset`` [m] behind it, its lateral velocity and ``r``."""
    return x + offset * math.cos(psi), y + offset * math.sin(psi), vy + offset * r


def to_point(x: float, y: float, psi: float, vy: float, r: float, offset: float) -> tuple[float, float, float]:
    """The inverse of :func:`to_cg`: ``(x, y, vy)`` of the point ``offset`` [m] behind the CG."""
    return x - offset * math.cos(psi), y - offset * math.sin(psi), vy - offset * r


class YawTracker:
    """Continuous yaw from wrapped yaws: each one unwrapped next to the previous."""

    def __init__(self) -> None:
        self._psi: float | None = None

    def __call__(self, psi: float) -> float:
        """The continuous yaw [rad] for the wrapped ``psi`` [rad]."""
        self._psi = psi if self._psi is None else self._psi + wrap_angle(psi - self._psi)
        return self._psi

    def reset(self) -> None:
        """Forget the previous yaw."""
        self._psi = None


class SteeringEstimate:
    """The steering angle the servo has reached, from the commands sent to it.

    Parameters
    ----------
    vehicle
        ``steer_time_constant`` [s], ``steer_rate_max`` [rad/s] and ``steer_max`` [rad].
    """

    def __init__(self, vehicle: VehicleParams) -> None:
        self.tau = max(float(vehicle.steer_time_constant), 1e-3)
        self.rate = float(vehicle.steer_rate_max)
        self.limit = float(vehicle.steer_max)
        self.delta = 0.0
        self._command = 0.0
        self._t: float | None = None

    def command(self, t: float, delta: float) -> None:
        """A command ``delta`` [rad] sent at ``t`` [s]."""
        self.at(t)
        self._command = max(-self.limit, min(self.limit, float(delta)))

    def at(self, t: float) -> float:
        """The estimate at ``t`` [s] [rad] (integrated from the last call in steps of at most 5 ms)."""
        if self._t is None:
            self._t = float(t)
            return self.delta
        dt = float(t) - self._t
        if dt > 0.0:
            n = max(1, math.ceil(dt / 0.005))
            h = dt / n
            for _ in range(n):
                rate = (self._command - self.delta) / self.tau
                self.delta += h * max(-self.rate, min(self.rate, rate))
            self._t = float(t)
        return self.delta

    def reset(self, delta: float = 0.0) -> None:
        """Start again at ``delta`` [rad], with no command and no time."""
        self.delta, self._command, self._t = float(delta), float(delta), None


def observation(t: float, x: float, y: float, psi: float, vx: float, vy: float, yaw_rate: float,
                delta: float) -> Observation:
    """A controller's :class:`~vpbo.control.Observation` of the CG (arguments in its units)."""
    return Observation(t=t, x=x, y=y, psi=psi, vx=vx, vy=vy, yaw_rate=yaw_rate, delta=delta)
