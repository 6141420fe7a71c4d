"""Planner settings, described as data.

:class:`PlannerSpec` holds everything but θ (:mod:`vpbo.planner.theta`) that
defines a planner: the formulation, the options the paper leaves open, the solver scheme and the fixed constants of the
paper's parameter table. Only :attr:`PlannerSpec.formulation` and
:attr:`PlannerSpec.friction_aware` shape the generated code; the horizon
shapes the QP but needs no compilation; every weight is a runtime value.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

from vpbo.control import OCP_PLANNERS, Formulation
from vpbo.errors import ParamsError
from vpbo.planner.dynamics import DYNAMIC_PARAMS, dynamic_params
from vpbo.planner.ocp import MODELS
from vpbo.vehicle import G, VehicleParams

LATERAL_LIMIT: float = 0.85
"""Default lateral-acceleration limit of the friction-aware planner, as a fraction of μ g [-]."""

_VEHICLE = VehicleParams()  # the default car, whose numbers are PlannerSpec's defaults


ADDITIONS: tuple[str, ...] = (
    "slip", "boundary", "step_regularization", "plant_delay", "load_steering", "reference_at_position",
    "grip", "dynamics",
)
"""The planner's additions since the first release, each switchable (:meth:`PlannerSpec.for_vehicle`,
:attr:`vpbo.race.SetupOptions.additions`, ``vpbo race --with/--without``):

``slip``
    the rear axle's steady-state slip in the prediction model (:attr:`PlannerSpec.slip_gain`);
``boundary``
    the track boundary as an exact penalty (:attr:`PlannerSpec.boundary_weight`);
``step_regularization``
    the regularisation of the QP step instead of the absolute state (:attr:`PlannerSpec.regularization`);
``plant_delay``
    the pose predicted over the plant's latency plus the servo lag instead of a fixed 0.15 s;
``load_steering``
    the steering correction scaled by the understeer gradient under the planned acceleration
    (:attr:`PlannerSpec.load_aware_steering`);
``reference_at_position``
    references taken at the planned position (:attr:`PlannerSpec.reference_at_position`);
``grip``
    each axle's friction ellipse with load transfer (:attr:`PlannerSpec.grip`);
``dynamics``
    the dynamic single-track prediction model (:mod:`vpbo.planner.dynamics`,
    :attr:`PlannerSpec.model`): the car's lateral velocity, yaw rate, steering servo and
    speed servo predicted, the steering commanded as planned (no steady-state correction,
    no ``slip``), the pose predicted only over the dead time and latency.
"""

KINEMATIC_ADDITIONS: tuple[str, ...] = ADDITIONS[:4]
"""The default additions without ``dynamics``: the previous release's planner, on the kinematic model
(``vpbo race --without dynamics``)."""

DEFAULT_ADDITIONS: tuple[str, ...] = (*KINEMATIC_ADDITIONS, "dynamics")
"""The additions on by default: those that earn their place (docs/results.md, "The planner's
additions"). ``dynamics`` is what makes the planner hold generated circuits at 10-14 m/s (every
track of the suite, where the kinematic planner completes 4 of 11); ``boundary``,
``step_regularization`` and ``plant_delay`` keep the plan inside the track, its cost flat over a
race and its pose prediction matched to the car's latency. ``slip`` stays in the set so that
``without dynamics`` gives the kinematic planner of the previous release; the dynamic model has
its own slip and ignores it. The other three cost lap time or completed laps and are off unless
asked for."""

QP_INTERFACES: tuple[str, ...] = ("direct", "casadi")
"""How the QP solver reaches HPIPM: the loop compiled into the planner library, or CasADi's ``conic`` interface."""



@dataclass(frozen=True)
class PlannerSpec:
    """Everything that defines a planner apart from θ.

    The dataclass defaults are the default car's kinematic planner (the default additions but
    ``dynamics``, the linear understeer correction); :meth:`for_vehicle` gives the planner that
    ``vpbo race`` uses.

    Attributes
    ----------
    formulation
        ``"vpmpcc"`` (inputs v, δ, v_p; velocity prediction against the RVP)
        or ``"mpcc"`` (v_p tied to v, no velocity-prediction term).
    friction_aware
        Add the soft per-stage lateral-acceleration limit
        ``|v^2 tan δ / L| <= a_y_max``. On by default; off reproduces the
        paper's formulation exactly as printed.
    a_y_max
        Lateral-acceleration limit of that constraint [m/s^2] (≈ 0.9 μ g).
    t_s
        Prediction step T_s [s].
    control_period
        Time between planner calls [s]; the warm start and the references
        are shifted by this much.
    wheelbase
        L [m].
    rear_to_cg
        Distance from the rear axle to the CG [m]; the planner's position
        is the rear axle (eq. 2) while observations give the CG.
    car_width
        Car width [m]; half of it is taken off the room to each boundary.
    v_max
        Upper bound of v and v_p and the normalisation of eq. (3) [m/s].
    v_delta_max
        Normalisation v_Δ,max of eq. (5) [m/s].
    vp_normalization
        ``"printed"``: f_VP = q_v / v_Δ,max · Σ(v − v_RVP)^2 as in eq. (5);
        ``"squared"``: q_v · Σ((v − v_RVP) / v_Δ,max)^2.
    e_con_max, e_lag_max
        Normalisations of the contouring and lag errors [m].
    steer_max
        Bound of δ [rad].
    steer_rate_max
        Bound of the steering change between stages divided by T_s [rad/s];
        ``inf`` disables it.
    accel_max, brake_max
        Largest speed increase and decrease between stages divided by T_s
        [m/s^2] (the drive and brake limits of the car); ``inf`` disables.
    speed_from_measurement
        Start the plan from the measured speed (True) or from the last
        commanded speed (False) as the previous speed input.
    delay_compensation
        Time [s] over which the measured pose is predicted forward (eq. 1,
        the steering following its command with ``steer_time_constant``)
        before planning, so that the plan starts where the car will be when
        the command takes effect; 0 disables.
    steer_time_constant
        Steering-servo lag assumed by that prediction [s].
    understeer_gradient
        Steady-state understeer gradient K [rad/(m/s^2)] of the car: the
        planner's kinematic steering δ is commanded as
        ``δ + K · v^2 tan(δ) / L`` so the car turns as the kinematic model
        plans (0 disables; the F1TENTH preset's value is 0.0049).
    understeer_curve
        The nonlinear form of that correction: ``(a_y [m/s^2], offset [rad])``
        pairs with ``a_y`` rising from 0, the steady-state steering beyond the
        kinematic angle at each lateral acceleration (see
        :meth:`vpbo.vehicle.VehicleParams.understeer_curve`); linearly
        interpolated, odd in ``a_y``, held beyond the last entry. When given
        it replaces ``understeer_gradient``; empty: the linear correction.
    command_change_penalty
        Penalise the change of the steering *command* (the planned angle
        after the understeer correction): the steering-change term of every
        stage is multiplied by the squared gain of the correction at the
        stage's planned speed and steering, so that q_ddelta damps what the
        servo receives. Off: the change of the kinematic angle is penalised
        as in the paper.
    corridor_mode
        ``"scale"``: the plan may use ξ times the room to each boundary;
        ``"shrink"``: the room less ξ times it, i.e. (1 − ξ) times the room.
    penalize_first_change
        Penalise the first input change against the command just applied
        (otherwise only changes inside the horizon are penalised).
    slack_linear, slack_quadratic
        Penalties on the slack of the soft corridor and friction constraints.
    grip
        ``"ellipse"``: when friction aware, the planned longitudinal acceleration
        (the speed change between stages over T_s) and lateral acceleration
        ``v^2 tan δ / L`` stay inside the friction ellipse with semi-axes
        ``a_x_max`` and ``a_y_max`` (soft, with the friction slack);
        ``"lateral"``: only the lateral limit (the first release). The ellipse
        is that of each axle: its share of the longitudinal force and its
        lateral force inside its friction circle, its load shifted by the
        planned acceleration (``load_transfer_front``/``_rear``), so braking
        into a corner leaves the unloaded rear axle less lateral grip.
    a_x_max
        Longitudinal semi-axis of that ellipse [m/s^2] (≈ 0.85 μ g).
    slip_gain
        Rear-axle slip gain k [rad/(m/s^2)] of the prediction model: the rear
        axle moves at ``φ − k · v^2 tan δ / L`` instead of along its heading,
        the linear steady-state slip angle of the rear tyres
        (:meth:`vpbo.vehicle.VehicleParams.rear_slip_gain`); 0 gives eq. (1).
    boundary_weight
        Exact-penalty weight [1/m] of the track-boundary slack: the contouring
        error stays within the room to each track boundary less half the car
        width and ``boundary_margin``, and a violation costs this much per
        metre and stage, far more than any progress it could buy; 0 removes
        the boundary rows' effect (the first release).
    boundary_margin
        Clearance [m] kept from the track boundary by those rows.
    regularization
        ``"step"``: a small regularisation of the QP's step (added to its
        Hessian only, so the cost does not grow with the unwrapped arc length
        and heading over a race); ``"absolute"``: of the absolute states and
        inputs, as in the first release.
    load_transfer_front, load_transfer_rear
        ``h_cg / (g l_f)`` and ``h_cg / (g l_r)`` [s^2/m]: the fraction of
        each axle's static load shifted per m/s^2 of acceleration (0: no
        load transfer in the grip rows).
    load_aware_steering
        Scale the understeer correction of the steering command by the car's
        understeer gradient at the planned longitudinal acceleration (the axle
        loads shifted by ``load_transfer_front``/``_rear``, each axle's
        cornering stiffness in proportion to its load) over its value at rest.
    slip_gain_rear
        The rear axle's share ``m l_f / (L C_r)`` [rad/(m/s^2)] of the
        understeer gradient, for that scaling (the front's is the gradient plus it).
    reference_at_position
        Take each stage's reference point, RVP speed and corridor at the foot
        point of the previous plan's predicted *position* on the reference line;
        off: at the plan's progress variable ``s``, which lags behind the car
        when the lag weight is small and then shows the RVP of the road
        already behind it (the first release).
    scheme
        ``"rti"``: one Gauss-Newton QP per tick (real-time iteration);
        ``"sqp"``: QPs until convergence; ``"ipopt"``: the NLP solved by
        IPOPT without code generation (reference, slow).
    sqp_max_iter, sqp_tol
        Iteration cap and step tolerance [-] of the ``"sqp"`` scheme.
    qp_interface
        How the ``"rti"`` and ``"sqp"`` schemes reach HPIPM: ``"direct"``,
        the QP loop compiled into the planner library (falls back to
        ``"casadi"`` when the library has none); ``"casadi"``, CasADi's
        ``conic`` interface (same QP and HPIPM settings, about twice the
        time per QP).
    model
        The prediction model: ``"kinematic"`` (eq. 1) or ``"dynamic"`` (the single-track
        model of :mod:`vpbo.planner.dynamics`, which shapes the generated code).
    vehicle_dynamics
        The vehicle's :data:`~vpbo.planner.dynamics.DYNAMIC_PARAMS` for the dynamic model
        (empty for the kinematic one).
    max_failures
        Consecutive failed solves after which the planner brakes.
    brake_speed_factor
        Fraction of the current speed commanded while braking [-].
    """

    formulation: Formulation = "vpmpcc"
    friction_aware: bool = True
    a_y_max: float = LATERAL_LIMIT * _VEHICLE.mu * G
    t_s: float = 0.1
    control_period: float = 0.05
    wheelbase: float = _VEHICLE.wheelbase
    rear_to_cg: float = _VEHICLE.l_r
    car_width: float = _VEHICLE.width
    v_max: float = 15.0
    v_delta_max: float = 10.0
    vp_normalization: Literal["printed", "squared"] = "printed"
    e_con_max: float = 0.5
    e_lag_max: float = 0.5
    steer_max: float = min(0.4, _VEHICLE.steer_max)
    steer_rate_max: float = _VEHICLE.steer_rate_max
    accel_max: float = _VEHICLE.accel_max
    brake_max: float = _VEHICLE.brake_max
    speed_from_measurement: bool = True
    delay_compensation: float = 0.15
    understeer_gradient: float = max(_VEHICLE.understeer_gradient(), 0.0)
    understeer_curve: tuple[tuple[float, float], ...] = ()
    command_change_penalty: bool = True
    steer_time_constant: float = _VEHICLE.steer_time_constant
    corridor_mode: Literal["scale", "shrink"] = "scale"
    penalize_first_change: bool = True
    slack_linear: float = 100.0
    slack_quadratic: float = 1000.0
    grip: Literal["lateral", "ellipse"] = "lateral"
    a_x_max: float = LATERAL_LIMIT * _VEHICLE.mu * G
    slip_gain: float = _VEHICLE.rear_slip_gain()
    boundary_weight: float = 1.0e3
    boundary_margin: float = 0.05
    regularization: Literal["step", "absolute"] = "step"
    reference_at_position: bool = False
    load_transfer_front: float = _VEHICLE.h_cg / (G * _VEHICLE.l_f)
    load_transfer_rear: float = _VEHICLE.h_cg / (G * _VEHICLE.l_r)
    load_aware_steering: bool = False
    slip_gain_rear: float = _VEHICLE.rear_slip_gain()
    scheme: Literal["rti", "sqp", "ipopt"] = "rti"
    sqp_max_iter: int = 30
    sqp_tol: float = 1e-6
    qp_interface: Literal["direct", "casadi"] = "direct"
    model: Literal["kinematic", "dynamic"] = "kinematic"
    vehicle_dynamics: tuple[float, ...] = ()
    max_failures: int = 5
    brake_speed_factor: float = 0.5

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
            Correct the steering command with the car's steady-state steering curve
            (:meth:`~vpbo.vehicle.VehicleParams.understeer_curve`, at 90 % of its grip)
            instead of its linear understeer gradient alone.
        latency
            The plant's actuation delay [s] (command to effect, e.g.
            :attr:`vpbo.sim.SimConfig.latency`): with the ``plant_delay`` addition the
            pose is predicted over it plus the steering servo's lag and the steering's
            dead time (``steer_time_constant + steer_delay``), without it over the
            latter alone.
        additions
            The planner's additions of this release to keep, a subset of
            :data:`ADDITIONS` (default: :data:`DEFAULT_ADDITIONS`); ``()`` gives the
            first release's friction-aware planner.
        as_printed
            Drop every addition to the paper's eq. (6) (chassis bounds, pose prediction,
            steering correction, command-change penalty, speed from the measurement).
        """
        keep = DEFAULT_ADDITIONS if additions is None else tuple(additions)
        unknown = sorted(set(keep) - set(ADDITIONS))
        if unknown:
            raise ParamsError(f"unknown planner addition {unknown[0]!r} (choose from {', '.join(ADDITIONS)})")
        if latency < 0.0 or not math.isfinite(latency):
            raise ParamsError(f"latency must be finite and >= 0, got {latency}")
        spec = cls(
            formulation=formulation,
            friction_aware=friction_aware,
            a_y_max=lateral_limit * vehicle.mu * G,
            a_x_max=lateral_limit * vehicle.mu * G,
            grip="ellipse" if "grip" in keep else "lateral",
            slip_gain=vehicle.rear_slip_gain() if "slip" in keep else 0.0,
            boundary_weight=cls.boundary_weight if "boundary" in keep else 0.0,
            regularization="step" if "step_regularization" in keep else "absolute",
            reference_at_position="reference_at_position" in keep,
            load_transfer_front=vehicle.h_cg / (G * vehicle.l_f),
            load_transfer_rear=vehicle.h_cg / (G * vehicle.l_r),
            load_aware_steering="load_steering" in keep,
            slip_gain_rear=vehicle.rear_slip_gain(),
            delay_compensation=vehicle.steer_response_delay + (latency if "plant_delay" in keep else 0.0),
            wheelbase=vehicle.wheelbase,
            rear_to_cg=vehicle.l_r,
            car_width=vehicle.width,
            steer_max=min(0.4, vehicle.steer_max),
            steer_rate_max=vehicle.steer_rate_max,
            steer_time_constant=vehicle.steer_time_constant,
            brake_max=vehicle.brake_max,
            accel_max=vehicle.accel_max,
            understeer_gradient=max(vehicle.understeer_gradient(), 0.0),
            understeer_curve=vehicle.understeer_curve(fraction=0.9) if nonlinear_understeer else (),
        )
        if "dynamics" in keep:
            spec = spec.replace(
                model="dynamic", vehicle_dynamics=dynamic_params(vehicle), slip_gain=0.0,
                understeer_gradient=0.0, understeer_curve=(), command_change_penalty=False,
                load_aware_steering=False, speed_from_measurement=False,
                delay_compensation=vehicle.steer_delay + (latency if "plant_delay" in keep else 0.0),
            )
        if as_printed:
            spec = spec.replace(model="kinematic", vehicle_dynamics=(),
                                steer_rate_max=math.inf, accel_max=math.inf, brake_max=math.inf,
                                delay_compensation=0.0, understeer_gradient=0.0, understeer_curve=(),
                                command_change_penalty=False, speed_from_measurement=False,
                                grip="lateral", slip_gain=0.0, boundary_weight=0.0,
                                regularization="absolute", reference_at_position=False,
                                load_aware_steering=False)
        return spec

    def __post_init__(self) -> None:
        if self.formulation not in OCP_PLANNERS:
            raise ParamsError(f"formulation must be one of {', '.join(OCP_PLANNERS)}, got {self.formulation!r}")
        if self.corridor_mode not in ("scale", "shrink"):
            raise ParamsError(f"corridor_mode must be 'scale' or 'shrink', got {self.corridor_mode!r}")
        if self.vp_normalization not in ("printed", "squared"):
            raise ParamsError(f"vp_normalization must be 'printed' or 'squared', got {self.vp_normalization!r}")
        if self.scheme not in ("rti", "sqp", "ipopt"):
            raise ParamsError(f"scheme must be 'rti', 'sqp' or 'ipopt', got {self.scheme!r}")
        if self.model not in MODELS:
            raise ParamsError(f"model must be one of {', '.join(MODELS)}, got {self.model!r}")
        dyn = tuple(float(v) for v in self.vehicle_dynamics)
        if self.model == "dynamic" and (len(dyn) != len(DYNAMIC_PARAMS) or not all(map(math.isfinite, dyn))):
            raise ParamsError(f"the dynamic model needs {len(DYNAMIC_PARAMS)} finite vehicle_dynamics values")
        object.__setattr__(self, "vehicle_dynamics", dyn)
        if self.qp_interface not in QP_INTERFACES:
            raise ParamsError(f"qp_interface must be 'direct' or 'casadi', got {self.qp_interface!r}")
        for name in ("a_y_max", "t_s", "control_period", "wheelbase", "car_width", "v_max",
                     "v_delta_max", "e_con_max", "e_lag_max", "steer_max", "steer_rate_max",
                     "accel_max", "brake_max"):
            value = getattr(self, name)
            if not value > 0.0:
                raise ParamsError(f"{name} must be positive, got {value}")

        curve = tuple((float(a), float(o)) for a, o in self.understeer_curve)
        if curve and (curve[0][0] != 0.0 or any(b[0] <= a[0] for a, b in zip(curve, curve[1:]))
                      or not all(math.isfinite(o) for _, o in curve)):
            raise ParamsError("understeer_curve must start at a_y = 0 with a_y rising and finite offsets")
        object.__setattr__(self, "understeer_curve", curve)

    def replace(self, **changes: object) -> PlannerSpec:
        """Return a copy with fields replaced."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]
