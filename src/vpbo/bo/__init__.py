"""vpbo.bo: generic Gaussian-process Bayesian optimization with an ask/tell interface.

Modules: :mod:`~vpbo.bo.space` (the search space), :mod:`~vpbo.bo.config` (settings),
:mod:`~vpbo.bo.gp` (the GP surrogate), :mod:`~vpbo.bo.acquisition` (log expected
improvement), :mod:`~vpbo.bo.proposal` (candidates and their refinement),
:mod:`~vpbo.bo.trial` (:class:`Trial`), :mod:`~vpbo.bo.optimizer` (:class:`BayesianOptimizer`, ask/tell),
:mod:`~vpbo.bo.convergence` and :mod:`~vpbo.bo.test_functions`.
"""

from vpbo.bo.acquisition import log_expected_improvement
from vpbo.bo.config import OptimizerConfig
from vpbo.bo.convergence import convergence_iteration
from vpbo.bo.optimizer import BayesianOptimizer
from vpbo.bo.space import Dimension, Space, dimensions_from_list
from vpbo.bo.trial import Trial

__all__ = [
    'BayesianOptimizer', 'Dimension', 'OptimizerConfig', 'Space', 'Trial', 'convergence_iteration',
    'dimensions_from_list', 'log_expected_improvement',
]
