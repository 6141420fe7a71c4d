"""Tests of the optimizer settings (:mod:`vpbo.bo.config`)."""

from __future__ import annotations

import json

import pytest

from vpbo.bo.config import OptimizerConfig
from vpbo.errors import ConfigError


def test_optimizer_config_validation() -> None:
    with pytest.raises(ConfigError, match="failure_handling"):
        OptimizerConfig(failure_handling="drop")
    with pytest.raises(ConfigError, match="pending_strategy"):
        OptimizerConfig(pending_strategy="thompson")
    with pytest.raises(ConfigError, match="n_initial"):
        OptimizerConfig(n_initial=-1)
    with pytest.raises(ConfigError, match="length_scale_bounds"):
        OptimizerConfig(length_scale_bounds=(1.0, 0.5))
    with pytest.raises(ConfigError, match="unknown key 'seeds'"):
        OptimizerConfig.from_dict({"seeds": 3})
    cfg = OptimizerConfig.from_dict({"seed": 3, "initial_points": [[0.5, 2.0]]})
    assert cfg.seed == 3 and cfg.initial_points == ((0.5, 2.0),)
    assert OptimizerConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
