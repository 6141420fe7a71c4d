"""The driving node's safety logic, apart from ROS: enable, stale odometry, pose jumps, speed limits.

:class:`Supervisor` decides at every control tick whether the planner's command goes out
(:attr:`Mode.DRIVE`), or a stop: :attr:`Mode.DISABLED` (not enabled: zero speed and zero
steering, the planner idle) or :attr:`Mode.HOLD` (zero speed, the steering held, until the car
is enabled again). A hold starts when

* no pose (or, with a separate speed topic, no speed) has arrived for ``odom_timeout`` while
  the car was driving (before it first drives, the car waits for fresh odometry, unlatched);
* a pose lies further than ``max_pose_jump`` from the previous one (a localisation jump);
* the run has done its laps, or the node is stopping.

A hold is latched: fresh odometry alone does not release it. A message ``true`` on the enable
topic does, when the odometry is fresh; ``false`` disables. Times are seconds on one clock
(the node's).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

__all__ = ["Mode", "Supervisor", "limit_speed"]


class Mode(enum.Enum):
    """What the node publishes at a tick."""

    DISABLED = "disabled"
    """Not enabled: zero speed, zero steering; the planner does not run."""
    HOLD = "hold"
    """A fault or the end of the run: zero speed, the last steering held; the planner does not run."""
    DRIVE = "drive"
    """The planner's command, limited by :func:`limit_speed`."""


def limit_speed(v: float, *, scale: float, cap: float) -> float:
    """The commanded speed for the planner's ``v`` [m/s]: ``min(scale * v, cap)``, never negative.

    Parameters
    ----------
    v
        The planner's speed [m/s] (a non-finite speed gives 0).
    scale
        Speed scale, in (0, 1] [-].
    cap
        Largest speed [m/s].
    """
    if not math.isfinite(v):
        return 0.0
    return max(0.0, min(scale * v, cap))


@dataclass
class _Fresh:
    arrival: float | None = None


class Supervisor:
    """The mode of the driving node from the odometry, the enable topic and the clock.

    Parameters
    ----------
    odom_timeout
        Longest age of the last pose (and speed) [s] for driving.
    max_pose_jump
        Largest distance between two consecutive poses [m].
    start_enabled
        Enabled from the start.
    separate_speed
        Speeds come on their own topic, which must be fresh too.
    """

    def __init__(self, *, odom_timeout: float, max_pose_jump: float, start_enabled: bool = False,
                 separate_speed: bool = False) -> None:
        self.odom_timeout = float(odom_timeout)
        self.max_pose_jump = float(max_pose_jump)
        self.enabled = bool(start_enabled)
        self.hold_reason: str | None = None
        self._pose = _Fresh()
        self._speed = _Fresh() if separate_speed else None
        self._last_xy: tuple[float, float] | None = None
        self._was_driving = False

    # -------------------------------------------------------------- inputs
    def on_pose(self, t: float, x: float, y: float) -> str | None:
        """A pose arrived at ``t`` [s]; returns the hold reason when it jumped, else ``None``."""
        reason = None
        if self._last_xy is not None:
            jump = math.hypot(x - self._last_xy[0], y - self._last_xy[1])
            if not jump <= self.max_pose_jump:
                reason = f"pose jump of {jump:.2f} m (max_pose_jump {self.max_pose_jump:g} m)"
                self.hold(reason)
        self._last_xy = (x, y)
        self._pose.arrival = t
        return reason

    def on_speed(self, t: float) -> None:
        """A speed (twist) arrived at ``t`` [s] on the separate speed topic."""
        if self._speed is not None:
            self._speed.arrival = t

    def on_enable(self, flag: bool, t: float) -> str:
        """A message on the enable topic at ``t`` [s]; returns what it did, for the log."""
        if not flag:
            self.enabled, self._was_driving = False, False
            return "disabled"
        was, self.hold_reason = self.hold_reason, None
        self.enabled, self._was_driving = True, False
        text = f"enabled (hold released: {was})" if was else "enabled"
        stale = self.stale(t)
        return text + (f"; waiting: {stale}" if stale else "")

    def hold(self, reason: str) -> None:
        """Hold the car at zero speed until it is enabled again (the first reason is kept)."""
        if self.hold_reason is None:
            self.hold_reason = reason

    # -------------------------------------------------------------- decision
    def stale(self, t: float) -> str | None:
        """Why the odometry is not fresh at ``t`` [s], or ``None``."""
        for name, fresh in (("odometry", self._pose), ("speed", self._speed)):
            if fresh is None:
                continue
            if fresh.arrival is None:
                return f"no {name} received yet"
            age = t - fresh.arrival
            if age > self.odom_timeout:
                return f"{name} {age:.3f} s old (odom_timeout {self.odom_timeout:g} s)"
        return None

    def mode(self, t: float) -> Mode:
        """The mode at the tick at ``t`` [s].

        Until the first fresh odometry after enabling, the car waits (:attr:`Mode.HOLD`, not
        latched); once it has driven, a stale input latches a hold.
        """
        if not self.enabled:
            self._was_driving = False
            return Mode.DISABLED
        if self.hold_reason is None:
            stale = self.stale(t)
            if stale is None:
                self._was_driving = True
                return Mode.DRIVE
            if self._was_driving:
                self.hold(stale)
        return Mode.HOLD

    @property
    def driving(self) -> bool:
        """True after a tick in :attr:`Mode.DRIVE` with no hold or disable since."""
        return self._was_driving and self.enabled and self.hold_reason is None
