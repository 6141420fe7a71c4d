"""The evaluation log: a truncated last line, a corrupt line, and the record format."""

from __future__ import annotations

import json

import pytest

from conftest import Bowl
from vpbo.bo import OptimizerConfig
from vpbo.errors import LogError
from vpbo.race import make_setup
from vpbo.track import load_track
from vpbo.tuning.evaluation import EvaluationOutcome
from vpbo.tuning.log import LOG_NAME, TuningLogWarning, read_log
from vpbo.tuning.problem import TuningProblem
from vpbo.tuning.settings import TuningSettings
from vpbo.tuning.study import TuningStudy

FAST_OPT = OptimizerConfig(n_initial=3, n_candidates=256, n_restarts_optimizer=0, n_refine=1, seed=3)
FAST = TuningSettings(optimizer=FAST_OPT)


@pytest.fixture(scope="module")
def setup():
    return make_setup(load_track("four_corners"), "vpmpcc")


def _study(setup, out=None, resume=False, settings=FAST, evaluator=None, **kw):
    space = TuningProblem.from_settings(setup, settings).space
    return TuningStudy(setup, settings, out, resume=resume,
                       evaluator=evaluator if evaluator is not None else Bowl(space), **kw)


def test_truncated_last_line_is_reported_and_overwritten(setup, tmp_path):
    with _study(setup, tmp_path) as s:
        s.run(4)
    log = tmp_path / LOG_NAME
    lines = log.read_bytes().splitlines(keepends=True)
    log.write_bytes(b"".join(lines[:3]) + lines[3][: len(lines[3]) // 2])
    messages: list[str] = []
    with _study(setup, tmp_path, resume=True, on_warning=messages.append) as s:
        assert s.n_evaluations == 3
        s.run(4)
    assert len(messages) == 1 and "line 4" in messages[0]
    new = log.read_bytes().splitlines(keepends=True)
    assert new[:3] == lines[:3] and len(new) == 4 and json.loads(new[3])["iteration"] == 4
    log.write_bytes(log.read_bytes()[:-1] + b"\x00\x00")
    with pytest.warns(TuningLogWarning, match="line 4"):
        _study(setup, tmp_path, resume=True).close()


def test_corrupt_middle_line_names_file_and_line(setup, tmp_path):
    with _study(setup, tmp_path) as s:
        s.run(3)
    log = tmp_path / LOG_NAME
    lines = log.read_text().splitlines(keepends=True)
    log.write_text(lines[0] + '{"iteration": 2, "x": [' + "\n" + lines[2])
    with pytest.raises(LogError, match=rf"{LOG_NAME}: line 2"):
        read_log(log)
    with pytest.raises(LogError, match="line 2"):
        _study(setup, tmp_path, resume=True)
    rec = json.loads(lines[1])
    del rec["J"]
    log.write_text(lines[0] + json.dumps(rec) + "\n" + lines[2])
    with pytest.raises(LogError, match="line 2: missing field 'J'"):
        read_log(log)


LEGACY_KEYS = ["iteration", "asked", "x", "theta", "J", "failed", "status", "reason", "failed_lap", "lap_time",
               "lap_times", "terms", "laps", "wall_time", "compile_time", "load_time", "build_time", "race_time",
               "worker", "seed", "settings_hash", "versions", "finished"]


def test_record_from_outcome_keeps_the_log_format():
    from vpbo.tuning.log import EvaluationRecord
    from vpbo.tuning.scoring import LapScore

    laps = (LapScore(0, False, 9.5, 10.0, False, None, {"L": 9.5}),
            LapScore(1, True, 9.0, 9.2, False, None, {"L": 9.0, "B": float("nan")}),
            LapScore(2, True, 9.2, 9.4, False, None, {"L": 9.2}))
    outcome = EvaluationOutcome(J=9.4, failed=False, status="ok", reason=None, terms={"L": 9.2, "B": float("inf")},
                                laps=laps, wall_time=0.5, compile_time=0.0, load_time=0.01, build_time=0.02,
                                race_time=0.4, worker="h:1", versions={"numpy": "2"})
    record = EvaluationRecord.from_outcome(outcome, iteration=1, asked=1, x={"q_v": 2.0}, theta={"q_v": 2.0},
                                           seed=0, settings_hash="abc", finished="2026-01-01T00:00:00+00:00")
    line = record.to_json()
    data = json.loads(line)
    assert list(data) == LEGACY_KEYS
    assert data["lap_time"] == pytest.approx(9.1) and data["lap_times"] == [9.5, 9.0, 9.2]
    assert data["terms"] == {"L": 9.2, "B": None} and data["laps"][1]["terms"]["B"] is None
    again = EvaluationRecord.from_dict(data, "test")
    assert again.to_json() == line
    failed = EvaluationOutcome(J=20.0, failed=True, status="failed", reason="spin", failed_lap=1, laps=laps[:2])
    rec = EvaluationRecord.from_outcome(failed, iteration=2, asked=2, x={}, theta={}, seed=0, settings_hash="abc",
                                        finished="")
    assert rec.lap_time is None and rec.failed_lap == 1 and rec.reason == "spin"
