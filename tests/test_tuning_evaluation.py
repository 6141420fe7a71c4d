"""One closed-loop evaluation: further plants and exceptions in the closed loop."""

from __future__ import annotations

import pytest

from vpbo.bo import OptimizerConfig
from vpbo.race import make_setup
from vpbo.sim import SimConfig
from vpbo.track import load_track
from vpbo.tuning.problem import TuningProblem
from vpbo.tuning.settings import LapSettings, TuningSettings

FAST_OPT = OptimizerConfig(n_initial=3, n_candidates=256, n_restarts_optimizer=0, n_refine=1, seed=3)
FAST = TuningSettings(optimizer=FAST_OPT)


@pytest.fixture(scope="module")
def setup():
    return make_setup(load_track("four_corners"), "vpmpcc")


@pytest.mark.slow
def test_an_evaluation_fails_when_a_further_plant_fails(setup):
    """θ races every plant; a plant with a third of the grip cannot be driven at the nominal RVP."""
    from vpbo.planner.theta import default_params
    from vpbo.tuning import ClosedLoopEvaluator

    base = TuningSettings(laps=LapSettings(warmup=0, timed=1))
    plain = TuningProblem.from_settings(setup, base)
    x = tuple(float(v) for v in plain.point(default_params("vpmpcc").theta))
    ok = ClosedLoopEvaluator(plain)(x)
    assert not ok.failed
    slippery = TuningSettings(laps=base.laps, plants=(SimConfig(mu_scale=0.3),))
    out = ClosedLoopEvaluator(TuningProblem.from_settings(setup, slippery))(x)
    assert out.failed and out.reason is not None and out.reason.endswith("(plant 1)")
    same = TuningSettings(laps=base.laps, plants=(SimConfig(),))
    again = ClosedLoopEvaluator(TuningProblem.from_settings(setup, same))(x)
    assert again.J == pytest.approx(ok.J) and not again.failed


def test_an_exception_on_a_further_plant_is_recorded_as_error(setup, monkeypatch):
    """A closed loop that raises on an extra plant gives status "error", as on the main plant."""
    from vpbo.planner.theta import default_params
    from vpbo.tuning import evaluation as tuning

    real = tuning.run_race
    calls = []

    def flaky(planner, sim, *args, **kwargs):
        calls.append(sim)
        if len(calls) > 1:
            raise FloatingPointError("plant integration diverged")
        return real(planner, sim, *args, **kwargs)

    monkeypatch.setattr(tuning, "run_race", flaky)
    settings = TuningSettings(laps=LapSettings(warmup=0, timed=1), plants=(SimConfig(mu_scale=0.9),))
    prob = TuningProblem.from_settings(setup, settings)
    x = tuple(float(v) for v in prob.point(default_params("vpmpcc").theta))
    out = tuning.ClosedLoopEvaluator(prob)(x)
    assert out.failed and out.status == "error" and out.J == prob.objective.J_fail
    assert out.reason == "error (plant 1): FloatingPointError: plant integration diverged"
