"""Settings of the simulator, including the model-mismatch factors."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from vpbo._config import Range, Rule, check_fields, from_mapping
from vpbo.errors import ConfigError


@dataclass(frozen=True)
class SimConfig:
    """Settings of the simulator.

    Attributes
    ----------
    dt
        Largest Runge-Kutta sub-step [s]. A step of duration ``T`` is split
        into ``ceil(T / dt)`` equal sub-steps. When the tyre dynamics of the
        (scaled) vehicle are too stiff for ``dt`` the simulator uses a
        smaller sub-step (see :attr:`Simulator.substep`).
    latency
        Delay between a command and its effect [s]. Commands wait in a
        queue and take effect at the first sub-step boundary at or after
        their time of issue plus ``latency``.
    mu_scale, mass_scale, inertia_scale, stiffness_scale
        Model-mismatch factors [-] on the friction coefficient, the mass,
        the yaw inertia and the tyre stiffness factors ``b_f``, ``b_r``.
    noise_pos, noise_yaw, noise_speed
        Standard deviations of Gaussian measurement noise in
        :meth:`Simulator.observe` on ``x, y`` [m], ``psi`` [rad] and
        ``vx, vy`` [m/s].
    seed
        Seed of the measurement noise; the generator restarts at every reset.
    load_transfer
        Shift normal load between the axles under longitudinal acceleration.
    spin_slip_angle
        A spin is reported when the body slip ``|atan2(vy, vx)|`` exceeds
        this [rad] ...
    spin_min_speed
        ... at a speed above this [m/s] (both spin tests).
    spin_yaw_factor
        A spin is also reported when ``|r|`` exceeds this factor [-] times
        the largest yaw rate the path allows, ``min(v tan(steer_max) / L,
        a_lat_max / v)``.
    check_track
        Report the footprint leaving the track (needs a track).
    track_check_distance
        Largest distance travelled between two track checks [m]; the track
        is also checked at the end of every step.
    blend_speed_low, blend_speed_high
        Speeds [m/s] between which the model blends from kinematic to
        dynamic.
    """

    field_rules: ClassVar[Mapping[str, Rule]] = {
        **{name: Range(0.0, closed="neither") for name in (
            "dt", "mu_scale", "mass_scale", "inertia_scale", "stiffness_scale",
            "spin_slip_angle", "spin_yaw_factor", "track_check_distance", "blend_speed_high")},
        **{name: Range(0.0) for name in (
            "latency", "noise_pos", "noise_yaw", "noise_speed", "spin_min_speed", "blend_speed_low")},
    }

    dt: float = 0.01
    latency: float = 0.0
    mu_scale: float = 1.0
    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    stiffness_scale: float = 1.0
    noise_pos: float = 0.0
    noise_yaw: float = 0.0
    noise_speed: float = 0.0
    seed: int = 0
    load_transfer: bool = True
    spin_slip_angle: float = 0.6
    spin_min_speed: float = 1.0
    spin_yaw_factor: float = 3.0
    check_track: bool = True
    track_check_distance: float = 0.25
    blend_speed_low: float = 0.3
    blend_speed_high: float = 0.8

    def __post_init__(self) -> None:
        check_fields(self, what="simulator setting")
        if self.blend_speed_high <= self.blend_speed_low:
            raise ConfigError(
                "simulator settings blend_speed_low/blend_speed_high: need low < high, got "
                f"{self.blend_speed_low} and {self.blend_speed_high}"
            )

    @classmethod
    def from_dict(cls, data: Any, source: str = "simulator") -> SimConfig:
        """Settings from a mapping of overrides on the defaults.

        Raises
        ------
        ConfigError
            For unknown keys, wrong types or invalid values, naming
            ``source`` and the key.
        """
        try:
            return from_mapping(cls, data, source)
        except ConfigError as exc:
            text = str(exc)
            if text.startswith(f"{source}:"):
                raise
            raise ConfigError(f"{source}: {text.removeprefix('simulator setting ')}") from None
