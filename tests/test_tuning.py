"""The tuning loop: settings, lap scoring, the evaluation log, resume, executors and ``vpbo tune``.

The fast tests drive the loop with a synthetic evaluator (a quadratic bowl
over the unit cube of the search space); the ``slow`` ones race the real
planner on the simulator through the command line.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass, field

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import Bowl
from vpbo import cli
from vpbo.bo import OptimizerConfig, Space
from vpbo.errors import ConfigError, LogError
from vpbo.objective import ObjectiveConfig
from vpbo.planner.theta import ParamsFile
from vpbo.race import LOG_FIELDS, LapResult, RaceLog, make_setup
from vpbo.sim import SimConfig
from vpbo.track import load_track
from vpbo.tuning import (
    LOG_NAME,
    EvaluationOutcome,
    LapSettings,
    SpaceSettings,
    TuningLogWarning,
    TuningProblem,
    TuningSettings,
    TuningStudy,
    read_log,
    score_race,
)

FAST_OPT = OptimizerConfig(n_initial=3, n_candidates=256, n_restarts_optimizer=0, n_refine=1, seed=3)
FAST = TuningSettings(optimizer=FAST_OPT)


@pytest.fixture(scope="module")
def setup():
    return make_setup(load_track("four_corners"), "vpmpcc")


@dataclass
class CountingBowl:
    """A :class:`Bowl` that counts its calls."""

    space: Space
    calls: list[tuple[float, ...]] = field(default_factory=list)

    def __call__(self, x: tuple[float, ...]) -> EvaluationOutcome:
        self.calls.append(x)
        return Bowl(self.space)(x)


def _study(setup, out=None, resume=False, settings=FAST, evaluator=None, **kw):
    space = TuningProblem.from_settings(setup, settings).space
    return TuningStudy(setup, settings, out, resume=resume,
                       evaluator=evaluator if evaluator is not None else Bowl(space), **kw)


# ---------------------------------------------------------------------------
# Settings and the space
# ---------------------------------------------------------------------------


def test_default_space_is_the_paper_theta_with_an_integer_horizon_grid(setup):
    prob = TuningProblem.from_settings(setup, TuningSettings())
    assert prob.space.names == ("N_p", "q_v", "gamma", "q_con", "q_lag", "q_dv", "q_ddelta", "q_dvp", "xi")
    n_p = prob.space.dims[0]
    # floor(0.1 * D_ref) stages up to the cap of 40, step 2
    assert n_p.integer and n_p.step == 2
    assert n_p.low == math.floor(0.1 * setup.reference_length)
    assert n_p.high == n_p.low + 2 * ((40 - n_p.low) // 2)
    assert prob.space.bounds[1:].tolist() == [[1, 50], [1, 10], [1, 10], [1, 10], [0.1, 20], [1, 50], [1, 20],
                                              [0.01, 0.4]]
    theta = prob.theta([12, 3, 6, 3.9, 1, 19, 28, 15.7, 0.3])
    assert theta.N_p == 12 and theta.q_dvp == 15.7


def test_objective_is_scaled_to_the_track(setup):
    prob = TuningProblem.from_settings(setup, TuningSettings())
    t_limit = setup.limits.lap_time
    scaled = ObjectiveConfig.for_track(t_limit, setup.reference_length)
    assert prob.objective == dataclasses.replace(scaled, J_fail=2.0 * scaled.J_fail)
    assert prob.objective.t_lb == pytest.approx(1.108 * t_limit)
    assert prob.objective.J_fail == pytest.approx(2.0 * 1.108 * t_limit)
    given = TuningProblem.from_settings(setup, TuningSettings.from_mapping({"objective": {"J_fail": 30.0}}))
    assert given.objective.J_fail == 30.0
    assert prob.race.laps == 3
    assert prob.race.lap_timeout == pytest.approx(3.0 * t_limit)


def test_mpcc_space_fixes_unused_weights_and_fraction_horizon_follows_the_paper():
    mpcc = make_setup(load_track("four_corners"), "mpcc")
    prob = TuningProblem.from_settings(mpcc, TuningSettings())
    assert "q_v" not in prob.space.names and "q_dvp" not in prob.space.names and prob.space.ndim == 7
    theta = prob.theta(prob.space.bounds[:, 0])
    assert theta.q_v == 0.0 and theta.q_dvp == 1.0
    data = {"space": {"dims": [{"name": "N_p", "low": 0.1, "high": 0.5}], "fixed": {}}}
    prob = TuningProblem.from_settings(mpcc, TuningSettings.from_mapping(data))
    assert prob.space.ndim == 9 and not prob.space.dims[0].integer
    assert prob.theta([0.2, 3, 6, 3.9, 1, 19, 28, 15.7, 0.3]).N_p == math.floor(0.2 * mpcc.reference_length)


def test_settings_round_trip_and_yaml(tmp_path):
    text = textwrap.dedent("""
        objective: {kind: baseline, alpha: 5.0, lambdas: [20, 10, 0.5, -100]}
        optimizer: {n_initial: 4, seed: 7}
        space:
          horizon: {min: 6, max: 20, step: 2}
          dims: [{name: q_v, low: 1.0, high: 20.0, log: true}]
        laps: {warmup: 1, timed: 3, aggregate: mean}
        race: {lap_timeout: 25.0}
        simulator: {mu_scale: 0.95}
        setup: {friction_aware: false, rvp_friction: 0.8}
        start_from_default: true
    """)
    path = tmp_path / "tune.yaml"
    path.write_text(text)
    s = TuningSettings.from_yaml(path)
    assert s.objective_kind == "baseline" and s.optimizer.seed == 7 and s.laps.timed == 3
    assert s.space.dims[0].log and s.simulator.mu_scale == 0.95
    assert not s.setup.friction_aware and s.setup.rvp_friction == 0.8 and s.setup.lateral_limit == 0.85
    again = TuningSettings.from_mapping(json.loads(json.dumps(s.to_mapping())))
    assert again == s
    assert s.with_options(objective="ofr", seed=1, n_initial=2).optimizer.n_initial == 2


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("optimiser: {seed: 1}\n", "'optimiser'"),
        ("optimizer: {seeds: 1}\n", "'seeds'"),
        ("objective: {lambda: [1, 2, 3, -4]}\n", "'lambda'"),
        ("space: {horizon: {min: 6, maximum: 30}}\n", "'maximum'"),
        ("laps: {warm_up: 1}\n", "'warm_up'"),
        ("race: {timeout: 3}\n", "'timeout'"),
        ("simulator: {friction: 1}\n", "'friction'"),
        ("setup: {rvp_friction: 1.5}\n", "rvp_friction must be a fraction in (0, 1]"),
        ("setup: {friction_limit: false}\n", "'friction_limit'"),
        ("setup: {friction_aware: 0}\n", "friction_aware"),
    ],
)
def test_config_errors_name_file_and_key(tmp_path, text, key):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        TuningSettings.from_yaml(path)
    assert str(path) in str(info.value) and key in str(info.value)


def test_space_beyond_the_params_file_range_is_refused(setup):
    bad = TuningSettings(space=SpaceSettings.from_mapping({"dims": [{"name": "gamma", "low": 1, "high": 40}]}))
    with pytest.raises(ConfigError, match="gamma"):
        TuningProblem.from_settings(setup, bad)


# ---------------------------------------------------------------------------
# Scoring a race
# ---------------------------------------------------------------------------

R = 10.0
M = 400
CHORD = 2.0 * R * math.sin(math.pi / M)


def _lap(index: int, lap_time: float, failure: str | None = None) -> LapResult:
    nan = float("nan")
    done = failure is None
    return LapResult(index, done, failure, lap_time if done else nan, nan, nan, nan, nan, nan, nan, nan, nan,
                     nan, 0, nan)


def _circle_log(lap_times, d_per_lap, failure_at=None, jump_at=None) -> RaceLog:
    """Laps around a circle of radius R, M samples per lap; lap i sits at distance d_per_lap[i]."""
    n = len(d_per_lap)
    k = np.arange(n * M)
    ang = 2.0 * np.pi * k / M
    rows = np.zeros((n * M, len(LOG_FIELDS)))
    rows[:, LOG_FIELDS.index("x")] = R * np.cos(ang)
    rows[:, LOG_FIELDS.index("y")] = R * np.sin(ang)
    rows[:, LOG_FIELDS.index("lap")] = k // M
    rows[:, LOG_FIELDS.index("d")] = np.repeat(d_per_lap, M)
    if jump_at is not None:
        rows[jump_at * M + M // 2, LOG_FIELDS.index("x")] += 0.7
    laps = []
    for i in range(n):
        laps.append(_lap(i, lap_times[i], "off_track" if i == failure_at else None))
    return RaceLog("test", "circle", 2 * np.pi * R, rows, tuple(laps))


OBJ = ObjectiveConfig(kind="ofr", t_lb=9.0, D_ref=62.0, D_lb=55.0, J_fail=9.0, d_tol=0.5, d_ub=0.6)


def _ofr(T: float, length: float, max_d: float) -> float:
    L = T + 20.0 * min(T - 9.0, 0.0)
    I = 10.0 * math.tanh(0.5 * (length - 62.0))  # noqa: E741
    B = -100.0 * math.log(1.0 / max(max_d / 0.5, 1.0))
    return L + I + B


def test_score_takes_the_worst_timed_lap():
    log = _circle_log([12.0, 10.0, 11.0], [0.1, 0.2, 0.75])
    J, failed, reason, failed_lap, terms, scores = score_race(log, OBJ, LapSettings(1, 2, "max"))
    # timed laps have M steps (the previous lap's last sample is prepended), the first lap M - 1
    j1 = _ofr(10.0, M * CHORD, 0.2)
    j2 = _ofr(11.0, M * CHORD, 0.75)  # B = 100 log 1.5 = 40.5 s
    assert not failed and reason is None and failed_lap is None
    assert scores[1].J == pytest.approx(j1, abs=1e-9) and scores[2].J == pytest.approx(j2, abs=1e-9)
    assert scores[0].terms["trajectory_length"] == pytest.approx((M - 1) * CHORD)
    assert J == pytest.approx(max(j1, j2)) and terms["T_lap"] == 11.0
    assert not scores[0].timed and scores[1].timed
    J_mean, *_ = score_race(log, OBJ, LapSettings(1, 2, "mean"))
    assert J_mean == pytest.approx(0.5 * (j1 + j2))


@pytest.mark.parametrize(
    ("log", "reason", "lap"),
    [
        (_circle_log([12.0], [0.1], failure_at=0), "off_track", 0),  # warm-up lap crashed
        (_circle_log([12.0, 10.0], [0.1, 0.1], failure_at=1), "off_track", 1),
        (_circle_log([12.0, 10.0], [0.1, 0.1]), "unfinished", 2),  # the race stopped early
        (_circle_log([12.0, 10.0, 11.0], [0.1, 0.1, 0.1], jump_at=2), "drift", 2),
    ],
)
def test_any_failed_lap_fails_the_evaluation(log, reason, lap):
    J, failed, got_reason, failed_lap, _, _ = score_race(log, OBJ, LapSettings(1, 2))
    assert failed and J == OBJ.J_fail and got_reason == reason and failed_lap == lap


def test_short_lap_fails():
    obj = ObjectiveConfig(kind="ofr", t_lb=9.0, D_ref=70.0, D_lb=65.0, J_fail=9.0)
    J, failed, reason, *_ = score_race(_circle_log([12.0, 10.0, 11.0], [0.1] * 3), obj, LapSettings(1, 2))
    assert failed and reason == "short"


# ---------------------------------------------------------------------------
# The loop with a synthetic evaluator
# ---------------------------------------------------------------------------


def test_same_seed_same_sequence_and_best(setup):
    a = _study(setup).run(8)
    b = _study(setup).run(8)
    assert [r.x for r in a.history] == [r.x for r in b.history]
    assert len({json.dumps(r.x) for r in a.history}) == 8
    ok = [r for r in a.history if r.ok]
    assert a.best == min(ok, key=lambda r: r.J)
    assert a.convergence_iteration == max(r.iteration for r in ok if r.J == a.best.J)
    other = _study(setup, settings=FAST.with_options(seed=4)).run(3)
    assert [r.x for r in other.history] != [r.x for r in a.history[:3]]


def test_files_and_best_json(setup, tmp_path):
    out = tmp_path / "run"
    with _study(setup, out) as study:
        result = study.run(6)
    assert sorted(p.name for p in out.iterdir()) == [
        "best.json", "convergence.png", "evaluations.jsonl", "settings.json", "summary.json"]
    lines = (out / LOG_NAME).read_text().splitlines()
    assert len(lines) == 6
    rec = json.loads(lines[0])
    for key in ("x", "theta", "J", "terms", "lap_times", "status", "reason", "wall_time", "worker", "seed",
                "iteration", "versions", "compile_time"):
        assert key in rec
    assert rec["versions"] == {} or "numpy" in rec["versions"]
    params = ParamsFile.load(out / "best.json")
    assert params == result.best_params and params.info["J"] == result.best.J
    summary = json.loads((out / "summary.json").read_text())
    assert summary["evaluations"] == 6 and summary["best"]["iteration"] == result.best.iteration
    assert summary["convergence_iteration"] == result.convergence_iteration


def test_resume_reproduces_the_log_without_reevaluating(setup, tmp_path):
    full = tmp_path / "full"
    with _study(setup, full) as s:
        s.run(5)
    part = tmp_path / "part"
    with _study(setup, part) as s:
        s.run(3)
    before = (part / LOG_NAME).read_bytes()
    space = TuningProblem.from_settings(setup, FAST).space
    counter = CountingBowl(space)
    with _study(setup, part, resume=True, evaluator=counter) as s:
        assert s.n_evaluations == 3
        s.run(5)
    after = (part / LOG_NAME).read_bytes()
    assert after.startswith(before)
    assert len(counter.calls) == 2
    xs = [json.loads(line)["x"] for line in after.decode().splitlines()]
    assert xs == [json.loads(line)["x"] for line in (full / LOG_NAME).read_text().splitlines()]
    with _study(setup, part, resume=True, evaluator=counter) as s:
        s.run(5)
    assert len(counter.calls) == 2


def test_existing_log_without_resume_is_refused(setup, tmp_path):
    with _study(setup, tmp_path) as s:
        s.run(1)
    with pytest.raises(LogError, match="--resume"):
        _study(setup, tmp_path)


def test_resume_with_other_settings_names_the_key(setup, tmp_path):
    with _study(setup, tmp_path) as s:
        s.run(2)
    with pytest.raises(LogError, match=r"settings\.optimizer\.seed = 3, now 9"):
        _study(setup, tmp_path, resume=True, settings=FAST.with_options(seed=9))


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


def test_several_in_flight_on_a_thread_pool(setup, tmp_path):
    with _study(setup, tmp_path) as s, cf.ThreadPoolExecutor(3) as pool:
        result = s.run(9, pool, max_in_flight=3)
    assert [r.iteration for r in result.history] == list(range(1, 10))
    assert sorted(r.asked for r in result.history) == list(range(1, 10))
    assert len({json.dumps(r.x) for r in result.history}) == 9
    assert s.optimizer.pending.shape[0] == 0


def test_run_tuning_rejects_negative_iterations(setup):
    from vpbo.tuning import run_tuning

    with pytest.raises(ConfigError, match="iterations"):
        run_tuning(setup, FAST, iterations=-1)


def test_convergence_plot():
    from vpbo.viz.tuning import best_so_far, plot_convergence

    J = np.array([9.0, 7.0, 8.0, 6.5, 7.5])
    failed = np.array([True, False, False, False, True])
    best = best_so_far(J, failed)
    assert np.isnan(best[0]) and best[1:].tolist() == [7.0, 7.0, 6.5, 6.5]
    ax = plot_convergence(J, failed)
    assert ax.get_xlabel() == "iteration" and ax.get_ylabel() == "J [s]"


# ---------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------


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


def test_study_refuses_a_setup_built_with_other_options(setup, tmp_path):
    settings = TuningSettings.from_mapping({"setup": {"friction_aware": False}})
    with pytest.raises(ConfigError, match="options=settings.setup"):
        TuningStudy(setup, settings, tmp_path / "o")
    assert not (tmp_path / "o").exists()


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


def test_cli_scheduler_without_distributed_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    r = _tune(["four_corners", "--out", str(tmp_path / "o"), "--iterations", "1",
                 "--scheduler", "tcp://127.0.0.1:1"])
    assert r.exit_code == 2 and "distributed" in _error_line(r)


# ---------------------------------------------------------------------------
# Real closed-loop runs (slow)
# ---------------------------------------------------------------------------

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
    for name in ("evaluations.jsonl", "best.json", "summary.json", "convergence.png"):
        assert (out / name).is_file()
    records = read_log(out / LOG_NAME).records
    assert len(records) == 3
    first = records[0]
    assert first.theta["N_p"] == 24 and first.status == "ok"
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
        assert params.info["validated_laps"] == 2 and params.info["iteration"] == validation["chosen_iteration"]
    assert "validation:" in output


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
def test_cli_on_a_local_dask_cluster(tmp_path, real_run):
    distributed = pytest.importorskip("distributed")
    _, cfg, _, _ = real_run
    out = tmp_path / "run"
    with distributed.LocalCluster(n_workers=1, processes=False, threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        r = _tune(["four_corners", "--iterations", "2", "--out", str(out), "--config", str(cfg),
                     "--scheduler", cluster.scheduler_address])
    assert r.exit_code == 0, r.output
    records = read_log(out / LOG_NAME).records
    assert len(records) == 2 and all("Dask" in r.worker for r in records)
    ParamsFile.load(out / "best.json")


SIGKILL_SCRIPT = """\
import sys, time
from dataclasses import dataclass
from vpbo.race import make_setup
from vpbo.sim import SimConfig
from vpbo.track import load_track
from vpbo.bo import OptimizerConfig
from vpbo.tuning import EvaluationOutcome, TuningSettings, TuningStudy

@dataclass(frozen=True)
class Slow:
    def __call__(self, x):
        time.sleep(0.2)
        return EvaluationOutcome(J=5.0 + sum(v * v for v in x) * 1e-4, failed=False, status="ok", reason=None)

settings = TuningSettings(optimizer=OptimizerConfig(n_initial=50, seed=2))
setup = make_setup(load_track("four_corners"), "vpmpcc")
with TuningStudy(setup, settings, sys.argv[1], resume=True, evaluator=Slow()) as study:
    print("ready", flush=True)
    study.run(int(sys.argv[2]))
"""


@pytest.mark.slow
def test_sigkill_loses_at_most_the_evaluation_in_flight(tmp_path):
    script = tmp_path / "run.py"
    script.write_text(SIGKILL_SCRIPT)
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, str(script), str(out), "1000"], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        log = out / LOG_NAME
        deadline = time.time() + 60
        while time.time() < deadline and (not log.exists() or log.read_bytes().count(b"\n") < 4):
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    contents = read_log(out / LOG_NAME)
    n = len(contents.records)
    assert n >= 4
    r = subprocess.run([sys.executable, str(script), str(out), str(n + 2)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert len(read_log(out / LOG_NAME).records) == n + 2


def test_plants_section_round_trip_and_errors(tmp_path):
    s = TuningSettings.from_mapping({"plants": [{"mu_scale": 0.9}, {"latency": 0.05}]})
    assert [p.mu_scale for p in s.plants] == [0.9, 1.0] and s.plants[1].latency == 0.05
    assert TuningSettings.from_mapping(json.loads(json.dumps(s.to_mapping()))) == s
    path = tmp_path / "tune.yaml"
    path.write_text("plants: {mu_scale: 0.9}\n")
    with pytest.raises(ConfigError, match="plants: expected a list"):
        TuningSettings.from_yaml(path)
    path.write_text("plants: [{mu: 0.9}]\n")
    with pytest.raises(ConfigError, match=r"plants\[0\]"):
        TuningSettings.from_yaml(path)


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
    from vpbo.tuning import study as tuning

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
