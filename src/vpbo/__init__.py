"""vpbo: velocity-prediction MPCC racing planner tuned by Bayesian optimization.

An open implementation of the VPBO-RF framework: a local trajectory planner
with velocity prediction (VPMPCC) built in CasADi and generated to C, a
dynamic single-track simulator, the racing objective OFR and a Gaussian
process Bayesian optimizer that tunes the planner in closed loop.

The pipeline in a notebook (``examples/quickstart.ipynb`` goes further):

>>> import vpbo
>>> track = vpbo.load_track("four_corners")              # Track; track.plot() draws it
>>> setup = vpbo.make_setup(track, "vpmpcc")             # reference line, RVP, vehicle limits
>>> round(setup.limits.lap_time, 2)                      # the "vehicle limits" row [s]
7.85
>>> planner = vpbo.make_controller(setup, vpbo.default_params("vpmpcc").theta)
>>> log = vpbo.run_race(planner, setup.make_simulator(), track, setup.reference,
...                     vpbo.RaceConfig(laps=2))
>>> [lap.completed for lap in log.laps]                  # log.plot(track=track) draws the race
[True, True]
>>> 8.0 < log.laps[1].lap_time < 9.0                     # a flying lap [s]
True
>>> objective = vpbo.ObjectiveConfig.for_track(setup.limits.lap_time, setup.reference_length)
>>> result = vpbo.evaluate_lap(log.lap_observation(1), objective)   # OFR, eqs. 7-10
>>> result.failed
False

Tuning writes its files into a directory: ``vpbo.run_tuning(setup, vpbo.TuningSettings(),
vpbo.RunOptions(iterations=20, out_dir="tune-out"))`` returns a :class:`TuningResult` (``result.plot()`` draws
the best J over the iterations).

Public API
----------
Tracks and reference lines
    :func:`load_track`, :func:`builtin_track_names`, :class:`Track`,
    :func:`compute_raceline`, :class:`Raceline`.
Set-up and planners
    :func:`make_setup`, :class:`RaceSetup`, :class:`SetupOptions`,
    :func:`make_controller`, :func:`build_planner`, :class:`PlannerSpec`,
    :class:`Theta`, :func:`default_params`, :class:`ParamsFile`,
    :class:`VehicleParams`, the controller protocol (:class:`Controller`,
    :class:`Observation`, :class:`Command`, :class:`ControlOutput`).
Racing
    :func:`run_race`, :class:`RaceConfig`, :class:`RaceLog`,
    :class:`LapResult`, :class:`Simulator`, :class:`SimConfig`.
Objective
    :class:`ObjectiveConfig`, :class:`LapObservation`,
    :func:`evaluate_lap` (:func:`vpbo.objective.evaluate`),
    :class:`ObjectiveResult`, :func:`score_race` (the laps of one tuning
    evaluation combined).
Tuning
    :func:`run_tuning`, :class:`TuningSettings` (with :class:`LapSettings`,
    :class:`RaceSettings`, :class:`SpaceSettings`), :class:`TuningStudy`,
    :class:`TuningResult` (:meth:`TuningResult.load` reads a run's
    directory), :class:`EvaluationRecord`.
Optimizer
    :class:`BayesianOptimizer` (ask/tell), :class:`OptimizerConfig`,
    :class:`Space`, :class:`Dimension`.
Errors
    :class:`VpboError` and its subclasses :class:`ConfigError`,
    :class:`ParamsError`, :class:`TrackError`, :class:`LogError`.

The tuning and optimizer names are imported on first use, so that
``import vpbo`` does not load scikit-learn; no name here loads matplotlib
until something is plotted.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from vpbo.control import Command, Controller, ControlOutput, Observation
from vpbo.errors import ConfigError, LogError, ParamsError, TrackError, VpboError, show
from vpbo.objective import LapObservation, ObjectiveConfig, ObjectiveResult
from vpbo.objective import evaluate as evaluate_lap
from vpbo.planner import PlannerSpec, Theta, build_planner
from vpbo.planner.theta import ParamsFile, default_params
from vpbo.race import LapResult, RaceConfig, RaceLog, RaceSetup, SetupOptions, make_controller, make_setup, run_race
from vpbo.raceline import Raceline, compute_raceline
from vpbo.sim import SimConfig, Simulator
from vpbo.track import Track, builtin_track_names, load_track
from vpbo.vehicle import VehicleParams

if TYPE_CHECKING:
    from vpbo.bo import BayesianOptimizer, Dimension, OptimizerConfig, Space
    from vpbo.tuning import (
        EvaluationRecord,
        LapSettings,
        RaceSettings,
        RunOptions,
        SpaceSettings,
        TuningResult,
        TuningSettings,
        TuningStudy,
        run_tuning,
        score_race,
    )

__version__ = "0.4.0"

_LAZY: dict[str, str] = {
    **{name: "vpbo.tuning" for name in (
        "EvaluationRecord", "LapSettings", "RaceSettings", "RunOptions", "SpaceSettings", "TuningResult",
        "TuningSettings",
        "TuningStudy", "run_tuning", "score_race",
    )},
    **{name: "vpbo.bo" for name in ("BayesianOptimizer", "Dimension", "OptimizerConfig", "Space")},
}
"""Public names imported from their module on first access."""

__all__ = [
    "BayesianOptimizer", "Command", "ConfigError", "ControlOutput", "Controller", "Dimension",
    "EvaluationRecord", "LapObservation", "LapResult", "LapSettings", "LogError", "Observation",
    "ObjectiveConfig", "ObjectiveResult", "OptimizerConfig", "ParamsError", "ParamsFile", "PlannerSpec",
    "RaceConfig", "RaceLog", "RaceSettings", "RaceSetup", "Raceline", "RunOptions", "SetupOptions", "SimConfig",
    "Simulator", "Space", "SpaceSettings", "Theta", "Track", "TrackError", "TuningResult", "TuningSettings",
    "TuningStudy", "VehicleParams", "VpboError", "__version__", "build_planner", "builtin_track_names",
    "compute_raceline", "default_params", "evaluate_lap", "load_track", "make_controller", "make_setup", "run_race",
    "run_tuning", "score_race",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {show(__name__)} has no attribute {show(name)}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
