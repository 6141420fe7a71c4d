"""vpbo.tuning."""

from vpbo.tuning.robust import VALIDATION_NAME, Candidate, Validation, theta_of, validate_candidates, write_validation
from vpbo.tuning.study import (
    BEST_NAME,
    FAIL_FACTOR,
    FIGURE_NAME,
    LOG_NAME,
    SETTINGS_NAME,
    SUMMARY_NAME,
    ClosedLoopEvaluator,
    EvaluationOutcome,
    EvaluationRecord,
    Evaluator,
    LapScore,
    LapSettings,
    LogContents,
    RaceSettings,
    SpaceSettings,
    TuningLogWarning,
    TuningProblem,
    TuningResult,
    TuningSettings,
    TuningStudy,
    package_versions,
    params_file,
    process_pool,
    read_log,
    run_tuning,
    score_race,
    worker_id,
)

__all__ = [
    'BEST_NAME', 'Candidate', 'ClosedLoopEvaluator', 'EvaluationOutcome', 'EvaluationRecord', 'Evaluator',
    'FAIL_FACTOR', 'FIGURE_NAME', 'LOG_NAME', 'LapScore', 'LapSettings', 'LogContents', 'RaceSettings',
    'SETTINGS_NAME', 'SUMMARY_NAME', 'SpaceSettings', 'TuningLogWarning', 'TuningProblem', 'TuningResult',
    'TuningSettings', 'TuningStudy', 'VALIDATION_NAME', 'Validation', 'package_versions', 'params_file',
    'process_pool', 'read_log', 'run_tuning', 'score_race', 'theta_of', 'validate_candidates', 'worker_id',
    'write_validation',
]
