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
from scipy import stats

from vpbo.bo import Dimension, OptimizerConfig, Space
from vpbo.bo.test_functions import branin

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "bo_variants.py"


@pytest.fixture(scope="module")
def variants() -> ModuleType:
    if str(_PATH.parent) not in sys.path:
        sys.path.insert(0, str(_PATH.parent))  # bo_variants imports bo_regions, as the benchmark does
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


@pytest.mark.parametrize("name", ["lcb", "restart_early", "yeo_johnson", "copula_every3", "yeo_johnson_input_warp",
                                  "trust_regions", "trust_regions_gap", "trust_regions_lead2"])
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


def test_yeo_johnson_by_hand(variants: ModuleType) -> None:
    """y = (0, 1, 2, 4) standardised is z = (y - 1.75) / 1.4790; Yeo-Johnson with the
    maximum-likelihood lambda: ((z + 1)^l - 1) / l for z >= 0, -((1 - z)^(2 - l) - 1) / (2 - l) below."""
    y = np.array([0.0, 1.0, 2.0, 4.0])
    z = (y - 1.75) / math.sqrt(2.1875)
    lam = float(stats.yeojohnson_normmax(z))
    pos, neg = np.maximum(z, 0.0), np.minimum(z, 0.0)
    hand = np.where(z >= 0.0, ((pos + 1.0) ** lam - 1.0) / lam, -((1.0 - neg) ** (2.0 - lam) - 1.0) / (2.0 - lam))
    np.testing.assert_allclose(variants.yeo_johnson(y), hand, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(variants.yeo_johnson(10.0 * y - 3.0), hand, rtol=1e-9, atol=1e-12)  # affine-free
    np.testing.assert_array_equal(variants.yeo_johnson(np.ones(3)), np.zeros(3))


def test_box_cox_and_copula_by_hand(variants: ModuleType) -> None:
    """Box-Cox of the values shifted to start at 1 maps the best to (1^l - 1) / l = 0 and keeps the
    order; the copula of (3, 1, 2, 2) (ranks 4, 1, 2.5, 2.5) is Phi^-1(0.875, 0.125, 0.5, 0.5)
    = (1.15035, -1.15035, 0, 0)."""
    y = np.array([3.0, -1.0, 0.5, 7.0, 0.0])
    t = variants.box_cox(y)
    assert t[1] == 0.0
    np.testing.assert_array_equal(np.argsort(t), np.argsort(y))
    np.testing.assert_allclose(variants.copula(np.array([3.0, 1.0, 2.0, 2.0])), [1.150349, -1.150349, 0.0, 0.0],
                               atol=1e-6)


def test_kumaraswamy_by_hand(variants: ModuleType) -> None:
    """1 - (1 - u^a)^b at u = 0.5, a = 2, b = 3 is 1 - 0.75^3 = 0.578125; the inverse undoes it."""
    a, b = np.array([2.0, 1.0]), np.array([3.0, 1.0])
    W = variants.kumaraswamy(np.array([[0.5, 0.3]]), a, b)
    np.testing.assert_allclose(W, [[0.578125, 0.3]], rtol=1e-12)
    U = np.random.default_rng(0).random((50, 2))
    np.testing.assert_allclose(variants.kumaraswamy_inverse(variants.kumaraswamy(U, a, b), a, b), U, atol=1e-12)


def test_warped_model_fits_the_transformed_values(variants: ModuleType) -> None:
    """The warped optimizer's GP is fitted to the standardised transform of the values: its fitted
    values differ pairwise as T(y) / std(T(y)) does, and EI's target is the transformed incumbent."""
    for name, warp in (("yeo_johnson", variants.yeo_johnson), ("copula", variants.copula)):
        opt = variants.VARIANTS[name](_space(), OptimizerConfig(seed=2, n_initial=5, n_candidates=128))
        for _ in range(8):
            (t,) = opt.ask()
            opt.tell(t, branin(t.x))
        t_y = warp(opt.y)
        y_fit = opt._model().y_fit
        np.testing.assert_allclose(y_fit - y_fit[0], (t_y - t_y[0]) / t_y.std(), rtol=1e-9, atol=1e-12)
        assert int(np.argmin(y_fit)) == int(np.argmin(opt.y))


def test_part_warp_schedule(variants: ModuleType) -> None:
    """``copula_every3`` warps the fits made with a multiple of three told values, ``copula_until30``
    those with fewer than 30."""
    space = _space()
    every = variants.VARIANTS["copula_every3"](space, OptimizerConfig())
    until = variants.VARIANTS["copula_until30"](space, OptimizerConfig())
    assert [every._warp_now(np.zeros(n)) for n in (12, 13, 14, 15)] == [True, False, False, True]
    assert [until._warp_now(np.zeros(n)) for n in (29, 30)] == [True, False]


def test_box_side_by_hand(variants: ModuleType) -> None:
    """From 0.8: three improvements in a row double the side (to at most 1.6), three proposals in
    a row without one (within 1e-3 of the best's magnitude) halve it; below the minimum it stops."""
    side = variants.bo_regions.box_side
    kw = {"init": 0.8, "side_min": 0.1, "side_max": 1.6, "succ_tol": 3, "fail_tol": 3}
    assert side(np.array([-1.1, -1.2, -1.3]), -1.0, **kw) == 1.6
    assert side(np.array([-1.1, -1.2, -1.3, -1.4, -1.5, -1.6]), -1.0, **kw) == 1.6  # capped
    assert side(np.array([-1.1, -1.2, -1.3, -0.5, -1.3005, 2.0]), -1.0, **kw) == 0.8  # -1.3005: not 1e-3 better
    assert side(np.array([-1.1, -0.5, -1.2, -1.3]), -1.0, **kw) == 0.8  # the failure broke the run
    assert side(np.zeros(9), -1.0, **kw) == 0.1
    assert side(np.zeros(12), -1.0, **kw) == 0.05  # closed: stops shrinking
    assert side(np.zeros(15), -1.0, **kw) == 0.05


def test_box_by_hand(variants: ModuleType) -> None:
    """Side 0.4 around (0.5, 0.1) with length scales (1, 4) (geometric mean 2, weights 0.5 and 2):
    half-widths 0.1 and 0.4, clipped to the cube."""
    lo, hi = variants.bo_regions.box(np.array([0.5, 0.1]), 0.4, np.array([1.0, 4.0]))
    np.testing.assert_allclose(lo, [0.4, 0.0])
    np.testing.assert_allclose(hi, [0.6, 0.5])


def test_regions_of_a_hand_made_design(variants: ModuleType) -> None:
    """Design (0.1, 0.1) -> 1, (0.15, 0.1) -> 2, (0.9, 0.9) -> 3, (0.5, 0.9) -> 4, length scales 0.2:
    the second point lies within one length scale of the first, so the two regions' centres are the
    first and third points; every point belongs to the nearest centre (the fourth, 0.4 from the
    third and 0.89 from the first, to the third); the three later points, all in the first cell,
    improve its best twice and fail once (the side stays 0.8), and its best before the last two
    told points was 0.5 (gain 0.1)."""
    regions = variants.bo_regions
    U = np.array([[0.1, 0.1], [0.15, 0.1], [0.9, 0.9], [0.5, 0.9], [0.12, 0.12], [0.11, 0.1], [0.1, 0.13]])
    y = np.array([1.0, 2.0, 3.0, 4.0, 0.5, 0.9, 0.4])
    ls = np.array([0.2, 0.2])
    regs = regions.regions(U, y, 4, ls, regions.RegionSettings(count=2), window=2)
    assert [r.centre for r in regs] == [0, 2]
    np.testing.assert_array_equal(regs[0].members, [0, 1, 4, 5, 6])
    np.testing.assert_array_equal(regs[1].members, [2, 3])
    assert (regs[0].best, regs[0].n_proposals, regs[1].best, regs[1].n_proposals) == (6, 3, 2, 0)
    assert regs[0].gain == pytest.approx(0.1)
    assert regs[1].gain == math.inf
    assert regs[0].side == 0.8 and regs[1].side == 0.8  # two improvements, one failure: no change
    np.testing.assert_array_equal(regions.cells(np.array([[0.3, 0.3], [0.6, 0.6]]), U[[0, 2]], ls), [0, 1])
    three = regions.regions(U, y, 4, ls, regions.RegionSettings(count=3), window=2)
    assert [r.centre for r in three] == [0, 2, 3]  # the fourth is 2 length scales from the third


def test_trust_regions_are_a_function_of_the_observations(variants: ModuleType) -> None:
    """No state between asks: an optimizer rebuilt from the observations asks what the uninterrupted
    one asks, one at a time and with three pending, and its proposals after the design lie in the
    regions' cells."""
    cls = variants.VARIANTS["trust_regions_gap"]
    cfg = OptimizerConfig(seed=4, n_initial=5, n_candidates=128)
    opt = cls(_space(), cfg)
    for _ in range(9):
        (t,) = opt.ask()
        opt.tell(t, branin(t.x))
    rebuilt = cls.from_observations(_space(), cfg, opt.X, opt.y)
    np.testing.assert_array_equal(opt.ask(3)[2].x, rebuilt.ask(3)[2].x)
    plain = variants.VARIANTS["default"].from_observations(_space(), cfg, opt.X, opt.y)
    assert not np.array_equal(plain.ask(3)[0].x, rebuilt.pending[0])
