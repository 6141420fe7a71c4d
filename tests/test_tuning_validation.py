"""The long-race validation: choosing a tuning run's optimum that survives a long race."""

from __future__ import annotations

import json

import pytest

from conftest import Bowl
from vpbo.bo import OptimizerConfig
from vpbo.planner.theta import ParamsFile
from vpbo.race import make_setup
from vpbo.track import load_track
from vpbo.tuning.problem import TuningProblem
from vpbo.tuning.result import BEST_NAME
from vpbo.tuning.run import RunOptions, TuningHooks, run_tuning
from vpbo.tuning.settings import LapSettings, TuningSettings
from vpbo.tuning.study import TuningStudy
from vpbo.tuning.validation import VALIDATION_NAME, theta_of, validate_candidates, write_validation

FAST_OPT = OptimizerConfig(n_initial=3, n_candidates=256, n_restarts_optimizer=0, n_refine=1, seed=3)
FAST = TuningSettings(optimizer=FAST_OPT)


@pytest.fixture(scope="module")
def setup():
    return make_setup(load_track("four_corners"), "vpmpcc")


def test_no_candidate_raced_keeps_the_lowest_J(setup, tmp_path):
    space = TuningProblem.from_settings(setup, FAST).space
    with TuningStudy(setup, FAST, tmp_path, evaluator=Bowl(space)) as study:
        result = study.run(5)
    before = (tmp_path / BEST_NAME).read_text()
    validation = validate_candidates(result, setup, 0, 3)
    assert validation.record == result.best and not validation.validated and validation.candidates == ()
    assert theta_of(validation.record).to_dict() == result.best.theta
    path = write_validation(tmp_path, result, validation)
    assert path == tmp_path / VALIDATION_NAME
    data = json.loads(path.read_text())
    assert data["chosen_iteration"] == result.best.iteration and data["validated"] is False and data["laps"] == 3
    assert (tmp_path / BEST_NAME).read_text() == before


def test_a_run_without_success_cannot_be_validated(setup):
    space = TuningProblem.from_settings(setup, FAST).space

    def failing(x):
        out = Bowl(space)(x)
        return type(out)(J=20.0, failed=True, status="failed", reason="spin")

    result = TuningStudy(setup, FAST, evaluator=failing).run(2)
    with pytest.raises(ValueError, match="no successful evaluation"):
        validate_candidates(result, setup, 3, 2)


@pytest.mark.slow
def test_run_tuning_validates_and_writes_the_files(setup, tmp_path):
    """``run_tuning(validate_laps=...)`` races the best evaluations and writes validation.json and best.json."""
    settings = TuningSettings(optimizer=OptimizerConfig(n_initial=2, seed=1), laps=LapSettings(warmup=1, timed=1),
                              start_from_default=True)
    tuned = []
    result = run_tuning(setup, settings, RunOptions(iterations=2, out_dir=tmp_path, validate_laps=2, validate_top=2),
                        hooks=TuningHooks(on_tuned=tuned.append))
    assert len(tuned) == 1 and tuned[0].validation is None
    assert result.validation is not None and result.validation.laps == 2
    for name in ("evaluations.jsonl", "best.json", "summary.json", "convergence.png", VALIDATION_NAME):
        assert (tmp_path / name).is_file()
    data = json.loads((tmp_path / VALIDATION_NAME).read_text())
    assert data == result.validation.to_dict()
    params = ParamsFile.load(tmp_path / BEST_NAME)
    if result.validation.validated:
        assert params.info["validated_laps"] == 2 and params.info["iteration"] == data["chosen_iteration"]
