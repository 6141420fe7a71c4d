"""Opponents to race against: VTAPP or VPMPCC at a speed scale, and a defender that blocks.

An opponent is named ``kind:scale[@gap]`` (:meth:`OpponentSpec.parse`):

* ``vtapp:0.85``: VTAPP on the reference line with its velocity profile
  scaled by 0.85 (:func:`scaled_reference`);
* ``vpmpcc:0.9``: the VPMPCC planner, with its own θ, on the reference line
  with the profile scaled by 0.9;
* ``defender:0.85``: :class:`Defender`, VTAPP at that scale that moves
  across to block a car close behind it.

``@gap`` is its start slot: ``@1.0s`` (or ``@1.0``) one second of the
reference profile ahead of the start line, ``@2.5m`` 2.5 m ahead, a
negative value behind (:class:`~vpbo.race.multi.StartSlot`).

Notes
-----
**Scaling the profile** multiplies the speeds by ``k``, the accelerations
by ``k^2`` and divides the node times by ``k``: the same line driven ``k``
times as fast. VTAPP tracks the profile it is given, so its pace scales by
about ``k``; the VPMPCC planner is pulled towards the profile by its
velocity-prediction cost but also rewarded for progress, so its pace need
not scale by exactly ``k`` (measure it).

**The defender's rule.** At every tick the defender looks for the nearest
tracked car behind it on its reference line within ``trigger_distance``
(arc length between the two projections, the attacker's behind the
defender's). If there is one, its target lateral offset from the reference
line is the attacker's offset there (so that it sits in the attacker's
path), else 0. The offset it drives moves toward the target at no more than
``lateral_rate``, and is clipped into the track: at most the distance from
the line to each boundary, less half the car's width and ``margin``. The
pure-pursuit point is the reference line's point shifted by that offset
along the line's normal; speed is VTAPP's, on the scaled profile.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from vpbo._config import Range, check_fields, checked
from vpbo.baselines import PursuitPoint, Vtapp, VtappParams
from vpbo.control import Command, Controller, ControlOutput, Observation, TrackedCar
from vpbo.errors import ConfigError
from vpbo.race.multi import StartSlot
from vpbo.raceline import Raceline
from vpbo.vehicle import VehicleParams

if TYPE_CHECKING:
    import casadi as ca

    from vpbo.planner import StageFunctions, Theta
    from vpbo.race.setup import RaceSetup

OPPONENT_KINDS: tuple[str, ...] = ("vtapp", "vpmpcc", "defender")
"""The opponents :meth:`OpponentSpec.parse` knows."""

_SPEC = re.compile(r"^(?P<kind>[a-z]+):(?P<scale>[^@]+)(?:@(?P<gap>[^@]*?)(?P<unit>[sm]?))?$")


def scaled_reference(reference: Raceline, scale: float) -> Raceline:
    """``reference`` with its velocity profile scaled by ``scale`` [-] (see the module notes)."""
    if not (math.isfinite(scale) and scale > 0.0):
        raise ConfigError(f"speed scale must be positive, got {scale!r}")
    return replace(reference, v=reference.v * scale, ax=reference.ax * scale * scale, t=reference.t / scale)


@dataclass(frozen=True)
class OpponentSpec:
    """One opponent: its kind, its speed scale and its start slot.

    Attributes
    ----------
    kind
        One of :data:`OPPONENT_KINDS`.
    scale
        Factor on the reference profile [-], in (0, 1.5].
    slot
        Its start slot, or ``None`` for the default one of its place.
    """

    kind: str
    scale: float
    slot: StartSlot | None = None

    def __post_init__(self) -> None:
        if self.kind not in OPPONENT_KINDS:
            raise ConfigError(f"opponent: unknown kind {self.kind!r} (choose from {', '.join(OPPONENT_KINDS)})")
        if isinstance(self.scale, bool) or not (isinstance(self.scale, int | float) and math.isfinite(self.scale)
                                                and 0.0 < self.scale <= 1.5):
            raise ConfigError(f"opponent {self.kind}: speed scale must be in (0, 1.5], got {self.scale!r}")

    @property
    def label(self) -> str:
        """``kind:scale``, its name in the outputs."""
        return f"{self.kind}:{self.scale:g}"

    @classmethod
    def parse(cls, text: str) -> OpponentSpec:
        """Read ``kind:scale[@gap]`` (see the module docstring).

        Raises
        ------
        ConfigError
            Anything else, with the expected form.
        """
        form = "expected kind:scale[@gap], e.g. vtapp:0.85 or vpmpcc:0.9@1.0s"
        m = _SPEC.match(text.strip())
        if m is None:
            raise ConfigError(f"opponent {text!r}: {form}")
        try:
            scale = float(m["scale"])
        except ValueError:
            raise ConfigError(f"opponent {text!r}: speed scale {m['scale']!r} is not a number ({form})") from None
        slot = None
        if m["gap"] is not None:
            try:
                ahead = float(m["gap"])
            except ValueError:
                raise ConfigError(f"opponent {text!r}: gap {m['gap']!r} is not a number ({form})") from None
            if not math.isfinite(ahead):
                raise ConfigError(f"opponent {text!r}: gap must be finite")
            slot = StartSlot(ahead, "m" if m["unit"] == "m" else "s")
        if m["kind"] not in OPPONENT_KINDS:
            raise ConfigError(f"opponent {text!r}: unknown kind {m['kind']!r} (choose from "
                              f"{', '.join(OPPONENT_KINDS)})")
        if not (math.isfinite(scale) and 0.0 < scale <= 1.5):
            raise ConfigError(f"opponent {text!r}: speed scale must be in (0, 1.5], got {m['scale']}")
        return cls(m["kind"], scale, slot)


@dataclass(frozen=True)
class DefenderParams:
    """The defender's blocking rule (see the module notes).

    Attributes
    ----------
    trigger_distance
        Largest arc length behind it at which a car is blocked [m], > 0.
    margin
        Clearance kept from the boundaries beyond half the car's width [m], >= 0.
    lateral_rate
        Fastest change of the lateral offset [m/s], > 0.
    """

    trigger_distance: float = checked(3.0, Range(0.0, closed="neither"))
    margin: float = checked(0.15, Range(0.0))
    lateral_rate: float = checked(1.0, Range(0.0, closed="neither"))

    def __post_init__(self) -> None:
        check_fields(self, what="defender")


class Defender(Vtapp):
    """VTAPP that blocks a car close behind it by moving across, within the track.

    Parameters
    ----------
    reference
        Its reference line (with the profile at its pace).
    vehicle
        Its vehicle parameters.
    params
        The blocking rule.
    vtapp
        VTAPP's gains; default :meth:`VtappParams.for_vehicle`.

    Attributes
    ----------
    offset
        The lateral offset from the reference line it drives now [m], positive to the left.
    """

    name: str = "defender"

    def __init__(self, reference: Raceline, vehicle: VehicleParams, params: DefenderParams | None = None,
                 vtapp: VtappParams | None = None) -> None:
        super().__init__(reference, vehicle, vtapp)
        self.blocking = DefenderParams() if params is None else params
        self.offset = 0.0
        self._t: float | None = None

    def reset(self, obs: Observation) -> None:
        """Locate the car on the line and drive on it (offset 0)."""
        super().reset(obs)
        self.offset, self._t = 0.0, None

    def step(self, obs: Observation) -> ControlOutput:
        """The command with no car seen: back towards the reference line."""
        return self.step_with_opponents(obs, ())

    def target_offset(self, s: float, opponents: tuple[TrackedCar, ...]) -> float:
        """The offset [m] to block the nearest car behind within reach, or 0, from arc length ``s`` [m]."""
        curve, reach = self.reference.curve, self.blocking.trigger_distance
        best, target = math.inf, 0.0
        for car in opponents:
            s_o, d_o = curve.project(np.array([car.x, car.y]), s_hint=np.array(s), window=reach + 1.0)
            behind = (s - float(s_o) + 0.5 * curve.length) % curve.length - 0.5 * curve.length
            if 0.0 < behind <= reach and behind < best:
                best, target = behind, float(d_o)
        return target

    def step_with_opponents(self, obs: Observation, opponents: tuple[TrackedCar, ...]) -> ControlOutput:
        """VTAPP's command, pursuing the reference line shifted by the blocking offset."""
        t0 = time.perf_counter()
        s = self._track_progress(obs)
        dt = 0.0 if self._t is None else max(obs.t - self._t, 0.0)
        self._t = obs.t
        step = self.blocking.lateral_rate * dt
        self.offset += min(max(self.target_offset(s, opponents) - self.offset, -step), step)
        speed = math.hypot(obs.vx, obs.vy)
        horizon = self.params.pose_preview
        pose = self.predict(obs, horizon)
        point = self._shifted(self.pursuit_point(pose, speed, s + speed * horizon - self.vehicle.l_r), pose)
        return ControlOutput(
            command=Command(v=self.speed_command(s, speed), delta=self.steering(point.curvature, speed)),
            solve_time=time.perf_counter() - t0, status="ok", s=self.progress,
        )

    def _shifted(self, point: PursuitPoint, pose: Observation) -> PursuitPoint:
        """``point`` moved by :attr:`offset`, clipped into the track, along the line's normal."""
        room_left, room_right = (float(v) for v in self.reference.corridor(point.s))
        keep = 0.5 * self.vehicle.width + self.blocking.margin
        offset = min(max(self.offset, -(room_right - keep)), room_left - keep) if room_left + room_right > 2 * keep \
            else 0.0
        if offset == 0.0:
            return point
        nx, ny = (float(v) for v in self.reference.curve.normal(point.s))
        gx, gy = point.x + offset * nx, point.y + offset * ny
        c, sn = math.cos(pose.psi), math.sin(pose.psi)
        rx, ry = pose.x - self.vehicle.l_r * c, pose.y - self.vehicle.l_r * sn
        dx, dy = gx - rx, gy - ry
        distance = max(math.hypot(dx, dy), 1e-6)
        alpha = math.atan2(-sn * dx + c * dy, c * dx + sn * dy)
        return PursuitPoint(s=point.s, x=gx, y=gy, distance=distance, alpha=alpha,
                            curvature=2.0 * math.sin(alpha) / distance)


def make_opponent(spec: OpponentSpec, setup: RaceSetup, theta: Theta | None = None, *,
                  funcs: StageFunctions | None = None, predictor: ca.Function | None = None,
                  compile: bool = True) -> tuple[Controller, Raceline]:
    """The controller of an opponent and its reference line (the setup's, at the opponent's pace).

    Parameters
    ----------
    spec
        The opponent.
    setup
        A set-up whose reference is the minimum-curvature line (VPMPCC's or
        VTAPP's) and whose spec is VPMPCC's.
    theta
        θ of a ``vpmpcc`` opponent (unused otherwise).
    funcs, predictor
        Loaded stage functions and pose prediction of ``setup``'s spec for a ``vpmpcc`` opponent,
        reused instead of loaded again (``None``: loaded).
    compile
        Compile the planner's functions (``vpmpcc``).
    """
    from vpbo.race.setup import make_controller

    if setup.planner == "mpcc":
        raise ConfigError("opponents race on the minimum-curvature line: give a vpmpcc or vtapp set-up")
    reference = scaled_reference(setup.reference, spec.scale)
    if spec.kind == "vtapp":
        return Vtapp(reference, setup.vehicle), reference
    if spec.kind == "defender":
        return Defender(reference, setup.vehicle), reference
    own = replace(setup, planner="vpmpcc", reference=reference)
    return make_controller(own, theta, funcs=funcs, predictor=predictor, compile=compile), reference
