"""Planner defects of issue 24 found with bad inputs: a solver's "success" with a non-finite plan, and ξ's message.

``python tests/faults/report.py`` counts them.
"""

from __future__ import annotations

import numpy as np
import pytest

from vpbo.control import Observation
from vpbo.errors import ParamsError
from vpbo.planner import PlannerSpec, Theta, build_planner
from vpbo.planner.solver import SolveResult
from vpbo.raceline import compute_raceline
from vpbo.track import load_track
from vpbo.vehicle import VehicleParams


@pytest.fixture(scope="module")
def oval_reference():
    return compute_raceline(load_track("oval"), VehicleParams(), friction_scale=0.85, margin=0.3)


@pytest.mark.parametrize("bad", ["U", "X"])
def test_reported_success_with_a_non_finite_plan_falls_back(oval_reference, monkeypatch: pytest.MonkeyPatch,
                                                            bad: str) -> None:
    """A solver that says "ok" but returns NaN controls (or states) is a failed solve: the planner applies
    the shifted previous plan (a finite command, not a brake), counts the failure and names the cause,
    where the race used to stop with "command must be finite"."""
    ref = oval_reference
    planner = build_planner(ref, Theta(N_p=12), PlannerSpec(), compile=False)
    p = ref.curve.position(0.0)
    obs = Observation(t=0.0, x=float(p[0]), y=float(p[1]), psi=float(ref.curve.heading(0.0)), vx=4.0)
    planner.reset(obs)
    good = planner.step(obs)
    assert not good.fallback
    X, U = np.zeros((7, 13)), np.zeros((5, 12))
    (U if bad == "U" else X)[0, 0] = np.nan
    lying = SolveResult(X, U, 1.0, True, "ok", 1, 0.0)
    monkeypatch.setattr(planner._solver, "solve", lambda *a: lying)
    out = planner.step(obs)
    assert out.fallback and out.status.startswith("non-finite solution")
    assert np.isfinite(out.command.v) and np.isfinite(out.command.delta)
    assert out.command.v == pytest.approx(good.command.v, abs=1.0)
    assert planner.stats.failures == 1


@pytest.mark.parametrize("xi", [-0.1, 0.0, 1.5, float("nan")])
def test_xi_out_of_range_names_its_rule(xi: float) -> None:
    """ξ's rule is (0, 1]; a negative ξ used to be told it must be "finite and >= 0"."""
    with pytest.raises(ParamsError, match=r"^xi: must be a number in \(0, 1\], got"):
        Theta(xi=xi)
