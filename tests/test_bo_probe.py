"""Tests of the probes of the design's regions (:func:`vpbo.bo.proposal.probe_slot`,
:func:`~vpbo.bo.proposal.design_regions`, :func:`~vpbo.bo.proposal.probe`) and of their effect."""

from __future__ import annotations

import numpy as np
import pytest

from helpers_bo import BRANIN_SPACE, UNIT6, run
from vpbo.bo import BayesianOptimizer, OptimizerConfig
from vpbo.bo.proposal import design_regions, in_region, probe_slot
from vpbo.bo.test_functions import HARTMANN6_MIN, branin, hartmann6
from vpbo.errors import ConfigError


def test_probe_slots_take_turns_then_stop() -> None:
    assert [probe_slot(n, 15, 2) for n in range(-1, 17)] == [0] + [0, 1, 2] * 5 + [0, 0]
    assert [probe_slot(n, 4, 1) for n in range(6)] == [0, 1, 0, 1, 0, 0]
    assert [probe_slot(n, 0, 2) for n in range(4)] == [0, 0, 0, 0]
    assert [probe_slot(n, 15, 0) for n in range(4)] == [0, 0, 0, 0]


def test_design_regions_by_hand() -> None:
    U = np.array([[0.10, 0.10], [0.15, 0.10], [0.90, 0.90], [0.50, 0.50], [0.90, 0.10]])
    y = np.array([1.0, 0.0, 2.0, 3.0, 0.5])
    # in units of 0.2: point 0 is 0.25 from the best (point 1); 4 is 3.75 from it; 2 and 3 are farther
    assert design_regions(U, y, np.array([0.2, 0.2])).tolist() == [1, 4, 2, 3]
    # with length scales of 10 every point is within one length scale of the best
    assert design_regions(U, y, np.array([10.0, 10.0])).tolist() == [1]
    # a long first length scale merges points that differ only in x1 (4 joins 1)
    assert design_regions(U, y, np.array([10.0, 0.2])).tolist() == [1, 2, 3]
    # a short one separates points 0.05 apart in x1
    assert design_regions(U[:2], y[:2], np.array([0.01, 0.2])).tolist() == [1, 0]


def test_probe_asks_lie_in_their_region_and_differ_from_the_global_ask() -> None:
    cfg = OptimizerConfig(seed=2, n_candidates=256, probe_budget=15)
    opt = run(BayesianOptimizer(UNIT6, cfg), hartmann6, 10)
    plain = run(BayesianOptimizer(UNIT6, OptimizerConfig(seed=2, n_candidates=256, probe_budget=0)), hartmann6, 10)
    for n_model in range(6):
        region = probe_slot(n_model, cfg.probe_budget, cfg.probe_regions)
        model = opt._model()
        (trial,) = opt.ask()
        u = UNIT6.to_unit(trial.x[None, :])
        if region > 0:
            assert in_region(model, u, n_told=opt.n_observations, n_design=10, region=region, regions=2)[0]
            assert not in_region(model, u, n_told=opt.n_observations, n_design=10, region=0, regions=2)[0]
        (other,) = plain.ask()
        if n_model == 0:
            assert np.array_equal(trial.x, other.x)  # the first proposal is global in both
        opt.tell(trial, hartmann6(trial.x))
        plain.tell(other, hartmann6(other.x))
    assert not np.array_equal(opt.X[10:], plain.X[10:])


def test_rebuilt_optimizer_continues_the_probes() -> None:
    cfg = OptimizerConfig(seed=3, probe_budget=15)
    opt = run(BayesianOptimizer(BRANIN_SPACE, cfg), branin, 11)  # the next ask is a probe (slot 1)
    assert probe_slot(opt.n_observations - cfg.n_initial, cfg.probe_budget, cfg.probe_regions) == 1
    rebuilt = BayesianOptimizer.from_observations(BRANIN_SPACE, cfg, opt.X, opt.y)
    assert np.array_equal(opt.ask()[0].x, rebuilt.ask()[0].x)


def test_probe_settings_are_checked() -> None:
    with pytest.raises(ConfigError):
        OptimizerConfig(probe_budget=-1)
    with pytest.raises(ConfigError):
        OptimizerConfig(probe_regions=1.5)  # type: ignore[arg-type]
    cfg = OptimizerConfig(probe_budget=6, probe_regions=1)
    assert OptimizerConfig.from_dict(cfg.to_dict()) == cfg


def test_probes_are_off_by_default() -> None:
    assert OptimizerConfig().probe_budget == 0
    assert [probe_slot(n, OptimizerConfig().probe_budget, OptimizerConfig().probe_regions) for n in range(5)] == [0] * 5


@pytest.mark.slow
def test_probes_escape_the_second_best_hartmann6_minimum_in_seed_5() -> None:
    """Seed 5 ends in the -3.2032 basin without probes (regret 0.12, measured) and in the
    global one with 15 probes (measured 1.6e-4)."""
    with_probes = run(BayesianOptimizer(UNIT6, OptimizerConfig(seed=5, probe_budget=15)), hartmann6, 60)
    without = run(BayesianOptimizer(UNIT6, OptimizerConfig(seed=5)), hartmann6, 60)
    assert without.best[1] - HARTMANN6_MIN > 0.1
    assert with_probes.best[1] - HARTMANN6_MIN < 1e-3
