"""Tests of the optimizer's search space (:mod:`vpbo.bo.space`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vpbo.bo.space import Dimension, Space
from vpbo.errors import ConfigError, ParamsError
from vpbo.planner.theta import THETA_LOWER, THETA_NAMES, THETA_UPPER


def paper_theta_space() -> Space:
    """The paper's nine-dimensional theta with its bounds, built explicitly."""
    return Space(tuple(Dimension(n, lo, hi) for n, lo, hi in zip(THETA_NAMES, THETA_LOWER, THETA_UPPER, strict=True)))


def test_package_reexports_space() -> None:
    import vpbo.bo

    assert vpbo.bo.Space is Space and vpbo.bo.Dimension is Dimension
    assert not hasattr(vpbo.bo, "PAPER_THETA_NAMES") and not hasattr(Space, "paper_default")


def test_space_from_paper_theta_bounds() -> None:
    space = paper_theta_space()
    assert space.names == (
        "N_p", "q_v", "gamma", "q_con", "q_lag", "q_dv", "q_ddelta", "q_dvp", "xi",
    )
    np.testing.assert_array_equal(
        space.bounds[:, 0], [0.1, 1, 1, 1, 1, 0.1, 1, 1, 0.01]
    )
    np.testing.assert_array_equal(space.bounds[:, 1], [1, 50, 10, 10, 10, 20, 50, 20, 0.4])
    assert not any(d.integer for d in space.dims)


def test_unit_round_trip_and_log_dimension() -> None:
    space = Space((Dimension("a", 1.0, 100.0, log=True), Dimension("b", -2.0, 2.0)))
    X = np.array([[1.0, -2.0], [10.0, 0.0], [100.0, 2.0]])
    U = space.to_unit(X)
    np.testing.assert_allclose(U, [[0.0, 0.0], [0.5, 0.5], [1.0, 1.0]], atol=1e-12)
    np.testing.assert_allclose(space.from_unit(U), X, rtol=1e-12)
    np.testing.assert_allclose(space.to_unit(X[1]), [0.5, 0.5])


def test_with_horizon_integer_grid() -> None:
    space = paper_theta_space().with_horizon(5, 40, 5)
    dim = space.dims[0]
    assert dim.name == "N_p" and dim.integer and dim.step == 5
    np.testing.assert_array_equal(dim.grid, [5, 10, 15, 20, 25, 30, 35, 40])
    U = np.array([[0.0] * 9, [0.07] * 9, [0.4] * 9, [1.0] * 9])
    np.testing.assert_array_equal(space.from_unit(U)[:, 0], [5.0, 5.0, 20.0, 40.0])
    assert space.names[1:] == paper_theta_space().names[1:]
    with pytest.raises(ConfigError, match="multiple of step"):
        paper_theta_space().with_horizon(5, 42, 5)


def test_validate_names_the_dimension() -> None:
    space = paper_theta_space().with_horizon(5, 40, 5)
    good = np.array([10.0, 5, 5, 5, 5, 1, 5, 5, 0.1])
    assert space.contains(good)
    bad = good.copy()
    bad[3] = 11.0
    with pytest.raises(ParamsError, match="q_con"):
        space.validate(bad)
    off_grid = good.copy()
    off_grid[0] = 12.0
    with pytest.raises(ParamsError, match="N_p.*grid"):
        space.validate(off_grid)
    nan = good.copy()
    nan[8] = math.nan
    with pytest.raises(ParamsError, match="xi"):
        space.validate(nan)
    with pytest.raises(ParamsError, match="9 values"):
        space.validate(good[:3])
    assert not space.contains(bad)


def test_space_from_mapping_is_strict() -> None:
    data = {"dims": [{"name": "a", "low": 0, "high": 1}, {"name": "n", "low": 2, "high": 8,
                                                          "integer": True, "step": 2}]}
    space = Space.from_dict(data)
    assert space.names == ("a", "n") and space.dims[1].integer
    assert Space.from_dict(space.to_dict()) == space
    with pytest.raises(ConfigError, match="unknown key 'lo'"):
        Space.from_dict({"dims": [{"name": "a", "low": 0, "high": 1, "lo": 3}]})
    with pytest.raises(ConfigError, match="missing key 'high'"):
        Space.from_dict({"dims": [{"name": "a", "low": 0}]})
    with pytest.raises(ConfigError, match="below high"):
        Space.from_dict({"dims": [{"name": "a", "low": 1, "high": 1}]})
    with pytest.raises(ConfigError, match="duplicate"):
        Space((Dimension("a", 0, 1), Dimension("a", 0, 2)))
    with pytest.raises(ConfigError, match="unknown key"):
        Space.from_dict({"dimensions": []})
    with pytest.raises(ConfigError, match="log"):
        Dimension("a", 0.0, 1.0, log=True)


def test_params_by_name_with_ints() -> None:
    space = Space((Dimension("N", 6, 40, integer=True, step=2), Dimension("g", 0.1, 10.0, log=True)))
    p = space.params([20.0000000001, 2.5])
    assert p == {"N": 20, "g": 2.5} and type(p["N"]) is int and type(p["g"]) is float
    assert list(p) == ["N", "g"]
    with pytest.raises(ParamsError, match="not on its grid"):
        space.params([21.0, 2.5])
