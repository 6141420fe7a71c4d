"""Tests of the racing objectives (OFR, baseline, ablations) on hand-made laps."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from vpbo.errors import ConfigError
from vpbo.objective import LapObservation, ObjectiveConfig, evaluate, max_step, trajectory_length


def square(side: float, step: float = 0.1) -> np.ndarray:
    """Closed square lap of the given side [m], points every ``step`` [m]."""
    n = round(side / step)
    t = np.arange(n) * step
    edges = [
        np.column_stack([t, np.zeros(n)]),
        np.column_stack([np.full(n, side), t]),
        np.column_stack([side - t, np.full(n, side)]),
        np.column_stack([np.zeros(n), side - t]),
    ]
    return np.vstack(edges + [np.zeros((1, 2))])


def circle(radius: float, n: int) -> np.ndarray:
    """Closed regular n-gon inscribed in a circle, n + 1 points."""
    a = np.linspace(0.0, 2.0 * math.pi, n + 1)
    return radius * np.column_stack([np.cos(a), np.sin(a)])


def lap(T: float, points: np.ndarray, max_d: float, failure: str | None = None) -> LapObservation:
    d = np.linspace(-max_d, 0.5 * max_d, len(points))
    return LapObservation(lap_time=T, d=d, points=points, failure=failure)


PAPER = ObjectiveConfig()


def test_geometry_helpers() -> None:
    assert trajectory_length(square(15.7)) == pytest.approx(62.8, abs=1e-9)
    assert max_step(square(15.7)) == pytest.approx(0.1, abs=1e-12)
    # regular n-gon of radius R: perimeter 2 n R sin(pi / n)
    assert trajectory_length(circle(10.0, 628)) == pytest.approx(
        2 * 628 * 10.0 * math.sin(math.pi / 628), rel=1e-12
    )
    assert trajectory_length(np.zeros((1, 2))) == 0.0
    assert max_step(np.zeros((0, 2))) == 0.0


def test_ofr_fast_lap_on_reference_length() -> None:
    # T below t_lb: L = 16 + 20 (16 - 17.6) = -16; length = D_ref: I = 0; |d| <= d_tol: B = 0
    r = evaluate(lap(16.0, square(15.7), 0.3), PAPER)
    assert not r.failed and r.reason is None
    assert r.terms["L"] == pytest.approx(-16.0, abs=1e-12)
    assert r.terms["I"] == pytest.approx(0.0, abs=1e-8)
    assert r.terms["B"] == 0.0
    assert r.J == pytest.approx(-16.0, abs=1e-8)
    assert r.terms["max_abs_d"] == pytest.approx(0.3)
    assert r.terms["T_lap"] == 16.0


def test_ofr_slow_short_wide_lap() -> None:
    # T above t_lb: L = 18; length 60 (= D_lb, not short):
    # I = 10 tanh(0.5 (60 - 62.8)) = 10 tanh(-1.4); max|d| = 1 = 2 d_tol: B = 100 ln 2
    r = evaluate(lap(18.0, square(15.0), 1.0), PAPER)
    assert not r.failed
    assert r.terms["L"] == 18.0
    assert r.terms["I"] == pytest.approx(10.0 * math.tanh(-1.4), rel=1e-9)
    assert r.terms["I"] == pytest.approx(-8.853516482, rel=1e-9)
    assert r.terms["B"] == pytest.approx(100.0 * math.log(2.0), rel=1e-12)
    assert r.terms["B"] > 0.0  # lambda4 < 0 and log(1/x) <= 0: a penalty
    assert r.J == pytest.approx(18.0 - 8.853516482 + 69.314718056, rel=1e-9)


def test_ofr_circle_lap() -> None:
    # circle of radius 10 m as a 628-gon (step 0.1 m), T = 17.0 s, max|d| 0.4 m
    pts = circle(10.0, 628)
    length = 2 * 628 * 10.0 * math.sin(math.pi / 628)  # 62.8318... m
    r = evaluate(lap(17.0, pts, 0.4), PAPER)
    expected = 17.0 + 20.0 * (17.0 - 17.6) + 10.0 * math.tanh(0.5 * (length - 62.8))
    assert r.J == pytest.approx(expected, rel=1e-9)
    assert r.terms["trajectory_length"] == pytest.approx(length, rel=1e-12)


def test_baseline_and_ablations() -> None:
    obs = LapObservation(18.0, np.array([0.1, -0.3, 0.2, 1.0]), square(15.0))
    L, I, B = 18.0, 10.0 * math.tanh(-1.4), 100.0 * math.log(2.0)
    # baseline: T + alpha mean|d| = 18 + 10 * 0.4
    base = evaluate(obs, ObjectiveConfig(kind="baseline"))
    assert base.J == pytest.approx(22.0, rel=1e-12)
    assert base.terms["deviation"] == pytest.approx(4.0)
    assert evaluate(obs, ObjectiveConfig(kind="baseline", alpha=2.5)).J == pytest.approx(19.0)
    assert evaluate(obs, ObjectiveConfig(kind="ablation1")).J == pytest.approx(L + B)
    assert evaluate(obs, ObjectiveConfig(kind="ablation2")).J == pytest.approx(18.0 + B + I)
    assert evaluate(obs, ObjectiveConfig(kind="ablation3")).J == pytest.approx(L + I)
    assert evaluate(obs, PAPER).J == pytest.approx(L + I + B)
    # ablation2 ignores the lap-time reward: a fast lap counts at face value
    fast = LapObservation(16.0, np.zeros(4), square(15.7))
    assert evaluate(fast, ObjectiveConfig(kind="ablation2")).J == pytest.approx(16.0, abs=1e-8)
    assert evaluate(fast, ObjectiveConfig(kind="ablation3")).J == pytest.approx(-16.0, abs=1e-8)


def test_drift_failure_at_the_threshold() -> None:
    pts = square(15.75, step=0.125)  # 63 m, binary-exact coordinates
    jumped = pts.copy()
    jumped[100:, 0] += 0.5  # one step of 0.125 + 0.5 = 0.625 m between x = 12.375 and 13.0
    r = evaluate(lap(16.0, jumped, 0.1), PAPER)
    assert r.terms["max_step"] == 0.625
    assert r.failed and r.reason == "drift" and r.J == 17.6
    # the rule is "step >= d_ub": a step equal to d_ub fails
    assert evaluate(lap(16.0, jumped, 0.1), ObjectiveConfig(d_ub=0.625)).reason == "drift"
    assert not evaluate(lap(16.0, jumped, 0.1), ObjectiveConfig(d_ub=0.626)).failed
    ok = pts.copy()
    ok[100:, 0] += 0.45  # 0.575 m < 0.6 m
    assert not evaluate(lap(16.0, ok, 0.1), PAPER).failed


def test_short_failure() -> None:
    r = evaluate(lap(15.0, square(14.9), 0.1), PAPER)  # 59.6 m < D_lb = 60 m
    assert r.failed and r.reason == "short" and r.J == 17.6
    assert r.terms["trajectory_length"] == pytest.approx(59.6, abs=1e-9)
    assert "L" in r.terms  # the terms stay available for diagnosis


@pytest.mark.parametrize("kind", ["ofr", "baseline", "ablation1", "ablation2", "ablation3"])
def test_failure_rules_apply_to_every_kind(kind: str) -> None:
    cfg = ObjectiveConfig(kind=kind, J_fail=99.0)
    assert evaluate(lap(16.0, square(14.9), 0.1), cfg).reason == "short"
    r = evaluate(lap(16.0, square(15.7), 0.1, failure="spin"), cfg)
    assert r.failed and r.reason == "spin" and r.J == 99.0


def test_reported_failures_and_bad_data() -> None:
    r = evaluate(lap(math.nan, square(15.7), 0.1, failure="off_track"), PAPER)
    assert r.failed and r.reason == "off_track" and r.J == 17.6
    assert "L" not in r.terms
    r = evaluate(lap(math.nan, square(15.7), 0.1), PAPER)
    assert r.failed and r.reason == "unfinished"
    pts = square(15.7)
    pts[5, 1] = math.nan
    r = evaluate(lap(16.0, pts, 0.1), PAPER)
    assert r.failed and r.reason == "non_finite"
    # a clean lap that was reported as a timeout still fails
    assert evaluate(lap(16.0, square(15.7), 0.1, failure="timeout"), PAPER).reason == "timeout"
    json.dumps(r.to_dict())


def test_observation_validation() -> None:
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        LapObservation(1.0, np.zeros(3), np.zeros((3, 3)))
    obs = LapObservation(1.0, [0.1, 0.2], [[0, 0], [1, 0]])
    assert obs.points.shape == (2, 2) and not obs.points.flags.writeable
    empty = LapObservation(math.nan, [], [], failure="stall")
    assert evaluate(empty, PAPER).reason == "stall"


def test_for_track_scaling() -> None:
    cfg = ObjectiveConfig.for_track(10.0, 50.0)
    assert cfg.t_lb == pytest.approx(11.08)
    assert cfg.D_ref == 50.0
    assert cfg.D_lb == pytest.approx(50.0 * 60.0 / 62.8)
    assert cfg.J_fail == pytest.approx(11.08)
    a1 = ObjectiveConfig.for_track(10.0, 50.0, kind="ablation1")
    assert a1.J_fail == pytest.approx(11.08 * 35.0 / 17.6)
    assert ObjectiveConfig.for_track(10.0, 50.0, J_fail=5.0).J_fail == 5.0
    # the paper's track: T_limit = 17.6 / 1.108, D_ref = 62.8 m
    paper = ObjectiveConfig.for_track(17.6 / 1.108, 62.8)
    assert (paper.t_lb, paper.D_lb, paper.J_fail) == pytest.approx((17.6, 60.0, 17.6))
    assert ObjectiveConfig.paper("ablation1").J_fail == pytest.approx(35.0)
    assert ObjectiveConfig.paper().J_fail == 17.6
    with pytest.raises(ConfigError, match="unknown setting 'tlb'"):
        ObjectiveConfig.for_track(10.0, 50.0, tlb=3.0)
    with pytest.raises(ConfigError, match="limit lap time"):
        ObjectiveConfig.for_track(0.0, 50.0)


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"kind": "ofr2"}, "kind"),
        ({"lambdas": (20.0, 10.0, 0.5, 100.0)}, "lambda4"),
        ({"lambdas": (20.0, 10.0, 0.5)}, "four"),
        ({"lambdas": (20.0, 10.0, 0.0, -100.0)}, "lambda3"),
        ({"d_tol": 0.0}, "d_tol"),
        ({"d_ub": math.nan}, "d_ub"),
        ({"D_ref": -1.0}, "D_ref"),
        ({"alpha": -1.0}, "alpha"),
        ({"J_fail": math.inf}, "J_fail"),
    ],
)
def test_bad_config(overrides: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        ObjectiveConfig(**overrides)


def test_config_from_mapping() -> None:
    cfg = ObjectiveConfig.from_dict({"kind": "baseline", "alpha": 4, "lambdas": [1, 2, 3, -4]})
    assert cfg.kind == "baseline" and cfg.alpha == 4.0 and cfg.lambdas == (1.0, 2.0, 3.0, -4.0)
    assert ObjectiveConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ConfigError, match="unknown key 'lambda'"):
        ObjectiveConfig.from_dict({"lambda": [1, 2, 3, -4]})


def test_ofr_relative_scales_the_weights_with_the_track() -> None:
    """``ofr_relative``: lambda2, lambda4 scale with T_limits / 15.88 s, lambda3 with 62.8 m / D_ref
    (docs/paper.md), so that 1 % more path costs the same share of the limits lap on any track."""
    paper = ObjectiveConfig.for_track(15.88, 62.8, kind="ofr_relative")
    assert paper.lambdas == pytest.approx((20.0, 10.0, 0.5, -100.0))
    fc = ObjectiveConfig.for_track(7.845, 63.03, kind="ofr_relative")
    tau, rho = 7.845 / 15.88, 63.03 / 62.8
    assert fc.lambdas == pytest.approx((20.0, 10.0 * tau, 0.5 / rho, -100.0 * tau))
    assert fc.lambdas[1] * fc.lambdas[2] == pytest.approx(2.462, abs=1e-3)  # s per metre of extra path
    # same relative change -> same share of the limits lap: I / T_limits at D = 1.01 D_ref
    share = [c.lambdas[1] * math.tanh(c.lambdas[2] * 0.01 * c.D_ref) / t
             for c, t in ((paper, 15.88), (fc, 7.845))]
    assert share[0] == pytest.approx(share[1], rel=1e-12)
    # ofr keeps the paper's weights; t_lb, D_lb, J_fail scale as for ofr; explicit lambdas win
    ofr = ObjectiveConfig.for_track(7.845, 63.03)
    assert ofr.lambdas == (20.0, 10.0, 0.5, -100.0)
    assert (fc.t_lb, fc.D_lb, fc.J_fail) == (ofr.t_lb, ofr.D_lb, ofr.J_fail)
    assert ObjectiveConfig.for_track(7.845, 63.03, kind="ofr_relative", lambdas=(1, 2, 3, -4)).lambdas == (1, 2, 3, -4)
    # J is L + I + B with the scaled weights
    obs = LapObservation(8.0, np.full(500, 0.1), np.column_stack([np.linspace(0, 63.5, 500), np.zeros(500)]))
    r = evaluate(obs, fc)
    assert not r.failed
    assert r.J == pytest.approx(r.terms["L"] + r.terms["I"] + r.terms["B"])
    assert r.terms["I"] == pytest.approx(fc.lambdas[1] * math.tanh(fc.lambdas[2] * (63.5 - 63.03)))
