"""``--out`` never destroys a file it did not write; a second resume touches nothing; damaged last lines are errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from harness import run_case

from conftest import Bowl
from vpbo.bo import OptimizerConfig
from vpbo.errors import LogError
from vpbo.race import make_setup
from vpbo.track import load_track
from vpbo.tuning.log import LOG_NAME, LogWriter
from vpbo.tuning.problem import TuningProblem
from vpbo.tuning.settings import TuningSettings
from vpbo.tuning.study import TuningStudy

FAST = TuningSettings(optimizer=OptimizerConfig(n_initial=3, n_candidates=256, n_restarts_optimizer=0, n_refine=1,
                                                seed=3))


@pytest.fixture(scope="module")
def setup():
    return make_setup(load_track("four_corners"), "vpmpcc")


def _study(setup, out: Path, resume: bool = False) -> TuningStudy:
    return TuningStudy(setup, FAST, out, resume=resume, evaluator=Bowl(TuningProblem.from_settings(setup, FAST).space))


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.mark.parametrize("resume", [False, True])
def test_tune_refuses_a_folder_of_user_files(setup, tmp_path: Path, resume: bool) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "best.json").write_text('{"planner": "vpmpcc", "theta": {}}')
    (out / "summary.json").write_text('{"mine": true}')
    before = _files(out)
    with pytest.raises(LogError, match="not empty and holds no tuning run"):
        _study(setup, out, resume)
    assert _files(out) == before


def test_tune_refuses_a_race_output_on_the_command_line(tmp_path: Path) -> None:
    race = tmp_path / "race_out"
    race.mkdir()
    (race / "summary.json").write_text('{"laps": 25}')
    (race / "laps.csv").write_text("lap,time\n1,8.4\n")
    before = _files(race)
    work = tmp_path / "work"
    work.mkdir()
    result = run_case({"name": "tune into a race output",
                       "argv": ["tune", "oval", "--iterations", "1", "--validate-laps", "0", "--out", str(race)]},
                      work)
    assert result.outcome == "error" and "holds no tuning run" in result.message
    assert _files(race) == before


def test_tune_resumes_its_own_run_and_starts_in_an_empty_folder(setup, tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    with _study(setup, out) as study:
        study.run(3)
    with _study(setup, out, resume=True) as again:
        assert again.run(4).history[:3] == study.history


def test_tracks_generate_never_overwrites_without_force(tmp_path: Path) -> None:
    target = tmp_path / "existing.yaml"
    target.write_text("my track\n")
    case = {"name": "generate over a file", "argv": ["tracks", "generate", "--seed", "3", "--out", str(target)]}
    work = tmp_path / "work"
    work.mkdir()
    result = run_case(case, work)
    assert result.outcome == "error" and "exists; pass --force" in result.message
    assert target.read_text() == "my track\n"
    forced = run_case({**case, "argv": case["argv"] + ["--force"]}, work)
    assert forced.outcome == "accepted"
    assert load_track(target).name == "random_3"


def test_second_resume_touches_nothing_before_the_lock_refuses_it(setup, tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    with _study(setup, out) as study:
        study.run(3)
    log = out / LOG_NAME
    with open(log, "ab") as fh:
        fh.write(b'{"iteration": 4, "J": 5.')  # a torn last line the first resume would cut
    before = _files(out)
    holder = LogWriter(log)  # the first resumed run, still going
    try:
        with pytest.raises(LogError, match="another process is writing this log"):
            _study(setup, out, resume=True)
    finally:
        holder.close()
    assert _files(out) == before


def test_complete_last_line_with_a_missing_field_is_an_error(setup, tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    with _study(setup, out) as study:
        study.run(3)
    log = out / LOG_NAME
    lines = log.read_text().splitlines()
    last = json.loads(lines[-1])
    del last["J"]
    log.write_text("\n".join([*lines[:-1], json.dumps(last)]) + "\n")
    with pytest.raises(LogError, match="line 3"):
        _study(setup, out, resume=True)
    assert log.read_text().count("\n") == 3  # nothing dropped
