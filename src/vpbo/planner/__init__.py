"""VPMPCC and MPCC planners: OCP description, code generation, solvers, runtime."""

from vpbo.planner.codegen import StageFunctions, cache_dir, find_compiler, load_stage_functions
from vpbo.planner.mpcc import MpccPlanner, PlannerStats, build_planner
from vpbo.planner.spec import PlannerSpec
from vpbo.planner.theta import THETA_LOWER, THETA_NAMES, THETA_UPPER, Theta, horizon_from_fraction

__all__ = [
    "THETA_LOWER", "THETA_NAMES", "THETA_UPPER", "MpccPlanner", "PlannerSpec", "PlannerStats",
    "StageFunctions", "Theta", "build_planner", "cache_dir", "find_compiler", "horizon_from_fraction",
    "load_stage_functions",
]
