"""vpbo.tuning: tuning a planner's θ by Bayesian optimization in closed loop with the simulator.

Modules: :mod:`~vpbo.tuning.settings` (the settings schema),
:mod:`~vpbo.tuning.scoring` (lap scores and ``J``), :mod:`~vpbo.tuning.problem`
(the search space and the θ ↔ x mapping), :mod:`~vpbo.tuning.evaluation`
(one evaluation in a worker), :mod:`~vpbo.tuning.log` (the evaluation log),
:mod:`~vpbo.tuning.result` (the result of a run), :mod:`~vpbo.tuning.executors`
(where evaluations run), :mod:`~vpbo.tuning.study` (the loop),
:mod:`~vpbo.tuning.validation` (the long-race validation),
:mod:`~vpbo.tuning.run` (:func:`run_tuning`, a whole run), :mod:`~vpbo.tuning.laplog`
(the lap logs of a real car, scored as a race) and :mod:`~vpbo.tuning.car` (:class:`CarRun`,
tuning on the car by ask and tell); :mod:`~vpbo.tuning.scenario` (the opponent scenarios of a config)
and :mod:`~vpbo.tuning.headtohead` (θ raced and scored against one).
"""

from vpbo.tuning.car import CarRun, Proposal
from vpbo.tuning.evaluation import ClosedLoopEvaluator, EvaluationOutcome, Evaluator, package_versions, worker_id
from vpbo.tuning.executors import process_pool
from vpbo.tuning.laplog import LAP_LOG_COLUMNS, LapLog, read_lap_log, score_lap_log, write_lap_log
from vpbo.tuning.log import LOG_NAME, EvaluationRecord, LogContents, TuningLogWarning, read_log
from vpbo.tuning.problem import TuningProblem, paper_space
from vpbo.tuning.result import (
    BEST_NAME,
    FIGURE_NAME,
    REPORT_NAME,
    SETTINGS_NAME,
    SUMMARY_NAME,
    TuningResult,
    params_file,
    validated_best,
)
from vpbo.tuning.resume import StoredRun
from vpbo.tuning.run import RunOptions, TuningHooks, run_tuning
from vpbo.tuning.scenario import OpponentScenario
from vpbo.tuning.scoring import LapScore, RaceScore, score_race
from vpbo.tuning.settings import FAIL_FACTOR, LapSettings, RaceSettings, SpaceSettings, TuningSettings
from vpbo.tuning.study import TuningStudy
from vpbo.tuning.validation import (
    VALIDATION_NAME,
    Candidate,
    Validation,
    keep_validated,
    theta_of,
    validate_candidates,
    write_validation,
)

__all__ = [
    'BEST_NAME', 'Candidate', 'CarRun', 'ClosedLoopEvaluator', 'EvaluationOutcome', 'EvaluationRecord', 'Evaluator',
    'FAIL_FACTOR', 'FIGURE_NAME', 'LAP_LOG_COLUMNS', 'LOG_NAME', 'LapLog', 'LapScore', 'LapSettings', 'LogContents',
    'OpponentScenario', 'Proposal', 'REPORT_NAME', 'RaceScore', 'RaceSettings', 'RunOptions', 'SETTINGS_NAME',
    'SUMMARY_NAME',
    'SpaceSettings', 'StoredRun', 'TuningHooks', 'TuningLogWarning', 'TuningProblem', 'TuningResult', 'TuningSettings',
    'TuningStudy', 'VALIDATION_NAME', 'Validation', 'keep_validated', 'package_versions', 'paper_space', 'params_file',
    'process_pool', 'read_lap_log', 'read_log', 'run_tuning', 'score_lap_log', 'score_race', 'theta_of',
    'validate_candidates', 'validated_best', 'worker_id', 'write_lap_log', 'write_validation',
]
