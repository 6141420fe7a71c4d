"""``vpbo tune``: options, errors and real closed-loop runs through the command line (``slow``)."""

from __future__ import annotations

import json
import os
import shutil
import time

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import Bowl
from vpbo import cli
from vpbo.bo import OptimizerConfig
from vpbo.planner.theta import ParamsFile, default_params
from vpbo.race import make_setup
from vpbo.track import load_track
from vpbo.tuning.log import LOG_NAME, read_log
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


def _invoke(args: list[str]):
    cli._register()
    return CliRunner().invoke(cli.cli, args)


def _tune(args):
    """``vpbo tune`` without the final validation races."""
    return _invoke(["tune", "--validate-laps", "0", *args])


def _error_line(result) -> str:
    lines = [ln for ln in result.output.splitlines() if ln.startswith("vpbo: error:")]
    assert len(lines) == 1, result.output
    return lines[0]


@pytest.mark.slow
def test_cli_no_friction_limit_is_recorded(tmp_path):
    cfg = tmp_path / "tune.yaml"
    cfg.write_text(REAL_CONFIG)
    out = tmp_path / "run"
    r = _tune(["four_corners", "--iterations", "1", "--out", str(out), "--config", str(cfg), "--no-friction-limit"])
    assert r.exit_code == 0, r.output
    stored = json.loads((out / "settings.json").read_text())
    assert stored["settings"]["setup"]["friction_aware"] is False
    r = _tune(["four_corners", "--iterations", "2", "--out", str(out), "--resume"])
    assert r.exit_code == 0, r.output
    assert len(read_log(out / LOG_NAME).records) == 2


def test_cli_bad_config_key(tmp_path):
    cfg = tmp_path / "tune.yaml"
    cfg.write_text("laps: {warmup: 1, timed: 2}\noptimizer: {n_init: 3}\n")
    r = _tune(["four_corners", "--config", str(cfg), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2
    line = _error_line(r)
    assert str(cfg) in line and "'n_init'" in line
    assert not (tmp_path / "o").exists()


def test_cli_existing_log_and_corrupt_log(setup, tmp_path):
    with _study(setup, tmp_path, settings=TuningSettings()) as s:
        s.run(0)
    (tmp_path / LOG_NAME).write_text('{"iteration": 1}\n{"iteration": 2}\n')
    r = _tune(["four_corners", "--out", str(tmp_path), "--iterations", "1"])
    assert r.exit_code == 2 and "--resume" in _error_line(r)
    r = _tune(["four_corners", "--out", str(tmp_path), "--iterations", "1", "--resume"])
    assert r.exit_code == 2
    line = _error_line(r)
    assert f"{tmp_path / LOG_NAME}: line 1" in line
    assert (tmp_path / LOG_NAME).read_text() == '{"iteration": 1}\n{"iteration": 2}\n'


REAL_CONFIG = """\
start_from_default: true
optimizer: {n_initial: 2, seed: 1}
laps: {warmup: 1, timed: 2}
"""


@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    """Three real evaluations through the CLI (the shipped default θ first)."""
    base = tmp_path_factory.mktemp("real")
    cfg = base / "tune.yaml"
    cfg.write_text(REAL_CONFIG)
    out = base / "run"
    t0 = time.perf_counter()
    r = _invoke(["tune", "four_corners", "--iterations", "3", "--out", str(out), "--config", str(cfg),
                 "--validate-laps", "2", "--validate-top", "2"])
    assert r.exit_code == 0, r.output + repr(r.exception)
    return out, cfg, r.output, time.perf_counter() - t0


@pytest.mark.slow
def test_cli_real_tuning_run(real_run):
    out, _, output, _ = real_run
    for name in ("evaluations.jsonl", "best.json", "summary.json", "convergence.png", "report.html"):
        assert (out / name).is_file()
    records = read_log(out / LOG_NAME).records
    assert len(records) == 3
    first = records[0]
    assert first.theta["N_p"] == default_params("vpmpcc").theta.N_p and first.status == "ok"  # starts from it
    assert len(first.lap_times) == 3 and first.lap_time == pytest.approx(np.mean(first.lap_times[1:]))
    assert first.J == max(lap["J"] for lap in first.laps if lap["timed"])
    params = ParamsFile.load(out / "best.json")
    assert params.planner == "vpmpcc" and params.track == "four_corners"
    summary = json.loads((out / "summary.json").read_text())
    assert 0.0 <= summary["compile_share"] < 1.0
    assert "best θ" in output and "convergence iteration" in output and "compile time" in output
    validation = json.loads((out / "validation.json").read_text())
    assert validation["laps"] == 2 and 1 <= len(validation["candidates"]) <= 2
    ok = sorted((r for r in records if r.ok), key=lambda r: r.J)
    raced = [c["iteration"] for c in validation["candidates"]]
    assert raced == [r.iteration for r in ok[: len(raced)]]
    if validation["validated"]:
        assert validation["candidates"][-1]["laps_completed"] == 2
        assert params.info["validated_laps"] == 2 and params.info["validated"] is True
    else:
        assert params.info["validated"] is False
    assert params.info["iteration"] == validation["chosen_iteration"] == summary["validation"]["chosen_iteration"]
    assert summary["validation"]["validated"] == validation["validated"] == params.info["validated"]
    assert "validation:" in output and f"report                 {out / 'report.html'}" in output


@pytest.mark.slow
def test_cli_resume_continues_without_reevaluating(real_run, tmp_path):
    src, cfg, _, _ = real_run
    out = tmp_path / "run"
    shutil.copytree(src, out)
    before = (out / LOG_NAME).read_bytes()
    r = _tune(["four_corners", "--iterations", "5", "--out", str(out), "--resume"])
    assert r.exit_code == 0, r.output
    after = (out / LOG_NAME).read_bytes()
    assert after.startswith(before)
    new = [json.loads(line) for line in after[len(before):].decode().splitlines()]
    assert [rec["iteration"] for rec in new] == [4, 5] and [rec["asked"] for rec in new] == [4, 5]
    r = _tune(["four_corners", "--iterations", "6", "--out", str(out), "--resume", "--seed", "5"])
    assert r.exit_code == 2 and "seed" in _error_line(r)


@pytest.mark.slow
def test_cli_truncated_last_line(real_run, tmp_path):
    src, cfg, _, _ = real_run
    out = tmp_path / "run"
    shutil.copytree(src, out)
    log = out / LOG_NAME
    lines = log.read_bytes().splitlines(keepends=True)
    log.write_bytes(b"".join(lines[:2]) + lines[2][:40])
    r = _tune(["four_corners", "--iterations", "3", "--out", str(out), "--resume",
                 "--config", str(cfg)])
    assert r.exit_code == 0, r.output
    assert "vpbo: warning:" in r.output and "line 3" in r.output
    new = log.read_bytes().splitlines(keepends=True)
    assert new[:2] == lines[:2] and len(new) == 3
    again, first = json.loads(new[2]), json.loads(lines[2])
    for key in ("x", "J", "status", "reason", "lap_times", "terms"):
        assert again[key] == first[key]


@pytest.mark.slow
def test_cli_process_pool(tmp_path, real_run):
    _, cfg, _, _ = real_run
    out = tmp_path / "run"
    r = _tune(["four_corners", "--iterations", "3", "--out", str(out), "--config", str(cfg),
                 "--workers", "2"])
    assert r.exit_code == 0, r.output
    records = read_log(out / LOG_NAME).records
    assert len(records) == 3 and sorted(r.asked for r in records) == [1, 2, 3]
    assert all(str(os.getpid()) not in r.worker for r in records)


@pytest.mark.slow
def test_cli_resume_keeps_the_validated_best(real_run, tmp_path):
    """A resume without validation never replaces a validated best.json, and says which iteration it holds."""
    src, _, _, _ = real_run
    out = tmp_path / "run"
    shutil.copytree(src, out)
    before = ParamsFile.load(out / "best.json")
    if not before.info["validated"]:
        pytest.skip("the 2-lap validation of the fixture's run validated no candidate")
    text = (out / "best.json").read_text()
    validation = (out / "validation.json").read_text()
    r = _tune(["four_corners", "--iterations", "6", "--out", str(out), "--resume", "--quiet"])
    assert r.exit_code == 0, r.output
    assert (out / "best.json").read_text() == text and (out / "validation.json").read_text() == validation
    assert (f"best.json              iteration {before.info['iteration']}, validated over 2 laps "
            "in an earlier session") in r.stdout
    assert r.stderr == ""
