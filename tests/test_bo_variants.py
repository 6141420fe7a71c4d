"""The proposal strategies of ``benchmarks/bo_variants.py`` (measured, not kept): their schedules
and stall test by hand, and runs that repeat exactly from the seed."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from vpbo.bo import Dimension, OptimizerConfig, Space
from vpbo.bo.test_functions import branin

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "bo_variants.py"


@pytest.fixture(scope="module")
def variants() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bo_variants", _PATH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["bo_variants"] = module
    spec.loader.exec_module(module)
    return module


def _space() -> Space:
    return Space((Dimension("x1", -5.0, 10.0), Dimension("x2", 0.0, 15.0)))


def _run(cls: type, seed: int, n: int = 16) -> np.ndarray:
    opt = cls(_space(), OptimizerConfig(seed=seed, n_initial=5, n_candidates=128))
    for _ in range(n):
        (t,) = opt.ask()
        opt.tell(t, branin(t.x))
    return np.asarray(opt.X)


def test_beta_schedules(variants: ModuleType) -> None:
    """GP-UCB's beta_t for d = 6, t = 20: 0.2 d log(2t) = 4.4266 (Kandasamy et al.) and
    2 log(d t^2 pi^2 / (6 delta)) = 21.167 with delta = 0.1 (Srinivas et al.)."""
    space6 = Space(tuple(Dimension(f"x{i}", 0.0, 1.0) for i in range(6)))
    kand = variants.LcbOptimizer(space6, OptimizerConfig())
    srin = variants.LcbSrinivasOptimizer(space6, OptimizerConfig())
    assert kand._beta(20) == pytest.approx(1.2 * math.log(40.0), rel=1e-12)
    assert kand._beta(20) == pytest.approx(4.4266, abs=1e-4)
    assert srin._beta(20) == pytest.approx(21.167, abs=1e-3)


def test_stall_test(variants: ModuleType) -> None:
    """Stalled when the best of the last ``window`` values improves on the earlier best by at most
    ``tol`` times the range of the values (and 12 + window values exist)."""
    y = np.r_[np.linspace(10.0, 0.0, 12), [0.05, 0.02, 0.1, 0.0, 0.3]]  # range 10, last five >= 0.0
    assert variants._stalled(y, 5, 1e-2)
    y2 = y.copy()
    y2[-1] = -0.2  # improves the best by 0.2 > 0.01 * 10.2
    assert not variants._stalled(y2, 5, 1e-2)
    assert not variants._stalled(y[:16], 5, 1e-2)  # fewer than 12 + 5 values


@pytest.mark.parametrize("name", ["lcb", "restart_early"])
def test_runs_repeat_from_the_seed(variants: ModuleType, name: str) -> None:
    """Every random choice comes from the seed and the proposal's index: two runs agree, and
    the variant's proposals differ from the default optimizer's once it takes a step."""
    cls = variants.VARIANTS[name]
    a, b = _run(cls, 3), _run(cls, 3)
    np.testing.assert_array_equal(a, b)
    default = _run(variants.VARIANTS["default"], 3)
    np.testing.assert_array_equal(a[:5], default[:5])  # the design is the same
    assert not np.array_equal(a, default)


def test_region_bookkeeping(variants: ModuleType) -> None:
    """The early-restart variant's region holds the told positions of its own proposals: every
    third proposal from the 12th observation on (one at a time, proposal index = position)."""
    cls = variants.VARIANTS["restart_early"]
    opt = cls(_space(), OptimizerConfig(seed=1, n_initial=5, n_candidates=128))
    for _ in range(27):
        (t,) = opt.ask()
        opt.tell(t, branin(t.x))
    region = opt.__dict__["_region"]
    assert region is not None and region.proposals
    assert all(i >= 12 and i % 3 == 0 for i in region.proposals)
    U = opt.space.to_unit(opt.X)
    assert len({tuple(u) for u in U}) == U.shape[0]  # no point proposed twice
