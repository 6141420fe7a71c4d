"""The closed-loop tuning loop: θ → race on the simulator → J → Bayesian optimizer.

One *evaluation* of a parameter vector θ builds the planner for θ (the
compiled stage functions come from the on-disk cache, see
:func:`vpbo.planner.load_stage_functions`), races it on a fresh simulator for
``laps.warmup`` warm-up laps followed by ``laps.timed`` timed laps, and scores
every lap with the objective (:func:`vpbo.objective.evaluate`).

Combining the laps
------------------
The evaluation fails (``J = J_fail``, with the reason and the lap recorded)
if *any* lap fails, the warm-up lap included: a crash, a spin, a stall, a
timeout, or a drift / short trajectory as the objective defines them.
Otherwise ``J`` is by default the **worst** (largest) ``J`` of the timed laps
(``laps.aggregate = "max"``). Reasons: the simulator is deterministic, so
averaging laps buys no noise reduction, while good θ sit on a knife-edge and
the later laps are where they degrade; the worst lap makes ``J`` an
assessment of every lap, the same as the failure rule already does, and a
fast lap cannot hide a lap that nearly left the track. ``"mean"`` (the mean
of the timed laps' ``J``) is available. The recorded ``lap_time`` of an
evaluation is the mean of its timed laps.

Files
-----
A study with an output directory keeps

``evaluations.jsonl``
    One JSON object per evaluation, appended, flushed and fsync'd the moment
    the evaluation finishes (see :class:`EvaluationRecord`). A run killed with
    SIGKILL loses at most the evaluations in flight. Resuming re-reads it and
    rebuilds the optimizer with
    :meth:`~vpbo.bo.BayesianOptimizer.from_observations`, evaluating
    nothing again; an unparseable *last* line (a write cut short) is reported
    and cut off, an unparseable line anywhere else is a
    :class:`~vpbo.errors.LogError` naming the file and line.
``settings.json``
    The resolved settings of the run; a resume with different settings is
    refused, naming the first differing key.
``best.json``
    The best successful θ as a :class:`~vpbo.planner.theta.ParamsFile` (what
    ``vpbo race --params`` reads), replaced atomically after every
    improvement.
``summary.json``, ``convergence.png``
    Written at the end of a run (also after an interruption).

Parallel evaluations
--------------------
:meth:`TuningStudy.run` keeps up to ``max_in_flight`` evaluations running on
any :class:`concurrent.futures.Executor` (a process pool, Dask's
``Client.get_executor()``, ...); points proposed while others are running
get the optimizer's pending-point strategy (constant liar by default). With
one evaluation in flight the sequence of θ depends on the seed only.

Compile share
-------------
Every evaluation records the wall time its process spent compiling the stage
functions (:attr:`~vpbo.planner.StageFunctions.compile_time`, 0 on a cache
hit). The compile share is the summed compile time over the summed
evaluation wall time (both in worker-seconds), i.e. the fraction of the
workers' busy time spent compiling. Loading the stage functions from the
disk cache takes about 15 ms, so every evaluation loads them itself: no
process-wide state, exact accounting, and the same behaviour on every kind
of executor.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import datetime as _dt
import hashlib
import json
import math
import multiprocessing
import os
import socket
import sys
import threading
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field, fields, replace
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Protocol

import numpy as np

from vpbo._config import atomic_write_text, from_mapping, read_yaml, to_jsonable
from vpbo.bo import BayesianOptimizer, Dimension, OptimizerConfig, Space, convergence_iteration, dimensions_from_list
from vpbo.errors import ConfigError, LogError, ParamsError, VpboError
from vpbo.objective import ObjectiveConfig, evaluate
from vpbo.planner import THETA_NAMES, Theta, horizon_from_fraction, load_stage_functions
from vpbo.planner.theta import ParamsFile, check_theta_range, default_params
from vpbo.race import RaceConfig, RaceLog, RaceSetup, SetupOptions, make_controller, make_setup, run_race
from vpbo.sim import SimConfig
from vpbo.track import Track, load_track

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = [
    "LOG_NAME",
    "ClosedLoopEvaluator",
    "EvaluationOutcome",
    "EvaluationRecord",
    "LapScore",
    "LapSettings",
    "LogContents",
    "RaceSettings",
    "SpaceSettings",
    "TuningLogWarning",
    "TuningProblem",
    "TuningResult",
    "TuningSettings",
    "TuningStudy",
    "process_pool",
    "read_log",
    "run_tuning",
    "score_race",
]

LOG_NAME = "evaluations.jsonl"
"""File name of the evaluation log in a study's directory."""

SETTINGS_NAME = "settings.json"
BEST_NAME = "best.json"
SUMMARY_NAME = "summary.json"
FIGURE_NAME = "convergence.png"

_VERSION_PACKAGES = ("vpbo", "numpy", "scipy", "scikit-learn", "casadi")


class TuningLogWarning(UserWarning):
    """A recoverable problem with a tuning log (a truncated last line)."""


# ---------------------------------------------------------------------------
# Settings
# ---------------------------------------------------------------------------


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
            raise ConfigError(f"laps: warmup must be an integer >= 0, got {self.warmup!r}")
        if isinstance(self.timed, bool) or not isinstance(self.timed, int) or self.timed < 1:
            raise ConfigError(f"laps: timed must be an integer >= 1, got {self.timed!r}")
        if self.aggregate not in ("max", "mean"):
            raise ConfigError(f"laps: aggregate must be 'max' or 'mean', got {self.aggregate!r}")


@dataclass(frozen=True)
class RaceSettings:
    """Closed-loop settings of an evaluation (see :class:`vpbo.race.RaceConfig`).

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
    stall_speed: float = 0.3
    stall_time: float = 2.0
    log_substeps: int = 2

    def __post_init__(self) -> None:
        if self.lap_timeout is not None and not (math.isfinite(self.lap_timeout) and self.lap_timeout > 0):
            raise ConfigError(f"race: lap_timeout must be positive, got {self.lap_timeout!r}")
        for name in ("timeout_factor", "stall_speed", "stall_time"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"race: {name} must be positive, got {value!r}")
        if isinstance(self.log_substeps, bool) or not isinstance(self.log_substeps, int) or self.log_substeps < 1:
            raise ConfigError(f"race: log_substeps must be an integer >= 1, got {self.log_substeps!r}")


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
                raise ConfigError(f"space: {name} must be a positive integer, got {value!r}")
        if self.horizon_min is not None and (
            isinstance(self.horizon_min, bool) or not isinstance(self.horizon_min, int) or self.horizon_min < 2
        ):
            raise ConfigError(f"space: horizon min must be an integer >= 2, got {self.horizon_min!r}")
        dims = tuple(self.dims)
        names = [d.name for d in dims]
        for n in names:
            if n not in THETA_NAMES:
                raise ConfigError(f"space: unknown parameter {n!r} in dims (have {', '.join(THETA_NAMES)})")
            if names.count(n) > 1:
                raise ConfigError(f"space: parameter {n!r} appears twice in dims")
        object.__setattr__(self, "dims", dims)
        if self.fixed is not None:
            fixed = tuple((str(k), float(v)) for k, v in self.fixed)
            keys = [k for k, _ in fixed]
            for k in keys:
                if k not in THETA_NAMES:
                    raise ConfigError(f"space: unknown fixed parameter {k!r} (have {', '.join(THETA_NAMES)})")
                if keys.count(k) > 1:
                    raise ConfigError(f"space: fixed parameter {k!r} given twice")
                if k in names:
                    raise ConfigError(f"space: parameter {k!r} is both fixed and in dims")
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
        space = Space.paper_default().with_horizon(lo, hi, step)
        for dim in self.dims:
            space = space.with_dimension(dim)
        fixed = self.fixed_for(planner)
        kept = tuple(d for d in space.dims if d.name not in fixed)
        if not kept:
            raise ConfigError("space: every parameter is fixed; nothing to tune")
        return Space(kept)

    def to_mapping(self) -> dict[str, Any]:
        """Plain mapping accepted by :meth:`from_mapping`."""
        out: dict[str, Any] = {
            "horizon": {"min": self.horizon_min, "max": self.horizon_max, "step": self.horizon_step},
            "dims": [asdict(d) for d in self.dims],
        }
        if self.fixed is not None:
            out["fixed"] = dict(self.fixed)
        return out

    @classmethod
    def from_mapping(cls, data: Any, source: str = "space") -> SpaceSettings:
        """Strictly build from ``{horizon: {min, max, step}, dims: [...], fixed: {name: value}}``."""
        if data is None:
            return cls()
        if not isinstance(data, Mapping):
            raise ConfigError(f"{source}: expected a mapping")
        unknown = sorted(set(map(str, data)) - {"horizon", "dims", "fixed"})
        if unknown:
            raise ConfigError(f"{source}: unknown key {unknown[0]!r} (allowed: dims, fixed, horizon)")
        kwargs: dict[str, Any] = {}
        horizon = data.get("horizon")
        if horizon is not None:
            if not isinstance(horizon, Mapping):
                raise ConfigError(f"{source}: horizon: expected a mapping with min, max, step")
            bad = sorted(set(map(str, horizon)) - {"min", "max", "step"})
            if bad:
                raise ConfigError(f"{source}: horizon: unknown key {bad[0]!r} (allowed: max, min, step)")
            for key, attr in (("min", "horizon_min"), ("max", "horizon_max"), ("step", "horizon_step")):
                if key in horizon and not (key == "min" and horizon[key] is None):
                    value = horizon[key]
                    if isinstance(value, bool) or not isinstance(value, int):
                        raise ConfigError(f"{source}: horizon: {key}: expected an integer, got {value!r}")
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
                    raise ConfigError(f"{source}: fixed: {k}: expected a finite number, got {v!r}")
                pairs.append((str(k), float(v)))
            kwargs["fixed"] = tuple(pairs)
        try:
            return cls(**kwargs)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None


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
    setup
        The standard set-up's choices (reference-line margin, RVP friction,
        the planner's friction-aware limit, ...), see
        :class:`~vpbo.race.scenario.SetupOptions`; a study's set-up must have them.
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
    setup: SetupOptions = field(default_factory=SetupOptions)
    start_from_default: bool = False
    compile: bool = True

    def __post_init__(self) -> None:
        items = dict(self.objective)
        unknown = sorted(set(items) - set(_OBJECTIVE_FIELDS))
        if unknown:
            allowed = ", ".join(sorted(_OBJECTIVE_FIELDS))
            raise ConfigError(f"objective: unknown key {unknown[0]!r} (allowed: {allowed})")
        ObjectiveConfig(**items)
        normal = tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in items.items()))
        object.__setattr__(self, "objective", normal)
        plants = tuple(self.plants)
        if not all(isinstance(p, SimConfig) for p in plants):
            raise ConfigError("plants: expected a list of simulator settings")
        object.__setattr__(self, "plants", plants)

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

    def to_mapping(self) -> dict[str, Any]:
        """Plain mapping (the YAML layout) accepted by :meth:`from_mapping`."""
        return to_jsonable({
            "objective": {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.objective},
            "optimizer": self.optimizer.to_mapping(),
            "space": self.space.to_mapping(),
            "laps": asdict(self.laps),
            "race": asdict(self.race),
            "simulator": asdict(self.simulator),
            "plants": [asdict(p) for p in self.plants],
            "setup": asdict(self.setup),
            "start_from_default": self.start_from_default,
            "compile": self.compile,
        })

    @classmethod
    def from_mapping(cls, data: Any, source: str = "settings") -> TuningSettings:
        """Strictly build settings from a mapping with the sections ``objective``,
        ``optimizer``, ``space``, ``laps``, ``race``, ``simulator``, ``plants``, ``setup`` and the keys
        ``start_from_default`` and ``compile``.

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
                   "start_from_default")
        unknown = sorted(set(map(str, data)) - set(allowed))
        if unknown:
            raise ConfigError(f"{source}: unknown key {unknown[0]!r} (allowed: {', '.join(allowed)})")
        kwargs: dict[str, Any] = {}
        obj = data.get("objective")
        if obj is not None:
            built = from_mapping(ObjectiveConfig, obj, f"{source}: objective")
            kwargs["objective"] = tuple((k, getattr(built, k)) for k in obj)
        if data.get("optimizer") is not None:
            kwargs["optimizer"] = OptimizerConfig.from_mapping(data["optimizer"], f"{source}: optimizer")
        if "space" in data:
            kwargs["space"] = SpaceSettings.from_mapping(data["space"], f"{source}: space")
        for key, cls_ in (("laps", LapSettings), ("race", RaceSettings), ("setup", SetupOptions)):
            if data.get(key) is not None:
                kwargs[key] = _from_mapping_wrapped(cls_, data[key], f"{source}: {key}")
        if data.get("simulator") is not None:
            kwargs["simulator"] = SimConfig.from_mapping(data["simulator"], f"{source}: simulator")
        if data.get("plants") is not None:
            if not isinstance(data["plants"], list):
                raise ConfigError(f"{source}: plants: expected a list of simulator settings")
            kwargs["plants"] = tuple(SimConfig.from_mapping(p, f"{source}: plants[{i}]")
                                     for i, p in enumerate(data["plants"]))
        for key in ("start_from_default", "compile"):
            if key in data:
                if not isinstance(data[key], bool):
                    raise ConfigError(f"{source}: {key}: expected true or false, got {data[key]!r}")
                kwargs[key] = data[key]
        try:
            return cls(**kwargs)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None

    @classmethod
    def from_yaml(cls, path: str | os.PathLike[str]) -> TuningSettings:
        """Read settings from a YAML file (strict; errors name the file and key)."""
        return cls.from_mapping(read_yaml(path), str(path))


def _from_mapping_wrapped(cls: type[Any], data: Any, source: str) -> Any:
    try:
        return from_mapping(cls, data, source)
    except ConfigError as exc:
        msg = str(exc)
        raise ConfigError(msg if msg.startswith(source) else f"{source}: {msg}") from None


# ---------------------------------------------------------------------------
# The problem and one evaluation
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class LapScore:
    """The objective of one lap of an evaluation.

    Attributes
    ----------
    index
        Lap number in the race, from 0 (warm-up laps come first).
    timed
        Whether the lap counts towards ``J``.
    lap_time
        Lap time [s]; ``nan`` if the lap was not finished.
    J
        The lap's objective value [s] (``J_fail`` when failed).
    failed
        Whether the lap failed.
    reason
        Failure reason (``off_track``, ``spin``, ``stall``, ``timeout``,
        ``drift``, ``short``, ...) or ``None``.
    terms
        The objective's terms (:attr:`vpbo.objective.ObjectiveResult.terms`).
    """

    index: int
    timed: bool
    lap_time: float
    J: float
    failed: bool
    reason: str | None
    terms: dict[str, float]

    def to_json(self) -> dict[str, Any]:
        """JSON-ready mapping (non-finite values become ``None``)."""
        return to_jsonable(asdict(self))


def score_race(
    log: RaceLog, objective: ObjectiveConfig, laps: LapSettings
) -> tuple[float, bool, str | None, int | None, dict[str, float], tuple[LapScore, ...]]:
    """Score a race of ``laps.warmup + laps.timed`` laps.

    Parameters
    ----------
    log
        The race; it stops at the first failed lap.
    objective
        The objective.
    laps
        Lap counts and the combination rule.

    Returns
    -------
    ``(J, failed, reason, failed_lap, terms, scores)``: the evaluation's
    value [s]; whether it failed; the first failure's reason; its lap index;
    the terms of the lap that set ``J`` (the worst timed lap, or the
    per-term mean of the timed laps for ``aggregate="mean"``); and the score
    of every lap driven. A race that ended before all laps were driven
    without a recorded failure fails with reason ``"unfinished"``.
    """
    scores: list[LapScore] = []
    for i in range(len(log.laps)):
        res = evaluate(log.lap_observation(i), objective)
        scores.append(LapScore(i, i >= laps.warmup, log.laps[i].lap_time, res.J, res.failed, res.reason,
                               dict(res.terms)))
    n_laps = laps.warmup + laps.timed
    first_fail = next((s for s in scores if s.failed), None)
    if first_fail is not None:
        return (float(objective.J_fail), True, first_fail.reason, first_fail.index, dict(first_fail.terms),
                tuple(scores))
    if len(scores) < n_laps:
        return float(objective.J_fail), True, "unfinished", len(scores), {}, tuple(scores)
    timed = [s for s in scores if s.timed][: laps.timed]
    if laps.aggregate == "max":
        worst = max(timed, key=lambda s: s.J)
        return float(worst.J), False, None, None, dict(worst.terms), tuple(scores)
    keys = [k for k in timed[0].terms if all(k in s.terms for s in timed)]
    terms = {k: float(np.mean([s.terms[k] for s in timed])) for k in keys}
    return float(np.mean([s.J for s in timed])), False, None, None, terms, tuple(scores)


@dataclass(frozen=True)
class EvaluationOutcome:
    """What one evaluation returns from its worker.

    Attributes
    ----------
    J
        Objective value [s] (``J_fail`` when failed).
    failed
        Whether the evaluation failed.
    status
        ``"ok"``, ``"failed"`` (a lap failed) or ``"error"`` (the closed loop
        raised; ``reason`` holds the exception).
    reason
        Failure reason, or ``None``.
    failed_lap
        Index of the lap that failed, or ``None``.
    terms
        Objective terms of the lap that set ``J``.
    laps
        Score of every lap driven.
    wall_time
        Wall time of the whole evaluation in the worker [s].
    compile_time
        Of which compiling the stage functions [s] (0 on a cache hit).
    load_time
        Of which loading the stage functions (compile included) [s].
    build_time
        Of which building the planner (QP structure) [s].
    race_time
        Of which the closed-loop race [s].
    worker
        ``host:pid`` (and thread, off the main thread) of the worker.
    versions
        Versions of Python and the numerical packages in the worker.
    """

    J: float
    failed: bool
    status: str
    reason: str | None
    failed_lap: int | None = None
    terms: dict[str, float] = field(default_factory=dict)
    laps: tuple[LapScore, ...] = ()
    wall_time: float = 0.0
    compile_time: float = 0.0
    load_time: float = 0.0
    build_time: float = 0.0
    race_time: float = 0.0
    worker: str = ""
    versions: dict[str, str] = field(default_factory=dict)


def package_versions() -> dict[str, str]:
    """Versions of Python and of vpbo's numerical dependencies."""
    out = {"python": sys.version.split()[0]}
    for name in _VERSION_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "unknown"
    return out


def worker_id() -> str:
    """``host:pid``, with the thread name appended off the main thread."""
    ident = f"{socket.gethostname()}:{os.getpid()}"
    thread = threading.current_thread()
    if thread is not threading.main_thread():
        ident += f":{thread.name}"
    return ident


@dataclass(frozen=True)
class TuningProblem:
    """A tuning problem resolved against a set-up: what one evaluation needs.

    Attributes
    ----------
    setup
        Track, reference line, limits and planner spec.
    space
        The search space.
    fixed
        Parameters not searched, ``(name, value)`` pairs.
    objective
        The objective, scaled to the track.
    race
        Closed-loop settings, with ``laps = warmup + timed``.
    laps
        Lap counts and the combination rule.
    simulator
        Plant settings.
    compile
        Use compiled stage functions.
    plants
        Further plants each evaluation races (see :attr:`TuningSettings.plants`).
    """

    setup: RaceSetup
    space: Space
    fixed: tuple[tuple[str, float], ...]
    objective: ObjectiveConfig
    race: RaceConfig
    laps: LapSettings
    simulator: SimConfig
    compile: bool = True
    plants: tuple[SimConfig, ...] = ()

    @classmethod
    def from_settings(cls, setup: RaceSetup, settings: TuningSettings) -> TuningProblem:
        """Resolve ``settings`` on ``setup``.

        Raises
        ------
        ConfigError
            The planner is not tunable, or the space reaches values a params
            file would reject.
        """
        if setup.controller not in ("vpmpcc", "mpcc"):
            raise ConfigError(f"only the planners vpmpcc and mpcc can be tuned, not {setup.controller!r}")
        d_ref = setup.reference_length
        space = settings.space.space(setup.controller, d_ref)
        fixed = tuple(sorted(settings.space.fixed_for(setup.controller).items()))
        limit = setup.limits.lap_time
        objective = settings.objective_config(limit, d_ref)
        rs = settings.race
        timeout = rs.lap_timeout if rs.lap_timeout is not None else rs.timeout_factor * limit
        race = RaceConfig(
            laps=settings.laps.warmup + settings.laps.timed,
            control_period=setup.spec.control_period,
            log_substeps=rs.log_substeps,
            lap_timeout=timeout,
            stall_speed=rs.stall_speed,
            stall_time=rs.stall_time,
        )
        problem = cls(setup, space, fixed, objective, race, settings.laps, settings.simulator, settings.compile,
                      settings.plants)
        problem._check_corners()
        return problem

    def _check_corners(self) -> None:
        for corner, label in ((self.space.bounds[:, 0], "lower"), (self.space.bounds[:, 1], "upper")):
            try:
                theta = self.theta(corner)
                check_theta_range(theta, "space")
            except ParamsError as exc:
                raise ConfigError(f"space: its {label} bounds give an invalid θ ({exc})") from None

    def theta(self, x: np.ndarray | Sequence[float]) -> Theta:
        """The planner's θ at a point ``x`` of the space, shape ``(d,)``.

        An integer ``N_p`` dimension is the horizon in stages; a continuous one
        is the paper's fraction θ₁ (``N_p = floor(θ₁ · D_ref)``).
        """
        values: dict[str, object] = dict(self.fixed)
        for dim, v in zip(self.space.dims, np.asarray(x, dtype=float)):
            values[dim.name] = float(v)
        if "N_p" in values:
            n_p = float(values["N_p"])  # type: ignore[arg-type]
            np_dim = next((d for d in self.space.dims if d.name == "N_p"), None)
            if np_dim is not None and not np_dim.integer:
                values["N_p"] = horizon_from_fraction(n_p, self.setup.reference_length)
            else:
                values["N_p"] = int(round(n_p))
        defaults = Theta()
        for name in THETA_NAMES:
            values.setdefault(name, getattr(defaults, name))
        return Theta.from_dict(values, "θ")

    def point(self, theta: Theta) -> np.ndarray:
        """The point of the space nearest to ``theta``, shape ``(d,)``: values
        clipped to the bounds, integer dimensions rounded onto their grid."""
        out = []
        for dim in self.space.dims:
            v = float(getattr(theta, dim.name))
            if dim.name == "N_p" and not dim.integer:
                v = (theta.N_p + 0.5) / self.setup.reference_length
            v = min(max(v, dim.low), dim.high)
            if dim.integer:
                v = dim.low + dim.step * round((v - dim.low) / dim.step)
                v = min(max(v, dim.low), dim.high)
            out.append(v)
        return np.array(out, dtype=float)

    def x_by_name(self, x: np.ndarray | Sequence[float]) -> dict[str, float]:
        """A point ``x`` of the space, shape ``(d,)``, as ``{dimension name: value}``: the
        coordinates unchanged, integer dimensions rounded to ``int``."""
        out: dict[str, float] = {}
        for dim, v in zip(self.space.dims, np.asarray(x, dtype=float)):
            out[dim.name] = int(round(v)) if dim.integer else float(v)
        return out


class Evaluator(Protocol):
    """Anything that evaluates a point of the space (picklable for process pools)."""

    def __call__(self, x: tuple[float, ...]) -> EvaluationOutcome: ...


@dataclass(frozen=True)
class ClosedLoopEvaluator:
    """Evaluate a point by racing the planner on the simulator.

    Parameters
    ----------
    problem
        The resolved problem; pickled to the workers with every task.
    """

    problem: TuningProblem

    def __call__(self, x: tuple[float, ...]) -> EvaluationOutcome:
        """Race θ(x) and score it; exceptions of the closed loop become ``status="error"``."""
        t0 = time.perf_counter()
        prob = self.problem
        setup = prob.setup
        theta = prob.theta(x)
        t_load = time.perf_counter()
        funcs = load_stage_functions(setup.spec.formulation, setup.spec.friction_aware, compile=prob.compile)
        t_build = time.perf_counter()
        planner = make_controller(setup, theta, funcs=funcs)
        t_race = time.perf_counter()
        try:
            log = run_race(planner, setup.simulator(prob.simulator), setup.track, setup.reference, prob.race)
        except Exception as exc:  # a numerical failure of one θ must not end a 200-evaluation run
            t_end = time.perf_counter()
            return EvaluationOutcome(
                J=float(prob.objective.J_fail), failed=True, status="error",
                reason=f"error: {type(exc).__name__}: {exc}"[:500],
                wall_time=t_end - t0, compile_time=funcs.compile_time, load_time=t_build - t_load,
                build_time=t_race - t_build, race_time=t_end - t_race, worker=worker_id(),
                versions=package_versions(),
            )
        t_score = time.perf_counter()
        J, failed, reason, failed_lap, terms, scores = score_race(log, prob.objective, prob.laps)
        status = "failed" if failed else "ok"
        for k, plant in enumerate(prob.plants, 1):
            if failed:
                break
            try:
                other = run_race(make_controller(setup, theta, funcs=funcs), setup.simulator(plant), setup.track,
                                 setup.reference, prob.race)
            except Exception as exc:  # as on the main plant: recorded, never raised
                J, failed, status = float(prob.objective.J_fail), True, "error"
                reason = f"error (plant {k}): {type(exc).__name__}: {exc}"[:500]
                break
            J_k, failed_k, reason_k, lap_k, terms_k, _ = score_race(other, prob.objective, prob.laps)
            if failed_k:
                J, failed, reason, failed_lap, terms = J_k, True, f"{reason_k} (plant {k})", lap_k, terms_k
                status = "failed"
            elif J_k > J:
                J, terms = J_k, terms_k
        t_end = time.perf_counter()
        return EvaluationOutcome(
            J=J, failed=failed, status=status, reason=reason, failed_lap=failed_lap,
            terms=terms, laps=scores, wall_time=t_end - t0, compile_time=funcs.compile_time,
            load_time=t_build - t_load, build_time=t_race - t_build, race_time=t_score - t_race,
            worker=worker_id(), versions=package_versions(),
        )


# ---------------------------------------------------------------------------
# Records and the log
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class EvaluationRecord:
    """One line of ``evaluations.jsonl``.

    Attributes
    ----------
    iteration
        1-based position in the log (the order the optimizer was told).
    asked
        1-based order in which the point was proposed (differs from
        ``iteration`` only with several evaluations in flight).
    x
        The point of the search space, by dimension name.
    theta
        The planner's θ, by name (``N_p`` in stages).
    J
        Objective value [s] (``J_fail`` when failed).
    failed
        Whether the evaluation failed.
    status
        ``"ok"``, ``"failed"`` or ``"error"``.
    reason
        Failure reason, or ``None``.
    failed_lap
        Lap index of the failure (0 is the first warm-up lap), or ``None``.
    lap_time
        Mean lap time of the timed laps [s]; ``None`` when failed.
    lap_times
        Lap time of every lap driven, warm-up first [s] (``None`` unfinished).
    terms
        Objective terms of the lap that set ``J``.
    laps
        Per-lap scores (:meth:`LapScore.to_json`).
    wall_time, compile_time, load_time, build_time, race_time
        Timings of the evaluation in its worker [s].
    worker
        Worker identity.
    seed
        The run's seed.
    settings_hash
        Hash of the run's settings, track and planner.
    versions
        Package versions in the worker.
    finished
        UTC time the record was written (ISO 8601).
    """

    iteration: int
    asked: int
    x: dict[str, float]
    theta: dict[str, float]
    J: float
    failed: bool
    status: str
    reason: str | None
    failed_lap: int | None
    lap_time: float | None
    lap_times: tuple[float | None, ...]
    terms: dict[str, float | None]
    laps: tuple[dict[str, Any], ...]
    wall_time: float
    compile_time: float
    load_time: float
    build_time: float
    race_time: float
    worker: str
    seed: int
    settings_hash: str
    versions: dict[str, str]
    finished: str

    def to_json(self) -> str:
        """The record as one JSON line (no trailing newline)."""
        return json.dumps(to_jsonable(asdict(self)), allow_nan=False, separators=(",", ":"))

    @classmethod
    def from_mapping(cls, data: Any, where: str) -> EvaluationRecord:
        """Validate a parsed log line.

        Raises
        ------
        LogError
            A missing or ill-typed field; the message starts with ``where``.
        """
        if not isinstance(data, dict):
            raise LogError(f"{where}: expected a JSON object")
        names = [f.name for f in fields(cls)]
        missing = [n for n in names if n not in data]
        if missing:
            raise LogError(f"{where}: missing field {missing[0]!r}")
        try:
            J = float(data["J"])
            if not math.isfinite(J):
                raise ValueError("J")
            x = {str(k): float(v) for k, v in dict(data["x"]).items()}
            theta = {str(k): float(v) for k, v in dict(data["theta"]).items()}
            lap_time = None if data["lap_time"] is None else float(data["lap_time"])
            lap_times = tuple(None if v is None else float(v) for v in data["lap_times"])
            values = dict(data)
            values.update(
                iteration=int(data["iteration"]), asked=int(data["asked"]), x=x, theta=theta, J=J,
                failed=bool(data["failed"]), status=str(data["status"]),
                reason=None if data["reason"] is None else str(data["reason"]),
                failed_lap=None if data["failed_lap"] is None else int(data["failed_lap"]),
                lap_time=lap_time, lap_times=lap_times, terms=dict(data["terms"]),
                laps=tuple(dict(v) for v in data["laps"]), seed=int(data["seed"]),
                versions={str(k): str(v) for k, v in dict(data["versions"]).items()},
                settings_hash=str(data["settings_hash"]), worker=str(data["worker"]),
                finished=str(data["finished"]),
            )
            for key in ("wall_time", "compile_time", "load_time", "build_time", "race_time"):
                values[key] = float(data[key])
            extra = sorted(set(values) - set(names))
            if extra:
                raise LogError(f"{where}: unknown field {extra[0]!r}")
            return cls(**values)
        except LogError:
            raise
        except (TypeError, ValueError, AttributeError) as exc:
            raise LogError(f"{where}: invalid record ({exc})") from None

    @property
    def ok(self) -> bool:
        """Whether the evaluation succeeded."""
        return not self.failed

    def __repr__(self) -> str:
        status = f"failed: {self.reason}" if self.failed else "ok"
        lap = "" if self.lap_time is None else f", lap {self.lap_time:.3f} s"
        theta = _theta_text(self.theta)
        return f"EvaluationRecord(iteration {self.iteration}: J {self.J:.3f}, {status}{lap}; θ {theta})"


@dataclass(frozen=True)
class LogContents:
    """A parsed evaluation log.

    Attributes
    ----------
    records
        The valid records, in file order.
    good_bytes
        Length of the valid prefix of the file [bytes].
    truncated_line
        1-based number of an unparseable last line that was dropped, or ``None``.
    """

    records: tuple[EvaluationRecord, ...]
    good_bytes: int
    truncated_line: int | None


def read_log(path: str | os.PathLike[str]) -> LogContents:
    """Read an evaluation log.

    Parameters
    ----------
    path
        The JSONL file.

    Returns
    -------
    The records; an unparseable last line (a write cut short by a crash) is
    dropped and reported in :attr:`LogContents.truncated_line`.

    Raises
    ------
    LogError
        The file cannot be read, or a line other than the last is not a
        valid record (the message names the file and the line number).
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        return LogContents((), 0, None)
    except OSError as exc:
        raise LogError(f"{p}: cannot read ({exc.strerror})") from None
    records: list[EvaluationRecord] = []
    pos = 0
    line_no = 0
    while pos < len(data):
        end = data.find(b"\n", pos)
        last = end < 0 or data[end + 1:].strip(b"\x00 \t\r\n") == b""
        chunk = data[pos:] if end < 0 else data[pos:end]
        line_no += 1
        where = f"{p}: line {line_no}"
        try:
            text = chunk.decode("utf-8")
            parsed = json.loads(text)
            record = EvaluationRecord.from_mapping(parsed, where)
        except (UnicodeDecodeError, json.JSONDecodeError, LogError) as exc:
            if last:
                return LogContents(tuple(records), pos, line_no)
            if isinstance(exc, LogError):
                raise
            raise LogError(f"{where}: not a valid JSON record") from None
        if record.iteration != len(records) + 1:
            raise LogError(f"{where}: iteration {record.iteration}, expected {len(records) + 1}")
        records.append(record)
        if end < 0:
            pos = len(data)
            break
        pos = end + 1
        if last:
            break
    return LogContents(tuple(records), pos if pos <= len(data) else len(data), None)


def _repair_tail(path: Path, good_bytes: int) -> None:
    """Cut ``path`` to its valid prefix and make it end with a newline."""
    with open(path, "r+b") as fh:
        size = fh.seek(0, os.SEEK_END)
        changed = False
        if good_bytes < size:
            fh.truncate(good_bytes)
            changed = True
        if good_bytes > 0:
            fh.seek(good_bytes - 1)
            if fh.read(1) != b"\n":
                fh.seek(0, os.SEEK_END)
                fh.write(b"\n")
                changed = True
        if changed:
            fh.flush()
            os.fsync(fh.fileno())


class _LogWriter:
    """Appends records to the log with flush + fsync, holding an advisory lock."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fh = open(path, "ab")
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not on POSIX
            return
        try:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._fh.close()
            raise LogError(f"{path}: another process is writing this log") from None

    def append(self, record: EvaluationRecord) -> None:
        self._fh.write(record.to_json().encode("utf-8") + b"\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()


# ---------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------


def _best_index(history: Sequence[EvaluationRecord]) -> int | None:
    best: int | None = None
    for i, r in enumerate(history):
        if r.ok and (best is None or r.J < history[best].J):
            best = i
    return best


@dataclass(frozen=True)
class TuningResult:
    """The outcome of a tuning run.

    Attributes
    ----------
    track
        Track name.
    planner
        ``"vpmpcc"`` or ``"mpcc"``.
    objective
        Objective kind.
    history
        Every evaluation, in log order.
    wall_time
        Wall time of this session of the run [s].
    session_evaluations
        Evaluations done in this session [-].
    out_dir
        The study's directory, or ``None``.
    """

    track: str
    planner: str
    objective: str
    history: tuple[EvaluationRecord, ...]
    wall_time: float = 0.0
    session_evaluations: int = 0
    out_dir: Path | None = None

    @property
    def J(self) -> np.ndarray:
        """Objective values in log order, shape ``(n,)`` [s]."""
        return np.array([r.J for r in self.history], dtype=float)

    @property
    def failed(self) -> np.ndarray:
        """Failure flags in log order, shape ``(n,)``."""
        return np.array([r.failed for r in self.history], dtype=bool)

    @property
    def best(self) -> EvaluationRecord | None:
        """The successful evaluation with the lowest ``J`` (the first on ties)."""
        i = _best_index(self.history)
        return None if i is None else self.history[i]

    @property
    def best_params(self) -> ParamsFile | None:
        """:attr:`best` as the params file ``vpbo race --params`` reads."""
        best = self.best
        if best is None:
            return None
        return params_file(best, self.planner, self.track, self.objective)

    @property
    def convergence_iteration(self) -> int:
        """Last iteration at which the best successful ``J`` improved (0 if none succeeded)."""
        y = np.where(self.failed, np.inf, self.J)
        return convergence_iteration(y)

    def summary(self) -> dict[str, Any]:
        """Run summary as plain JSON-ready types (the content of ``summary.json``)."""
        hist = self.history
        best = self.best
        reasons: dict[str, int] = {}
        for r in hist:
            if r.failed:
                key = r.reason.split(":")[0] if r.reason else "unknown"
                reasons[key] = reasons.get(key, 0) + 1
        eval_time = float(sum(r.wall_time for r in hist))
        compile_time = float(sum(r.compile_time for r in hist))
        walls = [r.wall_time for r in hist]
        return to_jsonable({
            "track": self.track,
            "planner": self.planner,
            "objective": self.objective,
            "evaluations": len(hist),
            "successful": sum(1 for r in hist if r.ok),
            "failures": dict(sorted(reasons.items())),
            "best": None if best is None else {
                "iteration": best.iteration, "J": best.J, "theta": best.theta, "lap_time": best.lap_time,
                "lap_times": list(best.lap_times),
            },
            "convergence_iteration": self.convergence_iteration,
            "compile_time": compile_time,
            "evaluation_time": eval_time,
            "compile_share": compile_time / eval_time if eval_time > 0 else 0.0,
            "median_evaluation_time": float(np.median(walls)) if walls else None,
            "session_wall_time": self.wall_time,
            "session_evaluations": self.session_evaluations,
            "seed": hist[0].seed if hist else None,
        })

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> TuningResult:
        """Read a study's directory (``settings.json`` and ``evaluations.jsonl``) without opening the study.

        Parameters
        ----------
        directory
            The ``out_dir`` of a run; it may be finished, interrupted or
            still running.

        Returns
        -------
        TuningResult
            Every evaluation in the log; ``wall_time`` and
            ``session_evaluations`` are 0. An unparseable last line is
            dropped with a :class:`TuningLogWarning`.

        Raises
        ------
        LogError
            No readable ``settings.json``, or a corrupt log.
        """
        out = Path(directory)
        path = out / SETTINGS_NAME
        try:
            stored = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise LogError(f"{path}: not found; {out} is not a tuning run's directory") from None
        except (OSError, ValueError):
            raise LogError(f"{path}: not a valid settings file") from None
        if not isinstance(stored, dict) or not isinstance(stored.get("settings"), dict):
            raise LogError(f"{path}: not a valid settings file")
        objective = stored["settings"].get("objective") or {}
        contents = read_log(out / LOG_NAME)
        if contents.truncated_line is not None:
            warnings.warn(f"{out / LOG_NAME}: line {contents.truncated_line} is incomplete and was skipped",
                          TuningLogWarning, stacklevel=2)
        return cls(str(stored.get("track", "")), str(stored.get("planner", "")),
                   str(objective.get("kind", "ofr")), contents.records, out_dir=out)

    def __repr__(self) -> str:
        s = self.summary()
        text = (f"TuningResult({self.planner} on {self.track!r}, {self.objective}: {s['evaluations']} evaluations, "
                f"{s['successful']} successful")
        best = s["best"]
        if best is None:
            return text + ", none successful)"
        lap = "" if best["lap_time"] is None else f", lap {best['lap_time']:.3f} s"
        return (text + f"; best J {best['J']:.3f} at iteration {best['iteration']}{lap}; "
                f"converged at iteration {s['convergence_iteration']})")

    def _repr_html_(self) -> str:
        return _result_html(self, f"TuningResult: {self.planner} on {self.track}, objective {self.objective}")

    def plot(self, ax: Axes | None = None, *, title: str | None = None) -> Axes:
        """Draw the convergence: ``J`` per evaluation and the best successful ``J`` so far.

        Parameters
        ----------
        ax
            Axes to draw onto; a new pyplot figure when ``None``.
        title
            Axes title; by default planner, track and objective.

        Returns
        -------
        matplotlib.axes.Axes
            Iteration (1-based) against ``J`` [s]
            (:func:`vpbo.viz.tuning.plot_convergence`).
        """
        from vpbo._format import axes_for
        from vpbo.viz.tuning import plot_convergence

        if title is None:
            title = f"{self.planner} on {self.track}, objective {self.objective}"
        return plot_convergence(self.J, self.failed, axes_for(ax, (7.0, 4.2)), title)


def _theta_text(theta: Mapping[str, float]) -> str:
    """θ as ``name=value`` pairs (integers as they are, the rest with 4 significant digits)."""
    return " ".join(f"{k}={v}" if isinstance(v, int) else f"{k}={v:.4g}" for k, v in theta.items())


def _result_html(result: TuningResult, title: str) -> str:
    """HTML summary table of ``result`` under ``title``."""
    from vpbo._format import fmt, html_table

    s = result.summary()
    fails = ", ".join(f"{k} {v}" for k, v in s["failures"].items())
    counts = f"{s['evaluations']} ({s['successful']} successful" + (f"; failed: {fails})" if fails else ")")
    rows: list[tuple[str, object]] = [("evaluations", counts)]
    best = s["best"]
    if best is not None:
        rows += [
            ("best J", f"{fmt(best['J'], 4, 's')} (iteration {best['iteration']})"),
            ("best lap time", f"{fmt(best['lap_time'], 3, 's')} (mean of the timed laps)"),
            ("best θ", _theta_text(best["theta"])),
            ("convergence iteration", s["convergence_iteration"]),
        ]
    rows += [
        ("median evaluation", fmt(s["median_evaluation_time"], 2, "s")),
        ("compile share", f"{100.0 * s['compile_share']:.2f} %"),
    ]
    return html_table(title, rows)


def params_file(record: EvaluationRecord, planner: str, track: str, objective: str) -> ParamsFile:
    """The params file (``best.json``) of an evaluation of a ``planner`` tuned on ``track`` with ``objective``."""
    theta = Theta.from_dict(dict(record.theta), "best θ")
    info = {
        "source": "vpbo tune",
        "objective": objective,
        "J": record.J,
        "lap_time": record.lap_time,
        "lap_times": list(record.lap_times),
        "iteration": record.iteration,
        "seed": record.seed,
        "settings_hash": record.settings_hash,
        "versions": record.versions,
    }
    return ParamsFile(planner=planner, theta=theta, track=track, info=to_jsonable(info))


# ---------------------------------------------------------------------------
# The study
# ---------------------------------------------------------------------------


class _InlineExecutor(cf.Executor):
    """Runs each task in the calling thread at submission."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future[Any]:
        fut: cf.Future[Any] = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except Exception as exc:
            fut.set_exception(exc)
        return fut


def process_pool(workers: int) -> cf.ProcessPoolExecutor:
    """A process pool of ``workers`` processes started by forkserver (else spawn)."""
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
    return cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx)


def _settings_digest(track: str, planner: str, settings: Mapping[str, Any]) -> str:
    body = json.dumps({"track": track, "planner": planner, "settings": settings}, sort_keys=True)
    return hashlib.sha256(body.encode()).hexdigest()[:16]


def _first_difference(a: Any, b: Any, prefix: str = "") -> str | None:
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        for key in sorted(set(a) | set(b)):
            where = f"{prefix}.{key}" if prefix else str(key)
            if key not in a or key not in b:
                return where
            diff = _first_difference(a[key], b[key], where)
            if diff is not None:
                return diff
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return prefix
        for i, (u, v) in enumerate(zip(a, b)):
            diff = _first_difference(u, v, f"{prefix}[{i}]")
            if diff is not None:
                return diff
        return None
    return None if a == b else prefix


def _lookup(data: Any, path: str) -> Any:
    cur = data
    for part in path.replace("[", ".[").split("."):
        if not part:
            continue
        try:
            cur = cur[int(part[1:-1])] if part.startswith("[") else cur[part]
        except (KeyError, IndexError, TypeError, ValueError):
            return "<absent>"
    return cur


class TuningStudy:
    """A tuning run: optimizer, log, best parameters and summary.

    Parameters
    ----------
    setup
        The racing set-up (track, planner, reference line).
    settings
        The run's settings.
    out_dir
        Directory of the run's files; ``None`` keeps everything in memory.
    resume
        Continue the log in ``out_dir`` (its settings must match). Without
        it, an existing log is an error.
    evaluator
        Evaluates a point (default :class:`ClosedLoopEvaluator`); must be
        picklable for process pools.
    on_warning
        Receives warnings about the log (default: :func:`warnings.warn` with
        :class:`TuningLogWarning`).

    Raises
    ------
    LogError
        An existing log without ``resume``, a corrupt log, or a log written
        with other settings.
    """

    def __init__(
        self,
        setup: RaceSetup,
        settings: TuningSettings = TuningSettings(),
        out_dir: str | os.PathLike[str] | None = None,
        *,
        resume: bool = False,
        evaluator: Evaluator | None = None,
        on_warning: Callable[[str], None] | None = None,
    ) -> None:
        if setup.options != settings.setup:
            raise ConfigError(
                "the set-up was built with other options than the settings' setup section "
                f"({setup.options} against {settings.setup}); build it with "
                "make_setup(track, planner, options=settings.setup)"
            )
        self.setup = setup
        self.problem = TuningProblem.from_settings(setup, settings)
        self.settings = settings
        self.track_name = setup.track.name
        self.planner = setup.controller
        self._settings_map = {
            "track": self.track_name, "planner": self.planner, "settings": settings.to_mapping(),
        }
        optimizer_config = settings.optimizer
        if settings.start_from_default:
            x0 = self.problem.point(default_params(setup.controller).theta)
            pts = (tuple(float(v) for v in x0),) + optimizer_config.initial_points
            optimizer_config = replace(optimizer_config, initial_points=pts)
        self.evaluator: Evaluator = evaluator if evaluator is not None else ClosedLoopEvaluator(self.problem)
        self._warn = on_warning or (lambda msg: warnings.warn(msg, TuningLogWarning, stacklevel=3))
        self.settings_hash = _settings_digest(self.track_name, self.planner, self._settings_map["settings"])
        self.out_dir = None if out_dir is None else Path(out_dir)
        self._history: list[EvaluationRecord] = []
        self._writer: _LogWriter | None = None
        self._asked = 0
        self._session_wall = 0.0
        self._session_evals = 0
        if self.out_dir is not None:
            self._open_dir(resume)
        self.optimizer = BayesianOptimizer.from_observations(
            self.problem.space, optimizer_config,
            [self._x_vector(r) for r in self._history], [r.J for r in self._history],
            [r.failed for r in self._history],
        )
        self._asked = max((r.asked for r in self._history), default=0)

    # -- files -------------------------------------------------------------

    @property
    def log_path(self) -> Path | None:
        """Path of ``evaluations.jsonl``, or ``None`` in memory."""
        return None if self.out_dir is None else self.out_dir / LOG_NAME

    def _open_dir(self, resume: bool) -> None:
        assert self.out_dir is not None
        out = self.out_dir
        log = out / LOG_NAME
        if out.exists() and not out.is_dir():
            raise LogError(f"{out}: exists and is not a directory")
        out.mkdir(parents=True, exist_ok=True)
        if log.exists() and not resume:
            raise LogError(
                f"{log} already exists; pass --resume to continue that run, or choose another --out"
            )
        if resume and log.exists():
            self._check_settings(out / SETTINGS_NAME, log)
            contents = read_log(log)
            for r in contents.records:
                self._check_record(r, log)
            if contents.truncated_line is not None:
                self._warn(
                    f"{log}: line {contents.truncated_line} is incomplete (an interrupted write); "
                    "it is dropped and will be overwritten"
                )
            _repair_tail(log, contents.good_bytes)
            self._history = list(contents.records)
        else:
            try:
                with open(log, "xb"):
                    pass
            except FileExistsError:
                raise LogError(f"{log} already exists; pass --resume to continue that run") from None
            for name in (BEST_NAME, SUMMARY_NAME, FIGURE_NAME):
                with contextlib.suppress(FileNotFoundError):
                    (out / name).unlink()
        atomic_write_text(out / SETTINGS_NAME, json.dumps(
            to_jsonable({**self._settings_map, "settings_hash": self.settings_hash}), indent=2) + "\n")
        self._writer = _LogWriter(log)
        best = _best_index(self._history)
        if best is not None:
            self._write_best(self._history[best])

    def _check_settings(self, path: Path, log: Path) -> None:
        if path.exists():
            try:
                stored = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                raise LogError(f"{path}: not a valid settings file") from None
            stored = {k: stored.get(k) for k in ("track", "planner", "settings")}
            diff = _first_difference(stored, to_jsonable(self._settings_map))
            if diff is not None:
                raise LogError(
                    f"{log}: the run was started with {diff} = {json.dumps(_lookup(stored, diff))}, now "
                    f"{json.dumps(_lookup(to_jsonable(self._settings_map), diff))}; resume with the original options"
                )

    def _check_record(self, r: EvaluationRecord, log: Path) -> None:
        where = f"{log}: line {r.iteration}"
        if r.settings_hash != self.settings_hash:
            raise LogError(f"{where}: written with other settings (hash {r.settings_hash}, now "
                           f"{self.settings_hash}); resume with the original options")
        names = self.problem.space.names
        if tuple(r.x) != names:
            raise LogError(f"{where}: parameters {', '.join(r.x)} do not match the space ({', '.join(names)})")
        try:
            self.problem.space.validate(self._x_vector(r))
        except ParamsError as exc:
            raise LogError(f"{where}: {exc}") from None

    def _x_vector(self, r: EvaluationRecord) -> np.ndarray:
        return np.array([r.x[n] for n in self.problem.space.names], dtype=float)

    def _write_best(self, record: EvaluationRecord) -> None:
        if self.out_dir is not None:
            params_file(record, self.planner, self.track_name, self.settings.objective_kind).save(
                self.out_dir / BEST_NAME
            )

    def write_outputs(self) -> None:
        """Write ``summary.json`` and ``convergence.png`` (nothing in memory)."""
        if self.out_dir is None:
            return
        result = self.result()
        atomic_write_text(self.out_dir / SUMMARY_NAME, json.dumps(result.summary(), indent=2) + "\n")
        if result.history:
            from vpbo.viz.tuning import save_convergence_figure

            save_convergence_figure(result, self.out_dir / FIGURE_NAME)

    def close(self) -> None:
        """Release the log file."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self) -> TuningStudy:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        best = self.best
        where = "in memory" if self.out_dir is None else str(self.out_dir)
        text = (f"TuningStudy({self.planner} on {self.track_name!r}, {self.settings.objective_kind}: "
                f"{self.n_evaluations} evaluations")
        if best is not None:
            text += f", best J {best.J:.3f} at iteration {best.iteration}"
        return text + f"; {where})"

    def _repr_html_(self) -> str:
        where = "in memory" if self.out_dir is None else str(self.out_dir)
        return _result_html(self.result(), f"TuningStudy: {self.planner} on {self.track_name}, "
                                           f"objective {self.settings.objective_kind} ({where})")

    def plot(self, ax: Axes | None = None, *, title: str | None = None) -> Axes:
        """Draw the convergence of the run so far (see :meth:`TuningResult.plot`).

        Parameters
        ----------
        ax
            Axes to draw onto; a new pyplot figure when ``None``.
        title
            Axes title; by default planner, track and objective.

        Returns
        -------
        matplotlib.axes.Axes
        """
        return self.result().plot(ax, title=title)

    # -- state -------------------------------------------------------------

    @property
    def history(self) -> tuple[EvaluationRecord, ...]:
        """Every evaluation so far, in log order."""
        return tuple(self._history)

    @property
    def n_evaluations(self) -> int:
        """Number of finished evaluations."""
        return len(self._history)

    @property
    def best(self) -> EvaluationRecord | None:
        """The best successful evaluation so far."""
        i = _best_index(self._history)
        return None if i is None else self._history[i]

    def result(self) -> TuningResult:
        """The run so far as a :class:`TuningResult`."""
        return TuningResult(
            self.track_name, self.planner, self.settings.objective_kind, tuple(self._history),
            self._session_wall, self._session_evals, self.out_dir,
        )

    # -- the loop ----------------------------------------------------------

    def _record(self, asked: int, x: np.ndarray, outcome: EvaluationOutcome) -> EvaluationRecord:
        timed = [s for s in outcome.laps if s.timed]
        lap_time = None
        if not outcome.failed and timed:
            lap_time = float(np.mean([s.lap_time for s in timed]))
        theta = self.problem.theta(x)
        record = EvaluationRecord(
            iteration=len(self._history) + 1, asked=asked, x=self.problem.x_by_name(x),
            theta=theta.as_dict(), J=float(outcome.J), failed=bool(outcome.failed), status=outcome.status,
            reason=outcome.reason, failed_lap=outcome.failed_lap, lap_time=lap_time,
            lap_times=tuple(s.lap_time if math.isfinite(s.lap_time) else None for s in outcome.laps),
            terms=to_jsonable(outcome.terms), laps=tuple(s.to_json() for s in outcome.laps),
            wall_time=outcome.wall_time, compile_time=outcome.compile_time, load_time=outcome.load_time,
            build_time=outcome.build_time, race_time=outcome.race_time, worker=outcome.worker,
            seed=self.settings.optimizer.seed, settings_hash=self.settings_hash, versions=dict(outcome.versions),
            finished=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        )
        return record

    def _accept(self, record: EvaluationRecord, x: np.ndarray) -> bool:
        previous = self.best
        self.optimizer.tell(x, record.J, record.failed)
        if self._writer is not None:
            self._writer.append(record)
        self._history.append(record)
        improved = record.ok and (previous is None or record.J < previous.J)
        if improved:
            self._write_best(record)
        return improved

    def run(
        self,
        iterations: int,
        executor: cf.Executor | None = None,
        max_in_flight: int | None = None,
        callback: Callable[[EvaluationRecord, TuningStudy], None] | None = None,
    ) -> TuningResult:
        """Evaluate until the log holds ``iterations`` evaluations.

        Parameters
        ----------
        iterations
            Total number of evaluations of the run (those already in a resumed
            log count).
        executor
            Where evaluations run; ``None`` runs them one by one in this
            process. The caller owns the executor.
        max_in_flight
            Evaluations running at once (default: the executor's
            ``_max_workers`` if it has one, else 1).
        callback
            Called after every evaluation with its record and the study.

        Returns
        -------
        The run so far (also after an interruption, the exception re-raised).
        """
        if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 0:
            raise ConfigError(f"iterations must be an integer >= 0, got {iterations!r}")
        ex: cf.Executor = executor if executor is not None else _InlineExecutor()
        limit = max_in_flight if max_in_flight is not None else int(getattr(ex, "_max_workers", 1) or 1)
        if limit < 1:
            raise ConfigError(f"max_in_flight must be >= 1, got {limit}")
        t0 = time.perf_counter()
        pending: dict[cf.Future[EvaluationOutcome], tuple[int, np.ndarray]] = {}
        finished = False
        try:
            while True:
                while len(pending) < limit and len(self._history) + len(pending) < iterations:
                    (x,) = self.optimizer.ask(1)
                    self._asked += 1
                    fut = ex.submit(self.evaluator, tuple(float(v) for v in x))
                    pending[fut] = (self._asked, x)
                if not pending:
                    break
                done, _ = cf.wait(list(pending), return_when=cf.FIRST_COMPLETED)
                for fut in sorted(done, key=lambda f: pending[f][0]):
                    asked, x = pending.pop(fut)
                    try:
                        outcome = fut.result()
                    except BrokenProcessPool as exc:
                        raise VpboError(
                            f"a worker process died ({exc}); the log holds {len(self._history)} evaluations, "
                            "continue with --resume"
                        ) from None
                    record = self._record(asked, x, outcome)
                    self._accept(record, x)
                    self._session_evals += 1
                    if callback is not None:
                        callback(record, self)
            finished = True
        finally:
            for fut in pending:
                fut.cancel()
            self.optimizer.forget_pending()
            self._session_wall += time.perf_counter() - t0
            if finished:
                self.write_outputs()
            else:
                with contextlib.suppress(Exception):
                    self.write_outputs()
        return self.result()


def run_tuning(
    setup_or_track: RaceSetup | Track | str | os.PathLike[str],
    settings: TuningSettings = TuningSettings(),
    *,
    planner: str = "vpmpcc",
    iterations: int = 200,
    out_dir: str | os.PathLike[str] | None = None,
    resume: bool = False,
    workers: int = 1,
    executor: cf.Executor | None = None,
    max_in_flight: int | None = None,
    callback: Callable[[EvaluationRecord, TuningStudy], None] | None = None,
) -> TuningResult:
    """Tune a planner in closed loop (the library form of ``vpbo tune``).

    Parameters
    ----------
    setup_or_track
        A :class:`~vpbo.race.scenario.RaceSetup`, a :class:`~vpbo.track.Track`, or a
        track name or file (the standard set-up of ``planner`` is built).
    settings
        The run's settings.
    planner
        ``"vpmpcc"`` or ``"mpcc"`` when a track is given.
    iterations
        Total evaluations.
    out_dir
        Directory for the log and the other files; ``None`` keeps the run in
        memory.
    resume
        Continue the log in ``out_dir``.
    workers
        Size of a process pool started here when no ``executor`` is given
        (1 evaluates in this process).
    executor
        An executor owned by the caller (e.g. ``distributed.Client(...).get_executor()``).
    max_in_flight
        Evaluations running at once (default ``workers``, or the executor's size).
    callback
        Called after every evaluation.

    Returns
    -------
    The history, the best parameters (:attr:`TuningResult.best_params`) and
    :meth:`TuningResult.summary`.

    Examples
    --------
    >>> result = run_tuning("four_corners", iterations=20, out_dir="tune-out")  # doctest: +SKIP
    >>> result.best_params.save("best.json")  # doctest: +SKIP
    """
    if isinstance(setup_or_track, RaceSetup):
        setup = setup_or_track
    else:
        track = setup_or_track if isinstance(setup_or_track, Track) else load_track(setup_or_track)
        setup = make_setup(track, planner, options=settings.setup)
    with TuningStudy(setup, settings, out_dir, resume=resume) as study:
        if executor is not None or workers <= 1:
            return study.run(iterations, executor, max_in_flight, callback)
        with process_pool(workers) as pool:
            return study.run(iterations, pool, max_in_flight or workers, callback)
