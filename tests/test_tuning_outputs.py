"""A tuning run's files never contradict each other: best.json, validation.json, resumes, the continue command."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import Bowl
from vpbo import cli
from vpbo.bo import OptimizerConfig
from vpbo.errors import LogError
from vpbo.planner.theta import ParamsFile
from vpbo.race import make_setup
from vpbo.track import load_track
from vpbo.tuning.analysis import parameter_importance, run_arrays
from vpbo.tuning.problem import TuningProblem
from vpbo.tuning.result import BEST_NAME, REPORT_NAME, VALIDATION_NAME, validated_best
from vpbo.tuning.settings import TuningSettings
from vpbo.tuning.study import TuningStudy
from vpbo.tuning.validation import Candidate, Validation, keep_validated, write_validation

FAST = TuningSettings(optimizer=OptimizerConfig(n_initial=3, n_candidates=256, n_restarts_optimizer=0, n_refine=1,
                                                seed=3))


@pytest.fixture(scope="module")
def setup():
    return make_setup(load_track("four_corners"), "vpmpcc")


def _study(setup, out, resume=False):
    space = TuningProblem.from_settings(setup, FAST).space
    return TuningStudy(setup, FAST, out, resume=resume, evaluator=Bowl(space))


def _validate(result, record, laps=25):
    """A validation that chose ``record`` over ``laps`` laps (as validate_candidates would)."""
    cand = Candidate(record.iteration, record.J, laps, None, 8.6)
    return Validation(record, laps, (cand,), True)


def test_best_json_is_unvalidated_while_tuning(setup, tmp_path):
    with _study(setup, tmp_path) as study:
        result = study.run(6)
    info = ParamsFile.load(tmp_path / BEST_NAME).info
    assert info["validated"] is False and "validated_laps" not in info
    assert info["iteration"] == result.best.iteration
    assert validated_best(tmp_path, result.history) is None


def test_resume_never_replaces_a_validated_best(setup, tmp_path):
    with _study(setup, tmp_path) as study:
        result = study.run(6)
    ok = sorted((r for r in result.history if r.ok), key=lambda r: r.J)
    chosen = ok[1]  # the second best completed the long race, as happens
    write_validation(tmp_path, result, _validate(result, chosen))
    validated_text = (tmp_path / BEST_NAME).read_text()
    params = ParamsFile.load(tmp_path / BEST_NAME)
    assert params.info["validated"] is True and params.info["validated_laps"] == 25
    assert params.info["iteration"] == chosen.iteration == json.loads(
        (tmp_path / VALIDATION_NAME).read_text())["chosen_iteration"]
    with _study(setup, tmp_path, resume=True) as study:
        assert study.validated_best == (chosen, 25)
        later = study.run(16)
    assert later.best.J < chosen.J  # the loop found better θ, unvalidated ...
    assert (tmp_path / BEST_NAME).read_text() == validated_text  # ... and best.json kept the validated one


def test_a_new_validation_that_finds_nothing_keeps_the_earlier_choice(setup, tmp_path):
    with _study(setup, tmp_path) as study:
        result = study.run(6)
    held = (result.best, 25)
    failed = Validation(result.history[0], 10, (Candidate(1, 5.0, 3, "off_track", 8.7),), False)
    kept = keep_validated(failed, held)
    assert kept.validated and kept.kept and kept.record == result.best and kept.laps == 25
    assert kept.candidates == failed.candidates
    assert keep_validated(failed, None) is failed
    good = _validate(result, result.history[-1])
    assert keep_validated(good, held) is good
    write_validation(tmp_path, result, kept)
    data = json.loads((tmp_path / VALIDATION_NAME).read_text())
    info = ParamsFile.load(tmp_path / BEST_NAME).info
    assert data["kept"] is True and data["chosen_iteration"] == info["iteration"] == result.best.iteration
    assert info["validated"] is True and info["validated_laps"] == 25


def test_unvalidated_choice_is_written_as_such(setup, tmp_path):
    with _study(setup, tmp_path) as study:
        result = study.run(5)
    write_validation(tmp_path, result, Validation(result.best, 25, (), False))
    info = ParamsFile.load(tmp_path / BEST_NAME).info
    assert info["validated"] is False and info["iteration"] == result.best.iteration


def test_validated_best_must_match_the_log(setup, tmp_path):
    with _study(setup, tmp_path) as study:
        result = study.run(5)
    write_validation(tmp_path, result, _validate(result, result.best))
    assert validated_best(tmp_path, result.history) == (result.best, 25)
    data = json.loads((tmp_path / BEST_NAME).read_text())
    data["theta"]["q_v"] = float(data["theta"]["q_v"]) * 0.5 + 1.0  # not what the log's evaluation raced
    (tmp_path / BEST_NAME).write_text(json.dumps(data))
    assert validated_best(tmp_path, result.history) is None
    (tmp_path / BEST_NAME).write_text("{")
    assert validated_best(tmp_path, result.history) is None


def test_validation_file_round_trips_and_refuses_garbage(setup, tmp_path):
    with _study(setup, tmp_path) as study:
        result = study.run(4)
    v = replace(_validate(result, result.best, 7), kept=True)
    assert Validation.from_dict(v.to_dict(), result.history) == v
    with pytest.raises(LogError, match="not a valid validation file"):
        Validation.from_dict({"chosen_iteration": 1}, result.history)
    with pytest.raises(LogError, match="iteration 99 is not in the run's log"):
        Validation.from_dict({**v.to_dict(), "chosen_iteration": 99}, result.history)


def test_a_fresh_run_never_inherits_or_deletes_stale_outputs(setup, tmp_path):
    """Outputs without their log are refused as --out (never deleted, never mixed with a new run)."""
    for name in (VALIDATION_NAME, REPORT_NAME):
        (tmp_path / name).write_text("from an earlier run")
    with pytest.raises(LogError, match="not empty and holds no tuning run"):
        _study(setup, tmp_path)
    assert all((tmp_path / name).read_text() == "from an earlier run" for name in (VALIDATION_NAME, REPORT_NAME))


def test_interrupt_prints_a_continue_command_with_every_option(tmp_path, monkeypatch):
    import vpbo.tuning.run

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(vpbo.tuning.run, "run_tuning", interrupted)
    cli._register()
    out = tmp_path / "my run"
    r = CliRunner().invoke(cli.cli, ["tune", "four_corners", "--iterations", "25", "--workers", "2",
                                     "--validate-laps", "5", "--without", "slip", "--no-friction-limit",
                                     "--out", str(out), "--quiet"])
    assert r.exit_code == 130
    line = next(ln for ln in r.stderr.splitlines() if "continue with:" in ln)
    command = line.split("continue with: ", 1)[1]
    assert command == (f"vpbo tune four_corners --iterations 25 --workers 2 --no-friction-limit "
                       f"--validate-laps 5 --without slip --quiet --out '{out}' --resume")
    r = CliRunner().invoke(cli.cli, ["tune", "four_corners", "--out", str(out), "--quiet"])
    line = next(ln for ln in r.stderr.splitlines() if "continue with:" in ln)
    assert line.endswith(f"vpbo tune four_corners --iterations 200 --quiet --out '{out}' --resume")  # the default


def test_importance_finds_the_parameter_that_matters():
    """J = 5 + 10 (u_2 - 0.3)² on the unit cube: the GP's shortest length scale is that of u_2."""
    rng = np.random.default_rng(0)
    X = rng.uniform(0.0, 1.0, size=(40, 4))
    J = 5.0 + 10.0 * (X[:, 2] - 0.3) ** 2
    failed = np.zeros(40, dtype=bool)
    imp = parameter_importance(("a", "b", "c", "d"), X, J, failed)
    assert imp.importance.sum() == pytest.approx(1.0)
    assert imp.ranked()[0][0] == "c" and imp.importance[2] > 0.5
    X[:, 3] = 0.7  # a parameter that never varied
    imp = parameter_importance(("a", "b", "c", "d"), X, J, failed)
    assert imp.importance[3] == 0.0 and np.isinf(imp.length_scales[3]) and imp.ranked()[0][0] == "c"
    assert parameter_importance(("a",), X[:2, :1], J[:2], failed[:2]).importance.tolist() == [0.0]


def test_importance_of_a_long_run_fits_a_subset(monkeypatch):
    import vpbo.tuning.analysis as analysis

    monkeypatch.setattr(analysis, "MAX_FIT", 25)
    rng = np.random.default_rng(1)
    X = rng.uniform(0.0, 1.0, size=(60, 3))
    J = 5.0 + 10.0 * (X[:, 0] - 0.6) ** 2
    imp = analysis.parameter_importance(("a", "b", "c"), X, J, np.zeros(60, dtype=bool))
    assert imp.n == 25 and imp.ranked()[0][0] == "a"


def test_run_arrays_follow_the_log(setup, tmp_path):
    with _study(setup, tmp_path) as study:
        result = study.run(4)
    names, X, J, failed = run_arrays(result.history)
    assert names == tuple(result.history[0].x) and X.shape == (4, len(names))
    assert X[2, 1] == result.history[2].x[names[1]] and J.tolist() == result.J.tolist()
    assert failed.tolist() == result.failed.tolist()


def test_a_report_that_cannot_be_drawn_is_a_warning(tmp_path, monkeypatch):
    import vpbo.viz.report_tuning

    def broken(directory):
        raise RuntimeError("no figure today")

    monkeypatch.setattr(vpbo.viz.report_tuning, "tuning_report", broken)
    cli._register()
    out = tmp_path / "run"
    r = CliRunner().invoke(cli.cli, ["tune", "four_corners", "--iterations", "1", "--validate-laps", "0",
                                     "--out", str(out), "--quiet"])
    assert r.exit_code == 0, r.output
    assert r.stderr.strip() == (f"vpbo: warning: {out / REPORT_NAME} was not written "
                                "(RuntimeError: no figure today)")
    assert (out / "summary.json").is_file() and not (out / REPORT_NAME).exists()
