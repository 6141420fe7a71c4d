"""Vehicle parameters: the F1TENTH presets, the vehicle YAML, tyre curves and understeer.

:class:`VehicleParams` holds everything the planner, the reference-line
velocity profile and the dynamic simulator need to know about the car. The
default values are the F1TENTH preset: a consistent blend of published
identifications of 1:10 F1TENTH cars (mass, axle split, yaw inertia,
Magic-Formula tyre coefficients, actuator limits).
"""

from __future__ import annotations

import math
import os
import typing
from dataclasses import dataclass, replace
from typing import Any, Literal, cast

import numpy as np

from vpbo._config import Range, check_fields, checked, from_mapping, read_yaml
from vpbo.errors import ConfigError, show

G = 9.81
"""Gravitational acceleration [m/s^2]."""

TyreModel = Literal["pacejka", "linear"]
SteerServo = Literal["lag", "bang_bang"]

TYRE_MODELS: tuple[str, ...] = typing.get_args(TyreModel)
"""Values of :attr:`VehicleParams.tyre_model`."""


def _mf_peak_slip(b: float, c: float, e: float) -> float:
    """Slip angle [rad] at the peak of ``sin(c atan(b a - e (b a - atan(b a))))`` (c > 1), else 1.5."""
    if c <= 1.0:
        return 1.5
    target = math.tan(0.5 * math.pi / c)
    lo, hi = 0.0, 1.0
    while hi * b - e * (hi * b - math.atan(hi * b)) < target and hi < 1e3:
        hi *= 2.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        z = b * mid
        if z - e * (z - math.atan(z)) < target:
            lo = mid
        else:
            hi = mid
    return min(0.5 * (lo + hi), 1.5)


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of a 1:10 scale F1TENTH car.

    All values are SI: metres, kilograms, seconds, radians. Each has a
    range, given in brackets below, wide enough for any road car and far
    outside a 1:10 one; a value outside it, or not finite, is a
    :class:`~vpbo.errors.ConfigError` naming the parameter and the range.

    Attributes
    ----------
    mass
        Vehicle mass [kg], (0, 5000].
    l_f, l_r
        Distance from the centre of gravity to the front / rear axle [m],
        (0, 5] each. The wheelbase is ``l_f + l_r`` [m].
    inertia_z
        Yaw moment of inertia about the CG [kg m^2], (0, 20000].
    h_cg
        Height of the centre of gravity above ground [m], [0, 2] (static load
        transfer under longitudinal acceleration); no axle may lift at the
        drive or brake limit.
    length, width
        Footprint of the car body [m], (0, 10] and (0, 5], a rectangle centred
        on the CG, used by the track-limit check.
    mu
        Tyre-road friction coefficient [-], (0, 3]; scales the Magic-Formula peak.
    b_f, c_f, e_f
        Front-axle Magic-Formula stiffness [1/rad], (0, 100], shape [-],
        (0, 3], and curvature [-], [-10, 1], factors.
    b_r, c_r, e_r
        Rear-axle Magic-Formula stiffness [1/rad], (0, 100], shape [-],
        (0, 3], and curvature [-], [-10, 1], factors.
    d_f, d_r
        Front / rear Magic-Formula peak factors relative to ``mu`` [-], (0, 3]: the
        peak lateral force of an axle is ``mu * d * F_z``, its cornering
        stiffness ``b * c * mu * d * F_z`` [N/rad].
    steer_max
        Steering-angle limit, symmetric [rad], (0, pi/2).
    steer_rate_max
        Steering-rate limit of the servo [rad/s], (0, 100].
    steer_time_constant
        First-order lag of the steering servo [s], [0, 10].
    accel_max
        Drive acceleration limit at standstill [m/s^2], (0, 100].
    accel_zero_speed
        Speed at which the drive acceleration limit falls to zero [m/s],
        (0, 300]; the limit falls linearly in between,
        ``accel_max * (1 - v / accel_zero_speed)``.
    brake_max
        Braking deceleration limit, positive [m/s^2], (0, 100].
    drag
        Aerodynamic drag coefficient, force = drag * v^2 [kg/m], [0, 10].
    v_max
        Top speed the car may be commanded [m/s], (0, 150].
    speed_time_constant
        Time constant of the speed servo that turns a commanded speed into a
        longitudinal acceleration request [s], (0, 10].
    brake_time_constant
        Time constant of the speed servo when it brakes [s], [0, 10]; 0: the
        same as ``speed_time_constant``.
    accel_switch_speed
        [0, 300] [m/s]. 0 (default): the drive limit falls linearly to zero at
        ``accel_zero_speed``. Positive: the F1TENTH gym's (CommonRoad's)
        limit, ``accel_max * min(1, accel_switch_speed / v)``, and
        ``accel_zero_speed`` is unused.
    tyre_model
        ``"pacejka"``: the Magic Formula of ``b``, ``c``, ``e``, ``d`` (with
        the friction ellipse). ``"linear"``: the F1TENTH gym's linear tyres,
        side force ``mu * c_s * F_z * alpha`` per axle without saturation or
        ellipse; the ``b``, ``c``, ``e``, ``d`` factors are then unused.
    c_sf, c_sr
        Front / rear cornering stiffness per unit load of the linear tyres
        [1/rad], (0, 100] (the gym's ``C_Sf``, ``C_Sr``): the axle's cornering stiffness
        is ``mu * c_s * F_z`` [N/rad].
    steer_servo
        ``"lag"``: the steering follows its command with
        ``steer_time_constant`` under the rate limit. ``"bang_bang"``: the
        F1TENTH gym's servo, full rate towards the command over each
        simulator sub-step (:attr:`vpbo.sim.SimConfig.dt`, 0.01 s like the
        gym's step) unless within 1e-4 rad of it, so the angle dithers by
        ``steer_rate_max * dt`` around the command.
    steer_delay
        Dead time of the steering command alone [s], [0, 5], on top of the plant's
        latency (the gym's two-step steering buffer: 0.02 s).
    stable_braking
        Whether the reference velocity profile brakes no harder than keeps the
        car's linear single-track model stable at its speed
        (:meth:`brake_limit`): braking moves load from the rear axle to the
        front, and a car whose rear cornering stiffness then falls below the
        front's oversteers and spins above a critical speed. On for the gym's
        car, whose linear tyres barely understeer at rest; off keeps
        ``brake_max`` at every speed.
    """

    mass: float = checked(3.7, Range(0.0, 5000.0, closed="right"))
    l_f: float = checked(0.16, Range(0.0, 5.0, closed="right"))
    l_r: float = checked(0.16, Range(0.0, 5.0, closed="right"))
    inertia_z: float = checked(0.055, Range(0.0, 20000.0, closed="right"))
    h_cg: float = checked(0.074, Range(0.0, 2.0))
    length: float = checked(0.58, Range(0.0, 10.0, closed="right"))
    width: float = checked(0.31, Range(0.0, 5.0, closed="right"))
    mu: float = checked(0.9, Range(0.0, 3.0, closed="right"))
    b_f: float = checked(5.5, Range(0.0, 100.0, closed="right"))
    c_f: float = checked(1.5, Range(0.0, 3.0, closed="right"))
    e_f: float = checked(0.5, Range(-10.0, 1.0))
    b_r: float = checked(8.0, Range(0.0, 100.0, closed="right"))
    c_r: float = checked(1.6, Range(0.0, 3.0, closed="right"))
    e_r: float = checked(0.4, Range(-10.0, 1.0))
    d_f: float = checked(1.0, Range(0.0, 3.0, closed="right"))
    d_r: float = checked(1.0, Range(0.0, 3.0, closed="right"))
    steer_max: float = checked(0.4189, Range(0.0, 0.5 * math.pi, closed="neither"))
    steer_rate_max: float = checked(3.2, Range(0.0, 100.0, closed="right"))
    steer_time_constant: float = checked(0.15, Range(0.0, 10.0))
    accel_max: float = checked(9.0, Range(0.0, 100.0, closed="right"))
    accel_zero_speed: float = checked(17.6, Range(0.0, 300.0, closed="right"))
    brake_max: float = checked(8.0, Range(0.0, 100.0, closed="right"))
    drag: float = checked(0.0136, Range(0.0, 10.0))
    v_max: float = checked(15.0, Range(0.0, 150.0, closed="right"))
    speed_time_constant: float = checked(0.1, Range(0.0, 10.0, closed="right"))
    brake_time_constant: float = checked(0.0, Range(0.0, 10.0))
    accel_switch_speed: float = checked(0.0, Range(0.0, 300.0))
    tyre_model: TyreModel = "pacejka"
    c_sf: float = checked(4.718, Range(0.0, 100.0, closed="right"))
    c_sr: float = checked(5.4562, Range(0.0, 100.0, closed="right"))
    steer_servo: SteerServo = "lag"
    steer_delay: float = checked(0.0, Range(0.0, 5.0))
    stable_braking: bool = False

    def __post_init__(self) -> None:
        check_fields(self, what="vehicle parameter")
        grip = self.mu * G * (max(self.d_f, self.d_r) if self.tyre_model == "pacejka" else 1.0)
        if (
            self.h_cg * min(self.accel_max, grip) >= self.l_r * G
            or self.h_cg * min(self.brake_max, grip) >= self.l_f * G
        ):
            raise ConfigError(
                "vehicle parameter h_cg: too high, an axle would lift at the drive or brake "
                f"limit (h_cg = {self.h_cg} m)"
            )

    @property
    def wheelbase(self) -> float:
        """Wheelbase ``l_f + l_r`` [m]."""
        return self.l_f + self.l_r

    @property
    def steer_response_delay(self) -> float:
        """How long the steering takes to answer a command: the servo lag plus the dead time,
        ``steer_time_constant + steer_delay`` [s]."""
        return self.steer_time_constant + self.steer_delay

    @property
    def linear_tyres(self) -> bool:
        """Whether the tyres are the gym's linear ones (``tyre_model == "linear"``)."""
        return self.tyre_model == "linear"

    @property
    def grip_factors(self) -> tuple[float, float]:
        """Front and rear peak factors ``d_f``, ``d_r`` of the Magic Formula; ``(1, 1)`` for linear tyres [-]."""
        return (1.0, 1.0) if self.linear_tyres else (self.d_f, self.d_r)

    @property
    def a_lat_max(self) -> float:
        """Peak steady-state lateral acceleration, ``mu * min(d_f, d_r) * g`` [m/s^2].

        Linear tyres never saturate; their nominal limit is the friction
        circle ``mu * g``, which the reference line and the planner respect.
        """
        return self.mu * min(self.grip_factors) * G

    @property
    def brake_tau(self) -> float:
        """Time constant of the speed servo when braking [s]."""
        return self.brake_time_constant if self.brake_time_constant > 0.0 else self.speed_time_constant

    def axle_loads(self) -> tuple[float, float]:
        """Static normal loads on the front and rear axle [N]."""
        w = self.mass * G / self.wheelbase
        return w * self.l_r, w * self.l_f

    def cornering_stiffness(self) -> tuple[float, float]:
        """Front and rear axle cornering stiffness at the static loads [N/rad].

        ``C = b * c * mu * d * F_z``, the slope of the Magic Formula at zero
        slip; ``C = mu * c_s * F_z`` for linear tyres.
        """
        fz_f, fz_r = self.axle_loads()
        if self.linear_tyres:
            return self.mu * self.c_sf * fz_f, self.mu * self.c_sr * fz_r
        return (
            self.b_f * self.c_f * self.mu * self.d_f * fz_f,
            self.b_r * self.c_r * self.mu * self.d_r * fz_r,
        )

    def brake_limit(self, v: float) -> float:
        """The deceleration the velocity profile may plan at speed ``v`` [m/s], in m/s^2.

        ``brake_max``, and with :attr:`stable_braking` no more than the largest
        deceleration ``b`` at which the linear single-track model stays
        stable at ``v``: with the axles' cornering stiffness per unit load
        ``k_f``, ``k_r`` (:meth:`cornering_stiffness` over the static loads),
        ``A = g l_r + b h`` and ``B = g l_f - b h`` (the loads per unit mass
        times the wheelbase ``l``), the determinant of the lateral dynamics is
        positive while ``k_f k_r l A B / v^2 > k_f l_f A - k_r l_r B``, a
        concave quadratic in ``b`` whose larger root is the limit. Where the
        car is unstable even without braking the criterion cannot help and
        the limit is ``brake_max``.
        """
        if not self.stable_braking or v <= 0.0:
            return self.brake_max
        c_f, c_r = self.cornering_stiffness()
        fz_f, fz_r = self.axle_loads()
        k_f, k_r = c_f / fz_f, c_r / fz_r
        l, h, v2 = self.wheelbase, self.h_cg, v * v
        a0, b0 = G * self.l_r, G * self.l_f
        c2 = -k_f * k_r * l * h * h / v2
        c1 = k_f * k_r * l * h * (b0 - a0) / v2 - k_f * self.l_f * h - k_r * self.l_r * h
        c0 = k_f * k_r * l * a0 * b0 / v2 - k_f * self.l_f * a0 + k_r * self.l_r * b0
        if c0 <= 0.0 or c2 >= 0.0:
            return self.brake_max
        root = (-c1 - math.sqrt(c1 * c1 - 4.0 * c2 * c0)) / (2.0 * c2)
        return min(self.brake_max, max(root, 0.0))

    def braking_destabilizes(self) -> bool:
        """Whether braking at ``brake_max`` makes the linear single-track model unstable below ``v_max``
        (:meth:`brake_limit` with :attr:`stable_braking` on falls below ``brake_max`` there)."""
        return replace(self, stable_braking=True).brake_limit(self.v_max) < self.brake_max

    def understeer_gradient(self) -> float:
        """Linear understeer gradient ``K = m / L (l_r / C_f - l_f / C_r)`` [rad s^2/m].

        Positive means understeer: the steering needed on a circle of radius
        ``R`` grows as ``L / R + K a_y``.
        """
        c_f, c_r = self.cornering_stiffness()
        return self.mass / self.wheelbase * (self.l_r / c_f - self.l_f / c_r)

    def rear_slip_gain(self) -> float:
        """Linear steady-state rear slip angle per lateral acceleration ``k = m l_f / (L C_r)`` [rad s^2/m].

        In steady cornering the rear axle carries ``m a_y l_f / L`` of the side
        force, so its slip angle is ``k a_y``: the rear axle moves at that angle
        outward of its heading, which a kinematic model ignores.
        """
        _, c_r = self.cornering_stiffness()
        return self.mass * self.l_f / (self.wheelbase * c_r)

    def steady_state_steer_offset(self, a_y: np.ndarray | float) -> np.ndarray:
        """Steering beyond the kinematic angle that steady cornering needs [rad].

        On a circle at lateral acceleration ``a_y`` each axle carries the
        share of ``m a_y`` its static load carries, so both run at the same
        fraction ``y = |a_y| / (mu d g)`` of their peak force (``d = d_f``,
        ``d_r``); the slip angles ``alpha_f``, ``alpha_r`` that give it are
        the Magic Formula inverted below its peak, and the steering is
        ``L kappa + alpha_f - alpha_r`` (small angles, no drive force).

        Parameters
        ----------
        a_y
            Lateral acceleration [m/s^2], scalar or array of any shape;
            the sign carries over to the result.

        Returns
        -------
        numpy.ndarray
            Same shape: ``sign(a_y) (alpha_f - alpha_r)`` [rad]. Near zero it
            equals ``understeer_gradient() * a_y``. Beyond 99 % of either
            axle's peak force the value at 99 % is returned. Linear tyres
            give ``understeer_gradient() * a_y`` at every ``a_y``.
        """
        a = np.asarray(a_y, dtype=float)
        if self.linear_tyres:
            # Each axle's slip angle is its share of m a_y over mu c_s F_z: a_y / (mu c_s g).
            return cast("np.ndarray", a / (self.mu * G) * (1.0 / self.c_sf - 1.0 / self.c_sr))
        alphas = []
        for b, c, e, d in ((self.b_f, self.c_f, self.e_f, self.d_f), (self.b_r, self.c_r, self.e_r, self.d_r)):
            y = np.minimum(np.abs(a) / (self.mu * d * G), 0.99)
            # The Magic Formula rises from 0 to its peak at c atan(.) = pi / 2.
            lo = np.zeros_like(y)
            hi = np.full_like(y, _mf_peak_slip(b, c, e))
            for _ in range(50):
                mid = 0.5 * (lo + hi)
                z = b * mid
                above = np.sin(c * np.arctan(z - e * (z - np.arctan(z)))) > y
                hi = np.where(above, mid, hi)
                lo = np.where(above, lo, mid)
            alphas.append(0.5 * (lo + hi))
        return cast("np.ndarray", np.sign(a) * (alphas[0] - alphas[1]))

    def understeer_curve(self, points: int = 48, fraction: float = 0.97) -> tuple[tuple[float, float], ...]:
        """Tabulated :meth:`steady_state_steer_offset` for a planner's steering map.

        Parameters
        ----------
        points
            Number of table entries [-].
        fraction
            Largest tabulated ``a_y`` as a fraction of :attr:`a_lat_max` [-].

        Returns
        -------
        tuple of (a_y [m/s^2], offset [rad]) pairs
            ``points`` pairs, ``a_y`` from 0 rising evenly.
        """
        a = np.linspace(0.0, fraction * self.a_lat_max, points)
        return tuple((float(x), float(o)) for x, o in zip(a, self.steady_state_steer_offset(a)))

    def drive_accel_limit(self, v: np.ndarray | float) -> np.ndarray | float:
        """Speed-dependent drive acceleration limit [m/s^2].

        Parameters
        ----------
        v
            Speed [m/s], scalar or array of any shape.

        Returns
        -------
        Same shape as ``v``: ``accel_max * max(1 - v / accel_zero_speed, 0)``,
        or ``accel_max * min(1, accel_switch_speed / v)`` when
        ``accel_switch_speed`` is positive.
        """
        if self.accel_switch_speed > 0.0:
            speed = np.maximum(np.asarray(v, dtype=float), self.accel_switch_speed)
            return cast("np.ndarray | float", self.accel_max * self.accel_switch_speed / speed)
        return cast("np.ndarray | float", self.accel_max * np.maximum(1.0 - np.asarray(v) / self.accel_zero_speed, 0.0))

    def with_overrides(self, **values: Any) -> VehicleParams:
        """Return a copy with the given fields replaced."""
        return replace(self, **values)

    @classmethod
    def f1tenth(cls) -> VehicleParams:
        """The default F1TENTH preset."""
        return cls()

    @classmethod
    def f1tenth_gym(cls) -> VehicleParams:
        """The F1TENTH gym's default car (f1tenth_gym v1.0.0, ``F110Env.default_config``).

        Its numbers: m 3.74 kg, l_f 0.15875 m, l_r 0.17145 m, I_z 0.04712
        kg m^2, h_cg 0.074 m, mu 1.0489, linear tyres of C_Sf 4.718 / C_Sr
        5.4562 per unit load [1/rad], steering +-0.4189 rad at 3.2 rad/s
        (its bang-bang servo behind a two-step, 0.02 s, steering buffer;
        no first-order lag), a_max 9.51 m/s^2 (drive and
        brake) above v_switch 7.319 m/s falling as 1/v, v_max 20 m/s, the
        gym's speed controller (gain 10 a_max / v_max accelerating, 10 a_max
        / 5 braking, hence 0.210 s and 0.0526 s), no drag, body 0.58 x 0.31 m.
        Its braking oversteers above 1.6 m/s^2, so the velocity profile brakes
        stably (:attr:`stable_braking`).
        """
        return cls(
            mass=3.74, l_f=0.15875, l_r=0.17145, inertia_z=0.04712, h_cg=0.074,
            length=0.58, width=0.31, mu=1.0489, steer_max=0.4189, steer_rate_max=3.2,
            steer_time_constant=0.0, accel_max=9.51, accel_switch_speed=7.319,
            brake_max=9.51, drag=0.0, v_max=20.0,
            speed_time_constant=20.0 / (10.0 * 9.51), brake_time_constant=5.0 / (10.0 * 9.51),
            tyre_model="linear", c_sf=4.718, c_sr=5.4562, steer_servo="bang_bang", steer_delay=0.02,
            stable_braking=True,
        )

    @staticmethod
    def preset_names() -> tuple[str, ...]:
        """Names accepted by :meth:`preset`."""
        return PRESET_NAMES

    @classmethod
    def preset(cls, name: str) -> VehicleParams:
        """A named parameter preset.

        Parameters
        ----------
        name
            One of :meth:`preset_names` (``"f1tenth"``, ``"f1tenth_gym"``).

        Raises
        ------
        ConfigError
            For an unknown name.
        """
        if name == "f1tenth":
            return cls.f1tenth()
        if name == "f1tenth_gym":
            return cls.f1tenth_gym()
        raise ConfigError(
            f"unknown vehicle preset {show(name)} (available: {', '.join(PRESET_NAMES)})"
        )

    @classmethod
    def from_dict(
        cls, data: Any, source: str = "vehicle", base: VehicleParams | None = None
    ) -> VehicleParams:
        """Parameters from a mapping of overrides on ``base`` (default: F1TENTH).

        Raises
        ------
        ConfigError
            For unknown keys, non-numbers or invalid values, naming
            ``source`` and the key.
        """
        try:
            return from_mapping(cls, data, source, base=base)
        except ConfigError as exc:
            text = str(exc)
            if text.startswith(f"{source}:"):
                raise
            raise ConfigError(f"{source}: {text.removeprefix('vehicle parameter ')}") from None

    @classmethod
    def from_yaml(cls, path: str | os.PathLike[str], preset: str = "f1tenth") -> VehicleParams:
        """Load parameters from a YAML file of overrides on a preset.

        Parameters
        ----------
        path
            YAML file holding a mapping of field name to value (SI units).
        preset
            Name of the preset the file overrides; a ``preset:`` key in the
            file takes precedence.

        Raises
        ------
        ConfigError
            For a missing or malformed file, unknown keys, non-numbers and
            out-of-range values, naming the file and key.
        """
        data = read_yaml(path)
        if isinstance(data, dict) and "preset" in data:
            data = dict(data)
            named = data.pop("preset")
            if not isinstance(named, str) or named not in PRESET_NAMES:
                raise ConfigError(
                    f"{path}: preset: unknown vehicle preset {show(named)} (available: {', '.join(PRESET_NAMES)})"
                )
            preset = named
        return cls.from_dict(data, str(path), base=cls.preset(preset))

    @classmethod
    def load(cls, name_or_path: str | os.PathLike[str]) -> VehicleParams:
        """A preset by name, or a YAML file of overrides on the F1TENTH preset."""
        text = str(name_or_path)
        if text in PRESET_NAMES:
            return cls.preset(text)
        return cls.from_yaml(name_or_path)


PRESET_NAMES: tuple[str, ...] = ("f1tenth", "f1tenth_gym")
"""Names of the built-in vehicle presets."""
