"""vpbo.bo."""

from vpbo.bo.optimizer import (
    PAPER_THETA_LOWER,
    PAPER_THETA_NAMES,
    PAPER_THETA_UPPER,
    BayesianOptimizer,
    Dimension,
    OptimizerConfig,
    Space,
    convergence_iteration,
    dimensions_from_list,
    log_expected_improvement,
)

__all__ = [
    'BayesianOptimizer', 'Dimension', 'OptimizerConfig', 'PAPER_THETA_LOWER', 'PAPER_THETA_NAMES',
    'PAPER_THETA_UPPER', 'Space', 'convergence_iteration', 'dimensions_from_list', 'log_expected_improvement',
]
