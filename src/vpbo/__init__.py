"""vpbo: velocity-prediction MPCC racing planner tuned by Bayesian optimization.

An open implementation of the VPBO-RF framework: a local trajectory planner
with velocity prediction (VPMPCC) built in CasADi and generated to C, a
dynamic single-track simulator, the racing objective OFR and a Gaussian
process Bayesian optimizer that tunes the planner in closed loop.

The pipeline in a notebook::

    import vpbo
    track = vpbo.load_track("four_corners")
    setup = vpbo.make_setup(track, "vpmpcc")          # reference line, RVP, limits
    planner = vpbo.make_controller(setup, vpbo.default_params("vpmpcc").theta)
    log = vpbo.run_race(planner, setup.simulator(), track, setup.reference, vpbo.RaceConfig(laps=3))
    log.summary()
"""

from __future__ import annotations

from .controller import Command, Controller, ControlOutput, Observation
from .errors import ConfigError, ParamsError, TrackError, VpboError
from .params import ParamsFile, default_params
from .planner import PlannerSpec, Theta, build_planner
from .race import RaceConfig, RaceLog, run_race
from .raceline import Raceline, compute_raceline
from .setup import RaceSetup, SetupOptions, make_controller, make_setup
from .simulator import SimConfig, Simulator
from .track import Track, builtin_track_names, load_track
from .vehicle import VehicleParams

__version__ = "0.1.0"

__all__ = [
    "Command", "ConfigError", "ControlOutput", "Controller", "Observation", "ParamsError", "ParamsFile",
    "PlannerSpec", "RaceConfig", "RaceLog", "RaceSetup", "Raceline", "SetupOptions", "SimConfig",
    "Simulator", "Theta", "Track", "TrackError", "VehicleParams", "VpboError", "__version__",
    "build_planner", "builtin_track_names", "compute_raceline", "default_params", "load_track",
    "make_controller", "make_setup", "run_race",
]
