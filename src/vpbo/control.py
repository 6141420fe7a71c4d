"""The simulator-agnostic controller interface.

Any controller (the VPMPCC and MPCC planners, the VTAPP baseline) maps the
measured state of the car to a chassis command. A robot's control loop or
another simulator can drive a controller through this interface alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Protocol, runtime_checkable

PLANNER_NAMES: tuple[str, ...] = ("vpmpcc", "mpcc", "vtapp")
"""Every controller vpbo can race, by the name the CLI, params files and logs use.

The one registry of planner names: the first two are optimal-control planners
(:data:`OCP_PLANNERS`, tuned by θ), ``"vtapp"`` is the pure-pursuit baseline.
"""

OCP_PLANNERS: tuple[str, ...] = ("vpmpcc", "mpcc")
"""The planners built from an optimal control problem (a :class:`~vpbo.planner.PlannerSpec` formulation)."""

Formulation = Literal["vpmpcc", "mpcc"]
"""Type of an OCP planner's name."""


@dataclass(frozen=True)
class Observation:
    """What a controller measures at one control tick.

    Attributes
    ----------
    t
        Time [s].
    x, y
        Position of the centre of gravity in the track frame [m].
    psi
        Yaw angle [rad].
    vx, vy
        Body-frame longitudinal and lateral velocity [m/s].
    yaw_rate
        Yaw rate [rad/s].
    delta
        Measured steering angle [rad].
    """

    t: float
    x: float
    y: float
    psi: float
    vx: float
    vy: float = 0.0
    yaw_rate: float = 0.0
    delta: float = 0.0


@dataclass(frozen=True)
class Command:
    """A chassis command: commanded speed [m/s] and steering angle [rad]."""

    v: float
    delta: float


@dataclass(frozen=True)
class ControlOutput:
    """A command and what it cost to compute.

    Attributes
    ----------
    command
        The command to apply.
    solve_time
        Wall time of the computation [s].
    cost
        Optimal cost of the plan (NaN for controllers without one).
    status
        Short solver status, ``"ok"`` when the plan was used.
    fallback
        True when the solve failed and a fallback plan produced the command.
    s
        Arc length of the car on the controller's reference line [m]
        (unwrapped; NaN when unknown).
    plan_xy
        Planned positions, tuple of (x, y) pairs [m]; empty if none.
    """

    command: Command
    solve_time: float = 0.0
    cost: float = float("nan")
    status: str = "ok"
    fallback: bool = False
    s: float = float("nan")
    plan_xy: tuple[tuple[float, float], ...] = field(default=(), repr=False)


@dataclass(frozen=True)
class TrackedCar:
    """Another car as an opponent tracker reports it at one control tick.

    Attributes
    ----------
    car
        Index of the car in the race [-].
    t
        Time of the observation [s].
    x, y
        Position of its centre of gravity [m], with the tracker's noise.
    psi
        Yaw angle [rad], with the tracker's noise.
    speed
        Speed over ground [m/s], with the tracker's noise.
    length, width
        Size of its footprint [m].
    """

    car: int
    t: float
    x: float
    y: float
    psi: float
    speed: float
    length: float
    width: float


@runtime_checkable
class Controller(Protocol):
    """Protocol every vpbo controller implements."""

    name: str

    def reset(self, obs: Observation) -> None:
        """Prepare for a run that starts at ``obs`` (clears warm starts)."""

    def step(self, obs: Observation) -> ControlOutput:
        """Return the command for the measured state ``obs``."""


@runtime_checkable
class OpponentAware(Protocol):
    """A controller that also takes the tracked opponents at every tick.

    A race with several cars calls :meth:`step_with_opponents` on a
    controller that has it, and :meth:`Controller.step` on one that has not
    (which then races as if alone).
    """

    name: str

    def reset(self, obs: Observation) -> None:
        """Prepare for a run that starts at ``obs`` (clears warm starts)."""

    def step_with_opponents(self, obs: Observation, opponents: tuple[TrackedCar, ...]) -> ControlOutput:
        """Return the command for the measured state ``obs`` with the others seen as ``opponents``."""
