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
from vpbo.vehicle import G, VehicleParams

LATERAL_LIMIT: float = 0.85
"""Default lateral-acceleration limit of the friction-aware planner, as a fraction of μ g [-]."""

_VEHICLE = VehicleParams()  # the default car, whose numbers are PlannerSpec's defaults

QP_INTERFACES: tuple[str, ...] = ("direct", "casadi")
"""How the QP solver reaches HPIPM: the loop compiled into the planner library, or CasADi's ``conic`` interface."""



@dataclass(frozen=True)
class PlannerSpec:
    """Everything that defines a planner apart from θ.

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
    scheme: Literal["rti", "sqp", "ipopt"] = "rti"
    sqp_max_iter: int = 30
    sqp_tol: float = 1e-6
    qp_interface: Literal["direct", "casadi"] = "direct"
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
        as_printed
            Drop every addition to the paper's eq. (6) (chassis bounds, pose prediction,
            steering correction, command-change penalty, speed from the measurement).
        """
        spec = cls(
            formulation=formulation,
            friction_aware=friction_aware,
            a_y_max=lateral_limit * vehicle.mu * G,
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
        if as_printed:
            spec = spec.replace(steer_rate_max=math.inf, accel_max=math.inf, brake_max=math.inf,
                                delay_compensation=0.0, understeer_gradient=0.0, understeer_curve=(),
                                command_change_penalty=False, speed_from_measurement=False)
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
