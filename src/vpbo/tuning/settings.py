"""The settings of a tuning run: the YAML schema of ``vpbo tune --config``.

:class:`TuningSettings` holds the sections ``objective``, ``optimizer``,
``space`` (:class:`SpaceSettings`), ``laps`` (:class:`LapSettings`), ``race``
(:class:`RaceSettings`), ``simulator``, ``plants``, ``tracks``, ``setup`` and
``vehicle``. Every
``from_dict`` is strict: an unknown key or an invalid value is a
:class:`~vpbo.errors.ConfigError` naming the source (file) and the key.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, Literal

from vpbo._config import from_mapping, read_yaml, to_jsonable
from vpbo.bo import Dimension, OptimizerConfig, Space, dimensions_from_list
from vpbo.errors import ConfigError, show
from vpbo.objective import ObjectiveConfig
from vpbo.planner import THETA_NAMES
from vpbo.planner.theta import HORIZON_RANGE
from vpbo.race import RaceConfig, SetupOptions
from vpbo.sim import SimConfig
from vpbo.tuning.problem import paper_space
from vpbo.vehicle import VehicleParams

__all__ = ["FAIL_FACTOR", "LapSettings", "RaceSettings", "SpaceSettings", "TuningSettings"]


@dataclass(frozen=True)
class LapSettings:
    """Laps driven per evaluation and how they are combined.

    Attributes
    ----------
    warmup
        Untimed laps from the standing start [-]; they must not fail.
    timed
        Timed laps scored by the objective [-].
    aggregate
        ``"max"``: ``J`` is the worst timed lap's value; ``"mean"``: the mean.
    """

    warmup: int = 1
    timed: int = 2
    aggregate: Literal["max", "mean"] = "max"

    def __post_init__(self) -> None:
        if isinstance(self.warmup, bool) or not isinstance(self.warmup, int) or self.warmup < 0:
            raise ConfigError(f"laps: warmup must be an integer >= 0, got {show(self.warmup)}")
        if isinstance(self.timed, bool) or not isinstance(self.timed, int) or self.timed < 1:
            raise ConfigError(f"laps: timed must be an integer >= 1, got {show(self.timed)}")
        if self.aggregate not in ("max", "mean"):
            raise ConfigError(f"laps: aggregate must be 'max' or 'mean', got {show(self.aggregate)}")


_RACE_DEFAULTS = RaceConfig()
"""The closed-loop defaults the race settings share with :class:`vpbo.race.RaceConfig`."""

_RACE_SHARED: tuple[str, ...] = ("log_substeps", "stall_speed", "stall_time")
"""Fields of :class:`RaceSettings` passed to :class:`vpbo.race.RaceConfig` unchanged."""


@dataclass(frozen=True)
class RaceSettings:
    """Closed-loop settings of an evaluation (see :class:`vpbo.race.RaceConfig`).

    ``stall_speed``, ``stall_time`` and ``log_substeps`` are the fields of
    :class:`~vpbo.race.RaceConfig` of the same name, with its defaults; the
    lap timeout is resolved per track (:meth:`race_config`).

    Attributes
    ----------
    lap_timeout
        Longest allowed lap [s]; ``None`` means ``timeout_factor`` times the
        vehicle-limits lap time of the track.
    timeout_factor
        See ``lap_timeout`` [-].
    stall_speed, stall_time
        A stall is a speed below ``stall_speed`` [m/s] for ``stall_time`` [s].
    log_substeps
        Logged samples per control period [-].
    """

    lap_timeout: float | None = None
    timeout_factor: float = 3.0
    stall_speed: float = _RACE_DEFAULTS.stall_speed
    stall_time: float = _RACE_DEFAULTS.stall_time
    log_substeps: int = _RACE_DEFAULTS.log_substeps

    def __post_init__(self) -> None:
        if self.lap_timeout is not None and not (math.isfinite(self.lap_timeout) and self.lap_timeout > 0):
            raise ConfigError(f"race: lap_timeout must be positive, got {show(self.lap_timeout)}")
        for name in ("timeout_factor", "stall_speed", "stall_time"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"race: {name} must be positive, got {show(value)}")
        if isinstance(self.log_substeps, bool) or not isinstance(self.log_substeps, int) or self.log_substeps < 1:
            raise ConfigError(f"race: log_substeps must be an integer >= 1, got {show(self.log_substeps)}")

    def race_config(self, laps: int, control_period: float, limit_lap_time: float) -> RaceConfig:
        """The :class:`~vpbo.race.RaceConfig` of an evaluation.

        Parameters
        ----------
        laps
            Laps of the race (warm-up and timed) [-].
        control_period
            The planner's control period [s].
        limit_lap_time
            Vehicle-limits lap time of the track [s]; the timeout is
            ``timeout_factor`` times it unless ``lap_timeout`` is given.

        Returns
        -------
        RaceConfig
            The other fields at :class:`~vpbo.race.RaceConfig`'s defaults.
        """
        timeout = self.lap_timeout if self.lap_timeout is not None else self.timeout_factor * limit_lap_time
        shared = {name: getattr(self, name) for name in _RACE_SHARED}
        return RaceConfig(laps=laps, control_period=control_period, lap_timeout=timeout, **shared)


@dataclass(frozen=True)
class SpaceSettings:
    """The search space: the paper's θ with the horizon on an integer grid.

    Attributes
    ----------
    horizon_min
        Smallest horizon [stages]; ``None`` means ``floor(0.1 * D_ref)``, the
        paper's lower bound of θ₁.
    horizon_max
        Largest horizon [stages]; the grid ends at the largest value not above
        it (and not above ``floor(D_ref)``, the paper's upper bound). Long
        horizons cost solve time; the paper's optimum is 6 stages.
    horizon_step
        Grid spacing [stages].
    dims
        Dimensions replacing the default of the same name (bounds, ``log``);
        a continuous ``N_p`` dimension is read as the paper's fraction θ₁
        (``N_p = floor(θ₁ · D_ref)``).
    fixed
        Parameters held at a value and not searched, ``(name, value)`` pairs.
        ``None`` means the planner's default: nothing for VPMPCC; for MPCC,
        which has no velocity-prediction term and no v_p input, ``q_v = 0``
        and ``q_dvp = 1`` (its lower bound; MPCC's cost does not use it).
    """

    horizon_min: int | None = None
    horizon_max: int = 40
    horizon_step: int = 2
    dims: tuple[Dimension, ...] = ()
    fixed: tuple[tuple[str, float], ...] | None = None

    def __post_init__(self) -> None:
        for name in ("horizon_max", "horizon_step"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"space: {name} must be a positive integer, got {show(value)}")
        if self.horizon_min is not None and (
            isinstance(self.horizon_min, bool) or not isinstance(self.horizon_min, int) or self.horizon_min < 2
        ):
            raise ConfigError(f"space: horizon min must be an integer >= 2, got {show(self.horizon_min)}")
        top = HORIZON_RANGE[1]
        if self.horizon_max > top or (self.horizon_min is not None and self.horizon_min > top):
            raise ConfigError(f"space: the horizon must stay within {HORIZON_RANGE[0]}-{top} stages, got "
                              f"min {show(self.horizon_min)}, max {show(self.horizon_max)}")
        dims = tuple(self.dims)
        names = [d.name for d in dims]
        for n in names:
            if n not in THETA_NAMES:
                raise ConfigError(f"space: unknown parameter {show(n)} in dims (have {', '.join(THETA_NAMES)})")
            if names.count(n) > 1:
                raise ConfigError(f"space: parameter {show(n)} appears twice in dims")
        object.__setattr__(self, "dims", dims)
        if self.fixed is not None:
            fixed = tuple((str(k), float(v)) for k, v in self.fixed)
            keys = [k for k, _ in fixed]
            for k in keys:
                if k not in THETA_NAMES:
                    raise ConfigError(f"space: unknown fixed parameter {show(k)} (have {', '.join(THETA_NAMES)})")
                if keys.count(k) > 1:
                    raise ConfigError(f"space: fixed parameter {show(k)} given twice")
                if k in names:
                    raise ConfigError(f"space: parameter {show(k)} is both fixed and in dims")
            object.__setattr__(self, "fixed", tuple(sorted(fixed)))

    def fixed_for(self, planner: str) -> dict[str, float]:
        """The fixed parameters for ``planner`` (``"vpmpcc"`` or ``"mpcc"``)."""
        if self.fixed is None:
            return {"q_v": 0.0, "q_dvp": 1.0} if planner == "mpcc" else {}
        return dict(self.fixed)

    def horizon_grid(self, reference_length: float) -> tuple[int, int, int]:
        """``(n_min, n_max, step)`` of the horizon grid [stages] for ``D_ref`` [m]."""
        step = self.horizon_step
        lo = self.horizon_min if self.horizon_min is not None else max(2, math.floor(0.1 * reference_length))
        cap = min(self.horizon_max, max(math.floor(reference_length), lo + step))
        hi = lo + step * ((cap - lo) // step)
        if hi <= lo:
            raise ConfigError(
                f"space: the horizon grid from {lo} with step {step} up to {self.horizon_max} has one value; "
                "widen horizon max"
            )
        return lo, hi, step

    def space(self, planner: str, reference_length: float) -> Space:
        """The search space for ``planner`` on a reference line of ``D_ref`` [m]."""
        lo, hi, step = self.horizon_grid(reference_length)
        space = paper_space().with_horizon(lo, hi, step)
        for dim in self.dims:
            space = space.with_dimension(dim)
        fixed = self.fixed_for(planner)
        kept = tuple(d for d in space.dims if d.name not in fixed)
        if not kept:
            raise ConfigError("space: every parameter is fixed; nothing to tune")
        return Space(kept)

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping accepted by :meth:`from_dict`."""
        out: dict[str, Any] = {
            "horizon": {"min": self.horizon_min, "max": self.horizon_max, "step": self.horizon_step},
            "dims": [asdict(d) for d in self.dims],
        }
        if self.fixed is not None:
            out["fixed"] = dict(self.fixed)
        return out

    @classmethod
    def from_dict(cls, data: Any, source: str = "space") -> SpaceSettings:
        """Strictly build from ``{horizon: {min, max, step}, dims: [...], fixed: {name: value}}``."""
        if data is None:
            return cls()
        if not isinstance(data, Mapping):
            raise ConfigError(f"{source}: expected a mapping")
        unknown = sorted(set(map(str, data)) - {"horizon", "dims", "fixed"})
        if unknown:
            raise ConfigError(f"{source}: unknown key {show(unknown[0])} (allowed: dims, fixed, horizon)")
        kwargs: dict[str, Any] = {}
        horizon = data.get("horizon")
        if horizon is not None:
            if not isinstance(horizon, Mapping):
                raise ConfigError(f"{source}: horizon: expected a mapping with min, max, step")
            bad = sorted(set(map(str, horizon)) - {"min", "max", "step"})
            if bad:
                raise ConfigError(f"{source}: horizon: unknown key {show(bad[0])} (allowed: max, min, step)")
            for key, attr in (("min", "horizon_min"), ("max", "horizon_max"), ("step", "horizon_step")):
                if key in horizon and not (key == "min" and horizon[key] is None):
                    value = horizon[key]
                    if isinstance(value, bool) or not isinstance(value, int):
                        raise ConfigError(f"{source}: horizon: {key}: expected an integer, got {show(value)}")
                    kwargs[attr] = value
        raw_dims = data.get("dims")
        if raw_dims is not None:
            if not isinstance(raw_dims, list | tuple):
                raise ConfigError(f"{source}: dims: expected a list of dimensions")
            kwargs["dims"] = dimensions_from_list(raw_dims, source)
        fixed = data.get("fixed")
        if fixed is not None:
            if not isinstance(fixed, Mapping):
                raise ConfigError(f"{source}: fixed: expected a mapping of parameter to value")
            pairs = []
            for k, v in fixed.items():
                if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(float(v)):
                    raise ConfigError(f"{source}: fixed: {k}: expected a finite number, got {show(v)}")
                pairs.append((str(k), float(v)))
            kwargs["fixed"] = tuple(pairs)
        try:
            return cls(**kwargs)
        except ConfigError as exc:
            message = str(exc).removeprefix("space: ")
            raise ConfigError(f"{source}: {message}") from None


_OBJECTIVE_FIELDS = tuple(f.name for f in fields(ObjectiveConfig))


FAIL_FACTOR: float = 2.0
"""Default J_fail as a multiple of the track-scaled paper value (see
:meth:`TuningSettings.objective_config`)."""


@dataclass(frozen=True)
class TuningSettings:
    """Everything that defines a tuning run apart from the track and planner.

    Attributes
    ----------
    objective
        Objective settings applied over
        :meth:`ObjectiveConfig.for_track <vpbo.objective.ObjectiveConfig.for_track>`
        (``t_lb``, ``D_lb``, ``J_fail`` scaled to the track unless given),
        as ``(field, value)`` pairs; ``kind`` selects OFR, the baseline or an
        ablation.
    optimizer
        Bayesian-optimizer settings (seed, initial design, ...).
    space
        The search space.
    laps
        Warm-up and timed laps per evaluation and how they combine.
    race
        Closed-loop settings.
    simulator
        Plant settings (model mismatch, noise).
    plants
        Further plant settings each evaluation also races θ on (for example
        ``mu_scale: 0.9``): the evaluation fails if the race on any plant
        fails, and ``J`` is the worst over all plants; lap times and lap
        scores stay those of ``simulator``. Empty: the one plant.
    tracks
        Further tracks (built-in names or track files) each evaluation also
        races θ on, on every plant: the evaluation fails if any race fails,
        and ``J`` is the worst over all tracks and plants, each track's J
        expressed on the tuned track's scale (times the ratio of the two
        tracks' limits lap times). Use a horizon grid in stages (the
        default), so that θ means the same on every track.
    setup
        The standard set-up's choices (reference-line margin, RVP friction,
        the planner's friction-aware limit, ...), see
        :class:`~vpbo.race.setup.SetupOptions`; a study's set-up must have them.
    vehicle
        The car of the plant and of the planner's settings (a preset name, a
        vehicle file, or a mapping of overrides with an optional ``preset``
        key in the YAML); recorded in ``settings.json`` when it is not the
        default car, so that a resume with another car is refused.
    start_from_default
        Evaluate the shipped default θ of the planner first (snapped onto the
        space), before the initial design.
    compile
        Use the compiled stage functions (False: uncompiled CasADi, slow).
    """

    objective: tuple[tuple[str, Any], ...] = ()
    optimizer: OptimizerConfig = field(default_factory=OptimizerConfig)
    space: SpaceSettings = field(default_factory=SpaceSettings)
    laps: LapSettings = field(default_factory=LapSettings)
    race: RaceSettings = field(default_factory=RaceSettings)
    simulator: SimConfig = field(default_factory=SimConfig)
    plants: tuple[SimConfig, ...] = ()
    tracks: tuple[str, ...] = ()
    setup: SetupOptions = field(default_factory=SetupOptions)
    start_from_default: bool = False
    compile: bool = True
    vehicle: VehicleParams = field(default_factory=VehicleParams)

    def __post_init__(self) -> None:
        if not isinstance(self.vehicle, VehicleParams):
            raise ConfigError("vehicle: expected vehicle parameters")
        items = dict(self.objective)
        unknown = sorted(set(items) - set(_OBJECTIVE_FIELDS))
        if unknown:
            allowed = ", ".join(sorted(_OBJECTIVE_FIELDS))
            raise ConfigError(f"objective: unknown key {show(unknown[0])} (allowed: {allowed})")
        ObjectiveConfig(**items)
        normal = tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in items.items()))
        object.__setattr__(self, "objective", normal)
        plants = tuple(self.plants)
        if not all(isinstance(p, SimConfig) for p in plants):
            raise ConfigError("plants: expected a list of simulator settings")
        object.__setattr__(self, "plants", plants)
        tracks = tuple(self.tracks)
        if not all(isinstance(name, str) and name for name in tracks):
            raise ConfigError("tracks: expected a list of track names or files")
        object.__setattr__(self, "tracks", tracks)

    @property
    def objective_kind(self) -> str:
        """The objective's kind (``"ofr"`` unless set)."""
        return str(dict(self.objective).get("kind", "ofr"))

    def with_options(
        self, *, objective: str | None = None, seed: int | None = None, n_initial: int | None = None
    ) -> TuningSettings:
        """A copy with the command-line overrides applied (``None`` keeps a value)."""
        out = self
        if objective is not None:
            obj = dict(out.objective)
            obj["kind"] = objective
            out = replace(out, objective=tuple(obj.items()))
        changes: dict[str, Any] = {}
        if seed is not None:
            changes["seed"] = seed
        if n_initial is not None:
            changes["n_initial"] = n_initial
        if changes:
            out = replace(out, optimizer=replace(out.optimizer, **changes))
        return out

    def objective_config(self, limit_lap_time: float, reference_length: float) -> ObjectiveConfig:
        """The objective on a track with the given limits lap time [s] and ``D_ref`` [m].

        Unless the settings give ``J_fail``, it is :data:`FAIL_FACTOR` times the
        scaled value (the paper's J_fail equals its t_lb, which ranks a failed lap
        below clean laps only when clean laps are faster than t_lb; a planner
        farther from the limits than the paper's would otherwise be tuned
        towards crashes).
        """
        overrides = dict(self.objective)
        config = ObjectiveConfig.for_track(limit_lap_time, reference_length, **overrides)
        if "J_fail" not in overrides:
            config = replace(config, J_fail=FAIL_FACTOR * config.J_fail)
        return config

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (the YAML layout) accepted by :meth:`from_dict`."""
        return to_jsonable({
            "objective": {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.objective},
            "optimizer": self.optimizer.to_dict(),
            "space": self.space.to_dict(),
            "laps": asdict(self.laps),
            "race": asdict(self.race),
            "simulator": asdict(self.simulator),
            "plants": [asdict(p) for p in self.plants],
            **({"tracks": list(self.tracks)} if self.tracks else {}),
            "setup": asdict(self.setup),
            "start_from_default": self.start_from_default,
            "compile": self.compile,
            **({"vehicle": asdict(self.vehicle)} if self.vehicle != VehicleParams() else {}),
        })

    @classmethod
    def from_dict(cls, data: Any, source: str = "settings") -> TuningSettings:
        """Strictly build settings from a mapping with the sections ``objective``,
        ``optimizer``, ``space``, ``laps``, ``race``, ``simulator``, ``plants``, ``setup`` and the keys
        ``start_from_default``, ``compile`` and ``vehicle`` (a preset name or vehicle file, or a mapping
        of overrides on the ``preset`` it names, default ``f1tenth``).

        Raises
        ------
        ConfigError
            An unknown key (named with ``source``), or an invalid value.
        """
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise ConfigError(f"{source}: expected a mapping of settings sections")
        allowed = ("compile", "laps", "objective", "optimizer", "plants", "race", "setup", "simulator", "space",
                   "start_from_default", "tracks", "vehicle")
        unknown = sorted(set(map(str, data)) - set(allowed))
        if unknown:
            raise ConfigError(f"{source}: unknown key {show(unknown[0])} (allowed: {', '.join(allowed)})")
        kwargs: dict[str, Any] = {}
        obj = data.get("objective")
        if obj is not None:
            built = from_mapping(ObjectiveConfig, obj, f"{source}: objective")
            kwargs["objective"] = tuple((k, getattr(built, k)) for k in obj)
        if data.get("optimizer") is not None:
            kwargs["optimizer"] = OptimizerConfig.from_dict(data["optimizer"], f"{source}: optimizer")
        if "space" in data:
            kwargs["space"] = SpaceSettings.from_dict(data["space"], f"{source}: space")
        for key, cls_ in (("laps", LapSettings), ("race", RaceSettings), ("setup", SetupOptions)):
            if data.get(key) is not None:
                kwargs[key] = _from_mapping_wrapped(cls_, data[key], f"{source}: {key}")
        if data.get("simulator") is not None:
            kwargs["simulator"] = SimConfig.from_dict(data["simulator"], f"{source}: simulator")
        if data.get("tracks") is not None:
            raw = data["tracks"]
            if not isinstance(raw, list) or not all(isinstance(name, str) and name for name in raw):
                raise ConfigError(f"{source}: tracks: expected a list of track names or files")
            kwargs["tracks"] = tuple(raw)
        if data.get("plants") is not None:
            if not isinstance(data["plants"], list):
                raise ConfigError(f"{source}: plants: expected a list of simulator settings")
            kwargs["plants"] = tuple(SimConfig.from_dict(p, f"{source}: plants[{i}]")
                                     for i, p in enumerate(data["plants"]))
        if data.get("vehicle") is not None:
            kwargs["vehicle"] = _vehicle(data["vehicle"], f"{source}: vehicle")
        for key in ("start_from_default", "compile"):
            if key in data:
                if not isinstance(data[key], bool):
                    raise ConfigError(f"{source}: {key}: expected true or false, got {show(data[key])}")
                kwargs[key] = data[key]
        try:
            return cls(**kwargs)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None

    @classmethod
    def from_yaml(cls, path: str | os.PathLike[str]) -> TuningSettings:
        """Read settings from a YAML file (strict; errors name the file and key)."""
        return cls.from_dict(read_yaml(path), str(path))


def _vehicle(data: Any, source: str) -> VehicleParams:
    """The ``vehicle`` key: a preset name or vehicle file, or a mapping of overrides on its ``preset``."""
    if isinstance(data, str):
        try:
            return VehicleParams.load(data)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: expected a preset name, a vehicle file or a mapping of vehicle parameters")
    values = dict(data)
    preset = values.pop("preset", "f1tenth")
    if not isinstance(preset, str) or preset not in VehicleParams.preset_names():
        raise ConfigError(f"{source}: preset: unknown vehicle preset {show(preset)} "
                          f"(available: {', '.join(VehicleParams.preset_names())})")
    return VehicleParams.from_dict(values, source, base=VehicleParams.preset(preset))


def _from_mapping_wrapped(cls: type[Any], data: Any, source: str) -> Any:
    try:
        return from_mapping(cls, data, source)
    except ConfigError as exc:
        msg = str(exc)
        raise ConfigError(msg if msg.startswith(source) else f"{source}: {msg}") from None
