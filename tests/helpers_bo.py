"""Spaces and the sequential ask/tell loop shared by the optimizer's tests."""

from __future__ import annotations

from vpbo.bo import BayesianOptimizer, Dimension, Space

BRANIN_SPACE = Space((Dimension("x1", -5.0, 10.0), Dimension("x2", 0.0, 15.0)))
UNIT6 = Space(tuple(Dimension(f"x{i + 1}", 0.0, 1.0) for i in range(6)))


def run(opt: BayesianOptimizer, f, budget: int) -> BayesianOptimizer:
    """Ask one trial, tell ``f`` of it, ``budget`` times; the optimizer."""
    for _ in range(budget):
        (trial,) = opt.ask()
        opt.tell(trial, f(trial.x))
    return opt
