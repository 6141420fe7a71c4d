"""The settings of a tuning run: the YAML schema of ``vpbo tune --config``.

:class:`TuningSettings` holds the sections ``objective``, ``optimizer``,
``space`` (:class:`SpaceSettings`), ``laps`` (:class:`LapSettings`), ``race``
(:class:`RaceSettings`), ``simulator``, ``plants``, ``tracks``, ``opponents``
(:class:`~vpbo.tuning.scenario.OpponentScenario`), ``setup`` and ``vehicle``. Every
``from_dict`` is strict: an unknown key or an invalid value is a
:class:`~vpbo.errors.ConfigError` naming the source (file) and the key.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, ClassVar, Literal

from vpbo._config import Integer, Range, Rule, check_fields, checked, from_mapping, read_yaml, to_jsonable
from vpbo.bo import Dimension, OptimizerConfig, dimensions_from_list
from vpbo.errors import ConfigError, show
from vpbo.objective import ObjectiveConfig
from vpbo.race import RaceConfig, SetupOptions
from vpbo.race.setup import TIMEOUT_FACTOR
from vpbo.sim import SimConfig
from vpbo.tuning.scenario import OpponentScenario, check_overtake_dims
from vpbo.tuning.space import SpaceSettings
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

    warmup: int = checked(1, Integer(0))
    timed: int = checked(2, Integer(1))
    aggregate: Literal["max", "mean"] = "max"

    def __post_init__(self) -> None:
        check_fields(self, what="laps:")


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
        See ``lap_timeout`` [-]; default :data:`vpbo.race.setup.TIMEOUT_FACTOR`, that of ``vpbo race``.
    stall_speed, stall_time
        A stall is a speed below ``stall_speed`` [m/s] for ``stall_time`` [s].
    log_substeps
        Logged samples per control period [-].
    """

    lap_timeout: float | None = None
    timeout_factor: float = TIMEOUT_FACTOR
    stall_speed: float = _RACE_DEFAULTS.stall_speed
    stall_time: float = _RACE_DEFAULTS.stall_time
    log_substeps: int = checked(_RACE_DEFAULTS.log_substeps, Integer(1))

    field_rules: ClassVar[Mapping[str, Rule]] = {
        name: Range(0.0, closed="neither") for name in ("lap_timeout", "timeout_factor", "stall_speed", "stall_time")
    }
    """Positive durations, speeds and factors."""

    def __post_init__(self) -> None:
        check_fields(self, what="race:")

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
    opponents
        Opponent scenarios (:class:`~vpbo.tuning.scenario.OpponentScenario`):
        each evaluation also races θ head to head against each on every track
        and plant (:mod:`vpbo.tuning.headtohead`): the evaluation fails if any
        of these races fails (a contact included), and ``J`` is the worst over
        all conditions, a head-to-head lap's ``J`` including the time lost
        behind the opponent. Empty: time trials only, as before.
    overtake_space
        Fields of the ego's :class:`~vpbo.planner.opponents.OvertakeSettings` searched beside θ
        (dimensions named by the field, for example ``max_curvature`` in [0.03, 0.2]); in the search
        space as ``overtake.<name>``, their values replace the scenarios' ``overtake`` values in
        every head-to-head race. They are not part of the planner's θ (``best.json`` holds θ; the
        evaluation log holds them in ``x``). Needs ``opponents``.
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
    source
        The file the settings were read from, named by the errors found
        only when they are resolved on a track (:meth:`TuningProblem.from_settings
        <vpbo.tuning.problem.TuningProblem.from_settings>`); not a setting
        (not compared, not in :meth:`to_dict`).
    """

    objective: tuple[tuple[str, Any], ...] = ()
    optimizer: OptimizerConfig = field(default_factory=OptimizerConfig)
    space: SpaceSettings = field(default_factory=SpaceSettings)
    laps: LapSettings = field(default_factory=LapSettings)
    race: RaceSettings = field(default_factory=RaceSettings)
    simulator: SimConfig = field(default_factory=SimConfig)
    plants: tuple[SimConfig, ...] = ()
    tracks: tuple[str, ...] = ()
    opponents: tuple[OpponentScenario, ...] = ()
    overtake_space: tuple[Dimension, ...] = ()
    setup: SetupOptions = field(default_factory=SetupOptions)
    start_from_default: bool = False
    compile: bool = True
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    source: str | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        check_fields(self)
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
        opponents = tuple(self.opponents)
        if not all(isinstance(o, OpponentScenario) for o in opponents):
            raise ConfigError("opponents: expected a list of opponent scenarios")
        object.__setattr__(self, "opponents", opponents)
        overtake_space = tuple(self.overtake_space)
        if not all(isinstance(d, Dimension) for d in overtake_space):
            raise ConfigError("overtake_space: expected a list of dimensions")
        check_overtake_dims(overtake_space)
        if overtake_space and not opponents:
            raise ConfigError("overtake_space: searches the overtake settings of the opponent scenarios; "
                              "give opponents too")
        object.__setattr__(self, "overtake_space", overtake_space)

    @property
    def objective_kind(self) -> str:
        """The objective's kind (``"ofr"`` unless set)."""
        return str(dict(self.objective).get("kind", "ofr"))

    def with_options(
        self, *, objective: str | None = None, seed: int | None = None, n_initial: int | None = None,
        friction_aware: bool | None = None, as_printed: bool | None = None,
        additions: tuple[str, ...] | None = None, latency: float | None = None,
        vehicle: VehicleParams | None = None, lap_timeout: float | None = None, margin: float | None = None,
    ) -> TuningSettings:
        """A copy with the command-line overrides applied (``None`` keeps a value).

        Parameters
        ----------
        objective
            The objective's kind.
        seed, n_initial
            The optimizer's seed and initial design size [-].
        friction_aware, as_printed, additions
            The set-up's planner choices (:class:`~vpbo.race.setup.SetupOptions`).
        latency
            Actuation delay [s]: the plant's and the one the planner plans for.
        vehicle
            The car.
        lap_timeout
            Longest allowed lap [s].
        margin
            The reference line's clearance from the boundaries [m] (``raceline_margin``).
        """
        out = self
        if objective is not None:
            obj = dict(out.objective)
            obj["kind"] = objective
            out = replace(out, objective=tuple(obj.items()))
        optimizer: dict[str, Any] = {k: v for k, v in (("seed", seed), ("n_initial", n_initial)) if v is not None}
        setup: dict[str, Any] = {k: v for k, v in (("friction_aware", friction_aware), ("as_printed", as_printed),
                                   ("additions", additions), ("latency", latency),
                                   ("raceline_margin", margin)) if v is not None}
        changes: dict[str, Any] = {}
        if optimizer:
            changes["optimizer"] = replace(out.optimizer, **optimizer)
        if setup:
            changes["setup"] = replace(out.setup, **setup)
        if latency is not None:
            changes["simulator"] = replace(out.simulator, latency=latency)
        if vehicle is not None:
            changes["vehicle"] = vehicle
        if lap_timeout is not None:
            changes["race"] = replace(out.race, lap_timeout=lap_timeout)
        return replace(out, **changes) if changes else out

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
        out: dict[str, Any] = to_jsonable({
            "objective": {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.objective},
            "optimizer": self.optimizer.to_dict(),
            "space": self.space.to_dict(),
            "laps": asdict(self.laps),
            "race": asdict(self.race),
            "simulator": asdict(self.simulator),
            "plants": [asdict(p) for p in self.plants],
            **({"tracks": list(self.tracks)} if self.tracks else {}),
            **({"opponents": [o.to_dict() for o in self.opponents]} if self.opponents else {}),
            **({"overtake_space": [asdict(d) for d in self.overtake_space]} if self.overtake_space else {}),
            "setup": asdict(self.setup),
            "start_from_default": self.start_from_default,
            "compile": self.compile,
            **({"vehicle": asdict(self.vehicle)} if self.vehicle != VehicleParams() else {}),
        })
        return out

    @classmethod
    def from_dict(cls, data: Any, source: str = "settings") -> TuningSettings:
        """Strictly build settings from a mapping with the sections ``objective``,
        ``optimizer``, ``space``, ``laps``, ``race``, ``simulator``, ``plants``, ``tracks``, ``opponents``,
        ``overtake_space``, ``setup`` and the keys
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
        allowed = ("compile", "laps", "objective", "opponents", "optimizer", "overtake_space", "plants", "race",
                   "setup", "simulator", "space", "start_from_default", "tracks", "vehicle")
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
                kwargs[key] = _from_mapping_wrapped(cls_, data[key], f"{source}: {key}", key)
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
        if data.get("opponents") is not None:
            if not isinstance(data["opponents"], list):
                raise ConfigError(f"{source}: opponents: expected a list of opponent scenarios such as "
                                  "[{kind: vtapp, scale: 0.85, gap: 1.0s}]")
            kwargs["opponents"] = tuple(OpponentScenario.from_dict(o, f"{source}: opponents[{i}]")
                                        for i, o in enumerate(data["opponents"]))
        if data.get("overtake_space") is not None:
            raw = data["overtake_space"]
            if not isinstance(raw, list):
                raise ConfigError(f"{source}: overtake_space: expected a list of dimensions such as "
                                  "[{name: max_curvature, low: 0.03, high: 0.2}]")
            kwargs["overtake_space"] = dimensions_from_list(raw, f"{source}: overtake_space")
        if data.get("vehicle") is not None:
            kwargs["vehicle"] = _vehicle(data["vehicle"], f"{source}: vehicle")
        for key in ("start_from_default", "compile"):
            if key in data:
                kwargs[key] = data[key]
        try:
            return cls(**kwargs)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None

    @classmethod
    def from_yaml(cls, path: str | os.PathLike[str]) -> TuningSettings:
        """Read settings from a YAML file (strict; errors name the file and key)."""
        return replace(cls.from_dict(read_yaml(path), str(path)), source=str(path))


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


def _from_mapping_wrapped(cls: type[Any], data: Any, source: str, key: str) -> Any:
    """``from_mapping``, every error naming ``source`` once (a section's own ``"key: "`` prefix dropped)."""
    try:
        return from_mapping(cls, data, source)
    except ConfigError as exc:
        msg = str(exc)
        raise ConfigError(msg if msg.startswith(source) else f"{source}: {msg.removeprefix(key + ': ')}") from None
