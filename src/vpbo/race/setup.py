"""The standard racing set-up shared by ``vpbo race``, ``vpbo tune`` and the experiments.

:func:`make_setup` turns a track, a planner name and a vehicle into
everything a closed-loop run needs: the controller's reference line (the
minimum-curvature line with its RVP for VPMPCC and VTAPP, the centerline for
MPCC), the "vehicle limits" line at the plant's full grip, and the planner
spec. :func:`make_controller` builds the controller for a θ.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar, Literal

from vpbo._config import Range, Rule, check_fields
from vpbo.control import PLANNER_NAMES, Controller
from vpbo.errors import ConfigError, ParamsError
from vpbo.planner import PlannerSpec, StageFunctions, Theta, build_planner
from vpbo.planner.spec import ADDITIONS, AS_PRINTED_SETUP, DEFAULT_ADDITIONS, LATERAL_LIMIT, PLANNER_VERSIONS
from vpbo.race.runner import RaceLog, run_race
from vpbo.race.stepper import RaceConfig
from vpbo.raceline import Raceline, compute_raceline
from vpbo.sim import SimConfig, Simulator
from vpbo.track import Track
from vpbo.vehicle import VehicleParams

if TYPE_CHECKING:
    import casadi as ca

TIMEOUT_FACTOR: float = 3.0
"""By default a lap times out after this many vehicle-limits lap times [-]."""

_FRACTION = Range(0.0, 1.0, closed="right")
_CLEARANCE = Range(0.0, 5.0, closed="left")


@dataclass(frozen=True)
class SetupOptions:
    """Choices of the standard set-up.

    Attributes
    ----------
    rvp_friction
        Fraction of μ g the reference velocity profile uses [-]; kept inside
        the plant's grip so that the RVP is drivable.
    raceline_margin
        Clearance from the boundaries kept by the reference line, beyond half
        the car width [m].
    lateral_limit
        The planner's friction-aware limit a_y,max as a fraction of μ g [-]
        (default :data:`vpbo.planner.spec.LATERAL_LIMIT`).
    friction_aware
        Use the planner's soft lateral-acceleration limit.
    limits_margin
        Clearance beyond half the car width of the "vehicle limits" line [m]
        (the ideal line, closer to the boundaries than the reference).
    nonlinear_understeer
        Correct the planner's steering command with the car's steady-state
        steering map from its tyre curves
        (:meth:`~vpbo.vehicle.VehicleParams.understeer_curve`) instead of the
        linear understeer gradient.
    as_printed
        The planner exactly as the paper prints eq. (6): none of the planner's
        additions (``additions`` is ignored), no stage bounds on the changes of
        speed and steering, no pose prediction, no steering correction and no
        weighting of the steering-change penalty, the previous speed input the
        last command. It also sets ``friction_aware`` and
        ``nonlinear_understeer`` to False, whatever they were given as
        (:data:`vpbo.planner.spec.AS_PRINTED_SETUP`): the paper's formulation
        has no friction limit.
    additions
        The planner's additions to use, names from
        :data:`vpbo.planner.spec.ADDITIONS`; ``None``: the default ones
        (:data:`~vpbo.planner.spec.DEFAULT_ADDITIONS`, planner version 0.4);
        those of another version are
        :func:`vpbo.planner.spec.version_additions` of it (``()``: version 0.1).
    latency
        The plant's actuation delay [s] the planner plans for (its pose is
        predicted over it); race on a plant with the same
        :attr:`vpbo.sim.SimConfig.latency`.
    """

    rvp_friction: float = 0.9
    raceline_margin: float = 0.3
    lateral_limit: float = LATERAL_LIMIT
    friction_aware: bool = True
    limits_margin: float = 0.1
    nonlinear_understeer: bool = True
    as_printed: bool = False
    additions: tuple[str, ...] | None = None
    latency: float = 0.0

    field_rules: ClassVar[Mapping[str, Rule]] = {
        "rvp_friction": _FRACTION, "lateral_limit": _FRACTION,
        "raceline_margin": _CLEARANCE, "limits_margin": _CLEARANCE,
        "latency": Range(0.0, 1.0, closed="left"),
    }
    """The rules of the fields (checked by :func:`vpbo._config.check_fields`; the booleans are checked
    to be true or false)."""

    def __post_init__(self) -> None:
        check_fields(self, what="setup:")
        if self.additions is not None:
            chosen = tuple(self.additions)
            bad = sorted(n for n in chosen if n not in ADDITIONS)
            if bad:
                raise ConfigError(
                    f"setup: additions: unknown planner addition {bad[0]!r} (choose from {', '.join(ADDITIONS)})"
                )
            object.__setattr__(self, "additions", tuple(n for n in ADDITIONS if n in chosen))
        if self.as_printed:
            for name, value in AS_PRINTED_SETUP.items():
                object.__setattr__(self, name, value)

    @property
    def chosen_additions(self) -> tuple[str, ...]:
        """The planner additions in use: :attr:`additions`, or the default ones."""
        return DEFAULT_ADDITIONS if self.additions is None else tuple(self.additions)


@dataclass(frozen=True)
class RaceSetup:
    """Everything a closed-loop run on one track needs.

    Attributes
    ----------
    track
        The track.
    planner
        ``"vpmpcc"``, ``"mpcc"`` or ``"vtapp"``.
    vehicle
        Vehicle parameters of the plant (and of the planner's limits).
    reference
        The controller's reference line and speed profile.
    limits
        Minimum-curvature line with its profile at the plant's full grip:
        the "vehicle limits" row of Table II.
    spec
        Planner settings (unused by VTAPP).
    options
        The choices that produced it.
    """

    track: Track
    planner: str
    vehicle: VehicleParams
    reference: Raceline
    limits: Raceline
    spec: PlannerSpec
    options: SetupOptions = field(default_factory=SetupOptions)

    @property
    def reference_length(self) -> float:
        """D_ref [m]."""
        return self.reference.length

    def make_simulator(self, config: SimConfig = SimConfig()) -> Simulator:
        """A fresh plant on this track."""
        return Simulator(self.vehicle, self.track, config)

    def race(self, theta: Theta | None, laps: int, sim: SimConfig = SimConfig()) -> RaceLog:
        """Race the controller with ``theta`` (``None`` for VTAPP) ``laps`` laps from a standing start.

        Parameters
        ----------
        theta
            Planner parameters.
        laps
            Laps to race [-]; the race stops at the first failed lap.
        sim
            Settings of the fresh plant.

        Returns
        -------
        RaceLog
            The run (:func:`vpbo.race.run_race` with :meth:`race_config`).
        """
        controller = make_controller(self, theta)
        return run_race(controller, self.make_simulator(sim), self.track, self.reference, self.race_config(laps))

    def race_config(self, laps: int, lap_timeout: float | None = None) -> RaceConfig:
        """:class:`~vpbo.race.RaceConfig` for ``laps`` laps on this track.

        Parameters
        ----------
        laps
            Laps to race [-].
        lap_timeout
            Longest allowed lap [s]; ``None``: :data:`TIMEOUT_FACTOR` times the vehicle-limits
            lap time of this track and car.
        """
        timeout = TIMEOUT_FACTOR * self.limits.lap_time if lap_timeout is None else lap_timeout
        if not (timeout > 0.0 and timeout < float("inf")):
            raise ConfigError(f"lap timeout must be positive and finite, got {timeout!r}")
        return RaceConfig(laps=laps, lap_timeout=timeout)

    def __repr__(self) -> str:
        ref, lim = self.reference, self.limits
        return (f"RaceSetup({self.planner} on {self.track.name!r}: reference {ref.kind} {ref.length:.2f} m, "
                f"RVP lap {ref.lap_time:.3f} s at {ref.friction_scale:g} μg; "
                f"vehicle limits lap {lim.lap_time:.3f} s)")

    @property
    def planner_label(self) -> str:
        """The planner's set-up: ``"as printed"``, else ``"friction limit on"`` / ``"off"``, followed by
        ``", version V"`` when the additions are those of an earlier planner version
        (:data:`~vpbo.planner.spec.PLANNER_VERSIONS`), or ``", with …"`` / ``", without …"`` naming the
        additions that differ from the default ones."""
        if self.options.as_printed:
            return "as printed"
        label = f"friction limit {'on' if self.spec.shape.friction_aware else 'off'}"
        chosen = self.options.chosen_additions
        version = next((v for v, a in PLANNER_VERSIONS.items() if a == chosen and a != DEFAULT_ADDITIONS), None)
        if version is not None:
            return label + f", version {version}"
        extra = [n for n in chosen if n not in DEFAULT_ADDITIONS]
        missing = [n for n in DEFAULT_ADDITIONS if n not in chosen]
        return label + (f", with {', '.join(extra)}" if extra else "") + (
            f", without {', '.join(missing)}" if missing else "")

    def _repr_html_(self) -> str:
        from vpbo._format import fmt, html_table

        ref, lim = self.reference, self.limits
        rows = [
            ("reference line", f"{ref.kind}, {fmt(ref.length, 2, 'm')}"),
            ("RVP", f"lap {fmt(ref.lap_time, 3, 's')}, max {fmt(ref.max_speed, 2, 'm/s')}, "
                    f"{ref.friction_scale:g} μg"),
            ("vehicle limits", f"lap {fmt(lim.lap_time, 3, 's')}, {fmt(lim.length, 2, 'm')}, "
                               f"mean {fmt(lim.mean_speed, 2, 'm/s')}"),
            ("planner", f"{self.spec.shape.formulation}, {self.planner_label}" if self.planner != "vtapp" else "vtapp"),
        ]
        return html_table(f"RaceSetup: {self.planner} on {self.track.name}", rows)


def vehicle_limits(track: Track, vehicle: VehicleParams, options: SetupOptions = SetupOptions()) -> Raceline:
    """The "vehicle limits" line of ``vehicle`` on ``track``: the minimum-curvature line at its full grip,
    ``options.limits_margin`` clear (the limits of :func:`make_setup`)."""
    return compute_raceline(track, vehicle, friction_scale=1.0, margin=options.limits_margin)


def make_setup(
    track: Track,
    planner: str = "vpmpcc",
    vehicle: VehicleParams | None = None,
    options: SetupOptions = SetupOptions(),
    spec: PlannerSpec | None = None,
) -> RaceSetup:
    """Build the standard set-up (computes the reference and limit lines)."""
    if planner not in PLANNER_NAMES:
        raise ParamsError(f"unknown planner {planner!r} (choose from {', '.join(PLANNER_NAMES)})")
    vehicle = VehicleParams() if vehicle is None else vehicle
    limits = vehicle_limits(track, vehicle, options)
    kind: Literal["mincurv", "centerline"] = "centerline" if planner == "mpcc" else "mincurv"
    reference = compute_raceline(track, vehicle, kind=kind, friction_scale=options.rvp_friction,
                                 margin=options.raceline_margin)
    if spec is None:
        spec = PlannerSpec.for_vehicle(
            vehicle, "mpcc" if planner == "mpcc" else "vpmpcc", friction_aware=options.friction_aware,
            lateral_limit=options.lateral_limit, nonlinear_understeer=options.nonlinear_understeer,
            latency=options.latency, additions=options.chosen_additions,
            as_printed=options.as_printed,
        )
    return RaceSetup(track, planner, vehicle, reference, limits, spec, options)


def make_controller(
    setup: RaceSetup, theta: Theta | None = None, *, compile: bool = True,
    funcs: StageFunctions | None = None, predictor: ca.Function | None = None,
) -> Controller:
    """The controller of ``setup`` with parameters ``theta`` (planners only).

    ``funcs`` and ``predictor`` are already loaded stage functions and an already built pose
    prediction to reuse (see :func:`vpbo.planner.build_planner`); ``None`` loads or builds them.
    """
    if setup.planner == "vtapp":
        from vpbo.baselines import Vtapp

        return Vtapp(setup.reference, setup.vehicle)
    if theta is None:
        raise ParamsError(f"{setup.planner} needs planner parameters θ")
    return build_planner(setup.reference, theta, setup.spec, compile=compile, funcs=funcs, predictor=predictor)
