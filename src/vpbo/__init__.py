"""vpbo: velocity-prediction MPCC racing planner tuned by Bayesian optimization.

An open implementation of the VPBO-RF framework: a local trajectory planner
with velocity prediction (VPMPCC) built in CasADi and generated to C, a
dynamic single-track simulator, the racing objective OFR and a Gaussian
process Bayesian optimizer that tunes the planner in closed loop.
"""

from __future__ import annotations

from .errors import ConfigError, ParamsError, TrackError, VpboError
from .vehicle import VehicleParams

__version__ = "0.1.0"

__all__ = ["ConfigError", "ParamsError", "TrackError", "VehicleParams", "VpboError", "__version__"]
