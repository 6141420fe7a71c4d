"""Planner settings, described as data.

:class:`PlannerSpec` holds everything but θ (:mod:`vpbo.planner.theta`) that defines a planner, in
named sections: :class:`Shape` (what shapes the generated code), :class:`CarLimits` (the car's
geometry and limits as the plan sees them), :class:`Prediction` (how the plan predicts the car),
:class:`SteeringCorrection` (from the planned steering angle to the command), :class:`CostSettings`
(normalisations, corridor and penalties beyond θ), :class:`SolverScheme` and :class:`FailurePolicy`.
Only the :class:`Shape` shapes the generated code; the horizon shapes the QP but needs no
compilation; every weight is a runtime value.

:meth:`PlannerSpec.for_vehicle` is the one place where a car's numbers enter a spec, and
:data:`PLANNER_VERSIONS` names the planners vpbo has shipped, by version.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar, Literal

from vpbo._config import Integer, Range, Rule, check_fields, checked
from vpbo.control import Formulation
from vpbo.errors import ParamsError
from vpbo.planner.braking import brake_curve
from vpbo.planner.dynamics import DYNAMIC_PARAMS, dynamic_params
from vpbo.planner.ocp import Model, Regularization
from vpbo.vehicle import G, VehicleParams

LATERAL_LIMIT: float = 0.85
"""Default lateral-acceleration limit of the friction-aware planner, as a fraction of μ g [-]."""

_VEHICLE = VehicleParams()  # the default car, whose numbers are PlannerSpec's defaults


ADDITIONS: tuple[str, ...] = (
    "slip", "boundary", "step_regularization", "plant_delay", "load_steering", "reference_at_position",
    "grip", "dynamics", "footprint",
)
"""The planner's switchable additions to the paper's formulation (:meth:`PlannerSpec.for_vehicle`,
:attr:`vpbo.race.SetupOptions.additions`, ``vpbo race --with/--without``, the ablations of
:mod:`vpbo.experiments.suite`):

``slip``
    the rear axle's steady-state slip in the kinematic prediction model (:attr:`Prediction.slip_gain`);
``boundary``
    the track boundary as an exact penalty (:attr:`CostSettings.boundary_weight`);
``step_regularization``
    the regularisation of the QP step instead of the absolute states (:attr:`Shape.regularization`);
``plant_delay``
    the pose predicted over the plant's latency as well as the steering servo's response;
``load_steering``
    the steering correction scaled by the understeer gradient under the planned acceleration
    (:attr:`SteeringCorrection.load_aware_steering`);
``reference_at_position``
    references taken at the planned position (:attr:`CostSettings.reference_at_position`);
``grip``
    each axle's friction ellipse with load transfer (:attr:`CarLimits.grip`);
``dynamics``
    the dynamic single-track prediction model (:mod:`vpbo.planner.dynamics`,
    :attr:`Shape.model`): the car's lateral velocity, yaw rate, steering servo and
    speed servo predicted, the steering commanded as planned (no steady-state correction,
    no ``slip``), the pose predicted only over the dead time and latency;
``footprint``
    the boundary rows keep the car's whole footprint on the track, not only its width: the
    room to each boundary less the lateral reach of the footprint's corners at the previous
    plan's heading relative to the reference line (:attr:`CostSettings.boundary_footprint`).
"""

KINEMATIC_ADDITIONS: tuple[str, ...] = ADDITIONS[:4]
"""The default additions without ``dynamics``: the kinematic planner of version 0.2
(``vpbo race --planner-version 0.2``, or ``--without dynamics``)."""

DYNAMIC_ADDITIONS: tuple[str, ...] = (*KINEMATIC_ADDITIONS, "dynamics")
"""The additions of planner version 0.3: the kinematic planner's and the dynamic model."""

DEFAULT_ADDITIONS: tuple[str, ...] = (*DYNAMIC_ADDITIONS, "footprint")
"""The additions on by default: those that earn their place (docs/results.md, "The planner's
additions"). ``dynamics`` is what makes the planner hold generated circuits at 10-14 m/s (every
track of the suite, where the kinematic planner completes 4 of 11); ``boundary``,
``step_regularization`` and ``plant_delay`` keep the plan inside the track, its cost flat over a
race and its pose prediction matched to the car's latency; ``footprint`` keeps the corners of
the car inside the track when it runs at a slip angle along a wall. ``slip`` stays in the set so that
``without dynamics`` gives the kinematic planner of version 0.2; the dynamic model has
its own slip and ignores it. The other three cost lap time or completed laps and are off unless
asked for."""

PLANNER_VERSIONS: Mapping[str, tuple[str, ...]] = MappingProxyType({
    "0.1": (),
    "0.2": KINEMATIC_ADDITIONS,
    "0.3": DYNAMIC_ADDITIONS,
    "0.4": DEFAULT_ADDITIONS,
})
"""The planners vpbo has shipped, by version, as the additions each uses
(``vpbo race --planner-version``, :func:`version_additions`):

``"0.1"``
    the kinematic model of eq. (1) with the soft lateral-acceleration limit, and none of the
    additions (the absolute-state regularisation, no boundary penalty, a fixed pose prediction
    over the steering servo's response);
``"0.2"``
    the kinematic model with rear-axle slip, the boundary penalty, the step regularisation and
    the plant's latency in the pose prediction (:data:`KINEMATIC_ADDITIONS`);
``"0.3"``
    the dynamic single-track model with the same additions (:data:`DYNAMIC_ADDITIONS`);
``"0.4"``
    the same, with the boundary rows on the car's footprint (:data:`DEFAULT_ADDITIONS`), the
    default.
"""

PLANNER_VERSION: str = "0.4"
"""The default planner version, a key of :data:`PLANNER_VERSIONS`."""

QpInterface = Literal["direct", "casadi"]
"""How the QP solver reaches HPIPM (:data:`QP_INTERFACES`)."""

QP_INTERFACES: tuple[str, ...] = typing.get_args(QpInterface)
"""How the QP solver reaches HPIPM: the loop compiled into the planner library, or CasADi's ``conic`` interface."""

AS_PRINTED_SETUP: Mapping[str, bool] = MappingProxyType({"friction_aware": False, "nonlinear_understeer": False})
"""What the paper's eq. (6) as printed implies for the other set-up choices: no friction limit and
no steering correction, linear or not (:attr:`vpbo.race.SetupOptions.as_printed` sets them)."""


def version_additions(version: str) -> tuple[str, ...]:
    """The additions of planner ``version`` (a key of :data:`PLANNER_VERSIONS`)."""
    try:
        return PLANNER_VERSIONS[version]
    except KeyError:
        raise ParamsError(f"unknown planner version {version!r} (choose from "
                          f"{', '.join(PLANNER_VERSIONS)})") from None


_POSITIVE = Range(0.0, closed="neither")
_POSITIVE_OR_INF = Range(0.0, closed="neither", finite=False)


@dataclass(frozen=True, kw_only=True)
class Shape:
    """What shapes the generated code: one compiled library per distinct shape."""

    formulation: Formulation = "vpmpcc"
    """``"vpmpcc"`` (inputs v, δ, v_p; velocity prediction against the RVP) or ``"mpcc"`` (v_p tied
    to v, no velocity-prediction term)."""
    friction_aware: bool = True
    """Add the soft per-stage lateral-acceleration limit ``|a_y| <= a_y_max``; off reproduces the
    paper's formulation exactly as printed."""
    model: Model = "kinematic"
    """The prediction model: ``"kinematic"`` (eq. 1) or ``"dynamic"`` (the single-track model of
    :mod:`vpbo.planner.dynamics`)."""
    regularization: Regularization = "step"
    """``"step"``: a small regularisation of the QP's step (added to its Hessian only, so the cost
    does not grow with the unwrapped arc length and heading over a race); ``"absolute"``: of the
    absolute states and inputs (planner version 0.1)."""

    def __post_init__(self) -> None:
        check_fields(self, error=ParamsError)


@dataclass(frozen=True, kw_only=True)
class CarLimits:
    """The car's geometry and limits as the plan sees them."""

    wheelbase: float = _VEHICLE.wheelbase
    """L [m]."""
    rear_to_cg: float = _VEHICLE.l_r
    """Distance from the rear axle to the CG [m]; the planner's position is the rear axle (eq. 2)
    while observations give the CG."""
    car_width: float = _VEHICLE.width
    """Car width [m]; half of it is taken off the room to each boundary."""
    car_length: float = _VEHICLE.length
    """Car length [m] of the footprint, a rectangle centred on the CG
    (:attr:`CostSettings.boundary_footprint`)."""
    v_max: float = 15.0
    """Upper bound of v and v_p and the normalisation of eq. (3) [m/s]."""
    steer_max: float = min(0.4, _VEHICLE.steer_max)
    """Bound of δ [rad]."""
    steer_rate_max: float = _VEHICLE.steer_rate_max
    """Bound of the steering change between stages divided by T_s [rad/s]; ``inf`` disables it."""
    accel_max: float = _VEHICLE.accel_max
    """Largest speed increase between stages divided by T_s [m/s^2] (the drive limit); ``inf`` disables."""
    brake_max: float = _VEHICLE.brake_max
    """Largest speed decrease between stages divided by T_s [m/s^2] (the brake limit); ``inf`` disables."""
    a_y_max: float = LATERAL_LIMIT * _VEHICLE.mu * G
    """Lateral-acceleration limit of the friction-aware rows [m/s^2] (``LATERAL_LIMIT`` μ g)."""
    a_x_max: float = LATERAL_LIMIT * _VEHICLE.mu * G
    """Longitudinal semi-axis of the friction ellipse [m/s^2]."""
    brake_curve: tuple[tuple[float, float], ...] = ()
    """``(speed [m/s], largest deceleration [m/s^2])`` points, speeds rising: each stage lowers the
    commanded speed by no more than the deceleration at its planned speed times T_s (a car with
    :attr:`~vpbo.vehicle.VehicleParams.stable_braking`, :func:`vpbo.planner.braking.brake_curve`);
    ``()``: ``brake_max`` at every speed."""
    grip: Literal["lateral", "ellipse"] = "lateral"
    """``"lateral"``: only the lateral limit; ``"ellipse"``: when friction aware, the planned
    longitudinal acceleration (the speed change between stages over T_s) and lateral acceleration
    stay inside each axle's friction ellipse with semi-axes ``a_x_max`` and ``a_y_max`` (soft,
    with the friction slack), its load shifted by the planned acceleration
    (:attr:`Prediction.load_transfer_front`/``_rear``), so braking into a corner leaves the
    unloaded rear axle less lateral grip."""

    field_rules: ClassVar[Mapping[str, Rule]] = {
        **dict.fromkeys(("wheelbase", "car_width", "car_length", "v_max", "steer_max", "a_y_max", "a_x_max"),
                        _POSITIVE),
        **dict.fromkeys(("steer_rate_max", "accel_max", "brake_max"), _POSITIVE_OR_INF),
    }
    """The rules of the fields that need more than a finite number or a choice."""

    def __post_init__(self) -> None:
        check_fields(self, error=ParamsError)
        curve = tuple((float(v), float(b)) for v, b in self.brake_curve)
        if curve and (any(b[0] <= a[0] for a, b in zip(curve, curve[1:]))
                      or not all(math.isfinite(v) and math.isfinite(b) and b > 0.0 for v, b in curve)):
            raise ParamsError("brake_curve must have rising speeds and finite, positive decelerations")
        object.__setattr__(self, "brake_curve", curve)


@dataclass(frozen=True, kw_only=True)
class Prediction:
    """How the plan predicts the car: the step, the pose prediction before planning, the model's numbers."""

    t_s: float = 0.1
    """Prediction step T_s [s]."""
    control_period: float = 0.05
    """Time between planner calls [s]; the warm start and the references are shifted by this much."""
    delay_compensation: float = 0.15
    """Time [s] over which the measured pose is predicted forward before planning (the kinematic
    model with the steering following its command with ``steer_time_constant``, or the dynamic
    model), so that the plan starts where the car will be when the command takes effect; 0 disables."""
    steer_time_constant: float = _VEHICLE.steer_time_constant
    """Steering-servo lag assumed by the kinematic pose prediction [s]."""
    slip_gain: float = _VEHICLE.rear_slip_gain()
    """Rear-axle slip gain k [rad/(m/s^2)] of the kinematic model: the rear axle moves at
    ``φ − k · v^2 tan δ / L`` instead of along its heading, the linear steady-state slip angle of
    the rear tyres (:meth:`vpbo.vehicle.VehicleParams.rear_slip_gain`); 0 gives eq. (1)."""
    load_transfer_front: float = _VEHICLE.h_cg / (G * _VEHICLE.l_f)
    """``h_cg / (g l_f)`` [s^2/m]: the fraction of the front axle's static load shifted per m/s^2
    of acceleration (0: no load transfer in the grip rows)."""
    load_transfer_rear: float = _VEHICLE.h_cg / (G * _VEHICLE.l_r)
    """``h_cg / (g l_r)`` [s^2/m], the same for the rear axle."""
    speed_from_measurement: bool = True
    """Start the plan from the measured speed (True) or from the last commanded speed (False) as
    the previous speed input."""
    vehicle_dynamics: tuple[float, ...] = ()
    """The vehicle's :data:`~vpbo.planner.dynamics.DYNAMIC_PARAMS` for the dynamic model (empty for
    the kinematic one)."""

    field_rules: ClassVar[Mapping[str, Rule]] = {"t_s": _POSITIVE, "control_period": _POSITIVE,
                                                 "delay_compensation": Range(0.0)}
    """The rules of the fields that need more than a finite number."""

    def __post_init__(self) -> None:
        check_fields(self, error=ParamsError)
        object.__setattr__(self, "vehicle_dynamics", tuple(float(v) for v in self.vehicle_dynamics))


@dataclass(frozen=True, kw_only=True)
class SteeringCorrection:
    """From the planned (kinematic) steering angle to the command sent to the car."""

    understeer_gradient: float = max(_VEHICLE.understeer_gradient(), 0.0)
    """Steady-state understeer gradient K [rad/(m/s^2)]: the planned steering δ is commanded as
    ``δ + K · v^2 tan(δ) / L`` so the car turns as the kinematic model plans (0 disables; the
    F1TENTH preset's value is 0.0049)."""
    understeer_curve: tuple[tuple[float, float], ...] = ()
    """The nonlinear form of that correction: ``(a_y [m/s^2], offset [rad])`` pairs with ``a_y``
    rising from 0, the steady-state steering beyond the kinematic angle at each lateral
    acceleration (:meth:`vpbo.vehicle.VehicleParams.understeer_curve`); linearly interpolated, odd
    in ``a_y``, held beyond the last entry. When given it replaces ``understeer_gradient``; empty:
    the linear correction."""
    command_change_penalty: bool = True
    """Penalise the change of the steering *command*: the steering-change term of every stage is
    multiplied by the squared gain of the correction at the stage's planned speed and steering, so
    that q_ddelta damps what the servo receives. Off: the change of the planned angle is penalised
    as in the paper."""
    load_aware_steering: bool = False
    """Scale the correction by the car's understeer gradient at the planned longitudinal
    acceleration (the axle loads shifted by the load transfer, each axle's cornering stiffness in
    proportion to its load) over its value at rest."""
    slip_gain_rear: float = _VEHICLE.rear_slip_gain()
    """The rear axle's share ``m l_f / (L C_r)`` [rad/(m/s^2)] of the understeer gradient, for that
    scaling (the front's is the gradient plus it)."""

    def __post_init__(self) -> None:
        check_fields(self, error=ParamsError)
        curve = tuple((float(a), float(o)) for a, o in self.understeer_curve)
        if curve and (curve[0][0] != 0.0 or any(b[0] <= a[0] for a, b in zip(curve, curve[1:]))
                      or not all(math.isfinite(o) for _, o in curve)):
            raise ParamsError("understeer_curve must start at a_y = 0 with a_y rising and finite offsets")
        object.__setattr__(self, "understeer_curve", curve)


@dataclass(frozen=True, kw_only=True)
class CostSettings:
    """The cost and corridor settings beyond θ: normalisations, the corridor, slack penalties."""

    v_delta_max: float = 10.0
    """Normalisation v_Δ,max of eq. (5) [m/s]."""
    vp_normalization: Literal["printed", "squared"] = "printed"
    """``"printed"``: f_VP = q_v / v_Δ,max · Σ(v − v_RVP)^2 as in eq. (5); ``"squared"``:
    q_v · Σ((v − v_RVP) / v_Δ,max)^2."""
    e_con_max: float = 0.5
    """Normalisation of the contouring error [m]."""
    e_lag_max: float = 0.5
    """Normalisation of the lag error [m]."""
    corridor_mode: Literal["scale", "shrink"] = "scale"
    """``"scale"``: the plan may use ξ times the room to each boundary; ``"shrink"``: the room less
    ξ times it, i.e. (1 − ξ) times the room."""
    penalize_first_change: bool = True
    """Penalise the first input change against the command just applied (otherwise only changes
    inside the horizon are penalised)."""
    slack_linear: float = 100.0
    """Linear penalty on the slack of the soft corridor and friction constraints."""
    slack_quadratic: float = 1000.0
    """Quadratic penalty on the slacks."""
    boundary_weight: float = 1.0e3
    """Exact-penalty weight [1/m] of the track-boundary slack: the contouring error stays within
    the room to each track boundary less half the car width and ``boundary_margin``, and a
    violation costs this much per metre and stage, far more than any progress it could buy; 0
    removes the boundary rows' effect."""
    boundary_margin: float = 0.05
    """Clearance [m] kept from the track boundary by those rows."""
    boundary_footprint: bool = False
    """Take the footprint's reach off the room to each boundary instead of half the car width: at
    a heading ``φ`` relative to the reference line (the previous plan's, stage by stage) the
    corner of the rectangle ``car_length`` × ``car_width`` centred on the CG, ``rear_to_cg``
    ahead of the planned rear axle, reaches ``max(u_front sin φ, u_rear sin φ) + car_width / 2
    cos φ`` to the left of the planned position and the mirror image to the right, where
    ``u_front, u_rear = rear_to_cg ± car_length / 2``."""
    reference_at_position: bool = False
    """Take each stage's reference point, RVP speed and corridor at the foot point of the previous
    plan's predicted *position* on the reference line; off: at the plan's progress variable ``s``,
    which lags behind the car when the lag weight is small."""

    field_rules: ClassVar[Mapping[str, Rule]] = dict.fromkeys(("v_delta_max", "e_con_max", "e_lag_max"), _POSITIVE)
    """The rules of the fields that need more than a finite number or a choice."""

    def __post_init__(self) -> None:
        check_fields(self, error=ParamsError)


@dataclass(frozen=True, kw_only=True)
class SolverScheme:
    """How each tick's OCP is solved."""

    scheme: Literal["rti", "sqp", "ipopt"] = "rti"
    """``"rti"``: one Gauss-Newton QP per tick (real-time iteration); ``"sqp"``: QPs until
    convergence; ``"ipopt"``: the NLP solved by IPOPT without code generation (reference, slow)."""
    sqp_max_iter: int = checked(30, Integer(1))
    """Iteration cap of the ``"sqp"`` scheme."""
    sqp_tol: float = checked(1e-6, _POSITIVE)
    """Step tolerance [-] of the ``"sqp"`` scheme."""
    qp_interface: QpInterface = "direct"
    """How ``"rti"`` and ``"sqp"`` reach HPIPM: ``"direct"``, the QP loop compiled into the planner
    library (falls back to ``"casadi"`` when the library has none); ``"casadi"``, CasADi's ``conic``
    interface (same QP and HPIPM settings, about twice the time per QP)."""

    def __post_init__(self) -> None:
        check_fields(self, error=ParamsError)


@dataclass(frozen=True, kw_only=True)
class FailurePolicy:
    """What the planner does when solves fail: it applies the shifted previous plan, then brakes."""

    max_failures: int = checked(5, Integer(1))
    """Consecutive failed solves after which the planner brakes."""
    brake_speed_factor: float = checked(0.5, Range(0.0, 1.0))
    """Fraction of the current speed commanded while braking [-]."""

    def __post_init__(self) -> None:
        check_fields(self, error=ParamsError)


SECTIONS: Mapping[str, type] = MappingProxyType({
    "shape": Shape, "car": CarLimits, "prediction": Prediction, "steering": SteeringCorrection,
    "cost": CostSettings, "solver": SolverScheme, "failure": FailurePolicy,
})
"""The sections of :class:`PlannerSpec`, by attribute name."""

_SECTION_OF: Mapping[str, str] = MappingProxyType(
    {f.name: name for name, cls in SECTIONS.items() for f in dataclasses.fields(cls)})


@dataclass(frozen=True, kw_only=True)
class PlannerSpec:
    """Everything that defines a planner apart from θ, in sections.

    Every field of a section can also be read from the spec itself (``spec.t_s`` is
    ``spec.prediction.t_s``) and replaced by name with :meth:`replace`. The defaults are the
    default car's kinematic planner of version 0.2 with the linear understeer correction;
    :meth:`for_vehicle` gives the planner that ``vpbo race`` uses.

    Examples
    --------
    >>> spec = PlannerSpec().replace(scheme="sqp", max_failures=3)
    >>> spec.solver.scheme, spec.failure.max_failures, spec.t_s
    ('sqp', 3, 0.1)
    """

    shape: Shape = field(default_factory=Shape)
    """What shapes the generated code."""
    car: CarLimits = field(default_factory=CarLimits)
    """The car's geometry and limits."""
    prediction: Prediction = field(default_factory=Prediction)
    """How the plan predicts the car."""
    steering: SteeringCorrection = field(default_factory=SteeringCorrection)
    """From the planned steering angle to the command."""
    cost: CostSettings = field(default_factory=CostSettings)
    """Normalisations, corridor and penalties beyond θ."""
    solver: SolverScheme = field(default_factory=SolverScheme)
    """How each tick's OCP is solved."""
    failure: FailurePolicy = field(default_factory=FailurePolicy)
    """What happens when solves fail."""

    def __post_init__(self) -> None:
        for name, cls in SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                raise ParamsError(f"{name} must be a {cls.__name__}, got {getattr(self, name)!r}")
        dyn = self.prediction.vehicle_dynamics
        if self.shape.model == "dynamic" and (len(dyn) != len(DYNAMIC_PARAMS) or not all(map(math.isfinite, dyn))):
            raise ParamsError(f"the dynamic model needs {len(DYNAMIC_PARAMS)} finite vehicle_dynamics values")

    def __getattr__(self, name: str) -> Any:
        # Only reached for names that are not attributes: a field of one of the sections.
        section = _SECTION_OF.get(name)
        if section is None or name.startswith("__"):
            raise AttributeError(f"PlannerSpec has no field {name!r}")
        return getattr(object.__getattribute__(self, section), name)

    @classmethod
    def for_vehicle(
        cls,
        vehicle: VehicleParams,
        formulation: Formulation = "vpmpcc",
        *,
        friction_aware: bool = True,
        lateral_limit: float = LATERAL_LIMIT,
        nonlinear_understeer: bool = True,
        latency: float = 0.0,
        additions: tuple[str, ...] | None = None,
        as_printed: bool = False,
    ) -> PlannerSpec:
        """The planner settings for ``vehicle``: the one place where vehicle numbers enter a spec.

        Parameters
        ----------
        vehicle
            The car: wheelbase, width, steering and drive limits, servo lag, grip and tyres.
        formulation
            ``"vpmpcc"`` or ``"mpcc"``.
        friction_aware
            Keep the soft lateral-acceleration limit ``lateral_limit · μ g``.
        lateral_limit
            That limit as a fraction of μ g [-].
        nonlinear_understeer
            Correct the steering command of the kinematic model with the car's steady-state
            steering curve (:meth:`~vpbo.vehicle.VehicleParams.understeer_curve`, at 90 % of its
            grip) instead of its linear understeer gradient alone.
        latency
            The plant's actuation delay [s] (command to effect, e.g.
            :attr:`vpbo.sim.SimConfig.latency`): with the ``plant_delay`` addition the pose is
            predicted over it as well as over the steering's response (the servo's lag and dead
            time ``steer_time_constant + steer_delay`` for the kinematic model, the dead time
            ``steer_delay`` for the dynamic one, which models the lag itself).
        additions
            The additions to use, a subset of :data:`ADDITIONS` (default: those of the default
            planner version, :data:`DEFAULT_ADDITIONS`; :func:`version_additions` gives those of
            another version).
        as_printed
            The paper's eq. (6) as printed: none of the additions (``additions`` is ignored), and
            neither chassis bounds (steering rate, drive and brake limits), pose prediction,
            steering correction, command-change penalty nor the measured speed as the previous
            input. The friction limit stays as ``friction_aware`` says
            (:data:`AS_PRINTED_SETUP` is what :class:`vpbo.race.SetupOptions` sets with it).
        """
        keep = DEFAULT_ADDITIONS if additions is None else tuple(additions)
        unknown = sorted(set(keep) - set(ADDITIONS))
        if unknown:
            raise ParamsError(f"unknown planner addition {unknown[0]!r} (choose from {', '.join(ADDITIONS)})")
        if latency < 0.0 or not math.isfinite(latency):
            raise ParamsError(f"latency must be finite and >= 0, got {latency}")
        if as_printed:
            keep = ()
        dynamic = "dynamics" in keep
        # The kinematic model corrects the planned steering for the car's understeer; the dynamic
        # model and the paper's formulation command it as planned.
        corrected = not (dynamic or as_printed)
        plant_delay = latency if "plant_delay" in keep else 0.0
        if as_printed:
            delay = 0.0
        elif dynamic:
            delay = vehicle.steer_delay + plant_delay
        else:
            delay = vehicle.steer_response_delay + plant_delay
        bounded = not as_printed  # the chassis bounds on the changes of steering and speed
        return cls(
            shape=Shape(
                formulation=formulation, friction_aware=friction_aware,
                model="dynamic" if dynamic else "kinematic",
                regularization="step" if "step_regularization" in keep else "absolute",
            ),
            car=CarLimits(
                wheelbase=vehicle.wheelbase, rear_to_cg=vehicle.l_r, car_width=vehicle.width,
                car_length=vehicle.length,
                brake_curve=brake_curve(vehicle, vehicle.v_max) if bounded else (),
                steer_max=min(0.4, vehicle.steer_max),
                steer_rate_max=vehicle.steer_rate_max if bounded else math.inf,
                accel_max=vehicle.accel_max if bounded else math.inf,
                brake_max=vehicle.brake_max if bounded else math.inf,
                a_y_max=lateral_limit * vehicle.mu * G, a_x_max=lateral_limit * vehicle.mu * G,
                grip="ellipse" if "grip" in keep else "lateral",
            ),
            prediction=Prediction(
                delay_compensation=delay, steer_time_constant=vehicle.steer_time_constant,
                slip_gain=vehicle.rear_slip_gain() if "slip" in keep and not dynamic else 0.0,
                load_transfer_front=vehicle.h_cg / (G * vehicle.l_f),
                load_transfer_rear=vehicle.h_cg / (G * vehicle.l_r),
                speed_from_measurement=corrected,
                vehicle_dynamics=dynamic_params(vehicle) if dynamic else (),
            ),
            steering=SteeringCorrection(
                understeer_gradient=max(vehicle.understeer_gradient(), 0.0) if corrected else 0.0,
                understeer_curve=vehicle.understeer_curve(fraction=0.9) if corrected and nonlinear_understeer else (),
                command_change_penalty=corrected,
                load_aware_steering="load_steering" in keep and not dynamic,
                slip_gain_rear=vehicle.rear_slip_gain(),
            ),
            cost=CostSettings(
                boundary_weight=CostSettings.boundary_weight if "boundary" in keep else 0.0,
                reference_at_position="reference_at_position" in keep,
                boundary_footprint="footprint" in keep,
            ),
        )

    def replace(self, **changes: Any) -> PlannerSpec:
        """A copy with sections (``car=CarLimits(...)``) or single fields of sections (``t_s=0.05``) replaced."""
        sections: dict[str, Any] = {}
        fields: dict[str, dict[str, Any]] = {}
        for name, value in changes.items():
            if name in SECTIONS:
                sections[name] = value
            elif name in _SECTION_OF:
                fields.setdefault(_SECTION_OF[name], {})[name] = value
            else:
                raise ParamsError(f"PlannerSpec has no field {name!r}")
        for section, values in fields.items():
            sections[section] = dataclasses.replace(sections.get(section, getattr(self, section)), **values)
        return dataclasses.replace(self, **sections)
