"""Tuning on the car (vpbo.tuning.car, vpbo.tuning.laplog, `vpbo ask` / `vpbo tell`).

The fast tests drive the protocol with a car that follows the reference line at its velocity
profile (scaled per θ); the slow ones let vpbo's simulator play the car and compare the log with
`vpbo tune --workers 1`.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from helpers_car import reference_lap_log
from vpbo import cli
from vpbo.planner import load_stage_functions
from vpbo.planner.theta import ParamsFile
from vpbo.race import make_controller, make_setup, run_race
from vpbo.track import load_track
from vpbo.tuning.car import CarRun
from vpbo.tuning.laplog import LapLog, read_lap_log, score_lap_log, write_lap_log
from vpbo.tuning.log import LOG_NAME, read_log
from vpbo.tuning.problem import TuningProblem
from vpbo.tuning.settings import TuningSettings

CONFIG = "start_from_default: true\noptimizer: {n_initial: 2, seed: 1}\nlaps: {warmup: 1, timed: 2}\n"
TIMING = {"wall_time", "compile_time", "load_time", "build_time", "race_time", "worker", "finished", "versions"}


@pytest.fixture(scope="module")
def runner() -> CliRunner:
    cli._register()
    return CliRunner()


@pytest.fixture(scope="module")
def oval():
    return make_setup(load_track("oval"), "vpmpcc")


def _ok(result) -> str:
    assert result.exit_code == 0, result.output + repr(result.exception)
    return result.output


def _error_line(result) -> str:
    assert result.exit_code == 2, result.output
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("vpbo: error:"), result.output
    return lines[0]


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _ask(runner: CliRunner, run: Path, *args: str) -> list[tuple[str, Path]]:
    out = _ok(runner.invoke(cli.cli, ["ask", str(run), *args]))
    return [(ln.split()[0], Path(ln.split()[1])) for ln in out.splitlines() if ln[:1].isdigit()]


# ---------------------------------------------------------------- scoring
def test_reference_car_scores_the_reference_lap_time(oval, tmp_path: Path) -> None:
    # A car on the reference line at its velocity profile: every lap takes the RVP lap time, to one
    # sample (25 ms at 40 Hz); J is the OFR value of that lap and nothing fails.
    problem = TuningProblem.from_settings(oval, TuningSettings())
    log = read_lap_log(reference_lap_log(oval.reference, 3.2, tmp_path / "lap.csv"))
    out = score_lap_log(problem, log)
    assert not out.failed and out.status == "ok"
    assert len(out.laps) == 3
    for lap in out.laps:
        assert lap.lap_time == pytest.approx(oval.reference.lap_time, abs=0.026)
    assert out.J == max(lap.J for lap in out.laps if lap.timed)
    assert out.wall_time == pytest.approx(float(log.time[-1]))


@pytest.fixture(scope="module")
def vtapp_race():  # noqa: ANN201
    """The tuning problem of ``oval`` and a race of VTAPP on it, on the simulator (problem, race log)."""
    setup = make_setup(load_track("oval"), "vtapp")
    problem = TuningProblem.from_settings(make_setup(load_track("oval"), "vpmpcc"), TuningSettings())
    log = run_race(make_controller(setup, None), setup.make_simulator(), setup.track, problem.setup.reference,
                   problem.race)
    return problem, log


def test_simulated_race_scores_as_the_race(vtapp_race, tmp_path: Path) -> None:  # noqa: ANN001
    # A race of VTAPP on the simulator, written as a lap log, scores exactly as the race log itself.
    from vpbo.tuning.scoring import score_race

    problem, log = vtapp_race
    write_lap_log(log, tmp_path / "sim.csv")
    direct = score_race(log, problem.objective, problem.laps)
    via = score_lap_log(problem, read_lap_log(tmp_path / "sim.csv"))
    assert via.J == direct.J and via.failed == direct.failed
    assert [s.to_dict() for s in via.laps] == [s.to_dict() for s in direct.laps]


def test_fill_gaps_by_hand() -> None:
    # Rows every 0.05 s at 1 m/s along x, the rows at 0.15-0.25 s missing: the gap (0.2 s, four intervals) gets
    # rows at 0.15, 0.2 and 0.25 s on the straight line (x = t). A step of 2 m over a gap of 0.2 s at 1 m/s is
    # more than the speed allows (1.5 x 0.2 + 0.05 = 0.35 m) and stays.
    from vpbo.tuning.laplog import fill_gaps

    t = np.array([0.0, 0.05, 0.1, 0.3, 0.35, 0.4])
    log = LapLog(t, t.copy(), np.zeros(6), np.zeros(6), np.ones(6))
    filled = fill_gaps(log)
    np.testing.assert_allclose(filled.time, np.arange(9) * 0.05, atol=1e-12)
    np.testing.assert_allclose(filled.x, filled.time, atol=1e-12)
    np.testing.assert_allclose(filled.speed, 1.0)
    jumped = LapLog(t, np.where(t > 0.2, t + 2.0, t), np.zeros(6), np.zeros(6), np.ones(6))
    assert fill_gaps(jumped) is jumped


def test_rows_missing_from_a_log_are_no_drift(vtapp_race, tmp_path: Path) -> None:  # noqa: ANN001
    # The same race with four rows dropped where the car is fastest (a gap of five intervals, ~2 m driven):
    # scored as it is, the step fails the lap with "drift" (over d_ub = 0.6 m); filled in at the median interval,
    # it scores as the whole log, the lap times within one interval, J within 2 % of the whole log's. A jump
    # of the position by 1 m at one row, in the log's own interval, still fails with "drift".
    from dataclasses import replace as dc_replace

    from vpbo.objective import max_step
    from vpbo.tuning.laplog import fill_gaps

    problem, log = vtapp_race
    write_lap_log(log, tmp_path / "sim.csv")
    whole = read_lap_log(tmp_path / "sim.csv")
    full = score_lap_log(problem, whole)
    assert not full.failed
    i = int(np.argmax(whole.speed[100:-100])) + 100
    keep = np.ones(whole.time.size, dtype=bool)
    keep[i: i + 4] = False
    gap = LapLog(*(col[keep] for col in (whole.time, whole.x, whole.y, whole.yaw, whole.speed)), source="gap")
    assert max_step(np.column_stack([gap.x, gap.y])) > problem.objective.d_ub
    dt = float(np.median(np.diff(whole.time)))
    filled = fill_gaps(gap)
    assert filled.time.size == whole.time.size
    np.testing.assert_allclose(filled.time, whole.time, atol=1e-9)
    via = score_lap_log(problem, gap)
    assert not via.failed and via.status == "ok"
    assert [lap.lap_time for lap in via.laps] == pytest.approx([lap.lap_time for lap in full.laps], abs=dt + 1e-9)
    assert via.J == pytest.approx(full.J, rel=0.02)
    jump = dc_replace(whole, x=whole.x.copy())
    jump.x[i] += 1.0
    assert fill_gaps(jump) is jump
    out = score_lap_log(problem, jump)
    assert out.failed and out.reason == "drift"


# -------------------------------------------------------------- ask / tell
def test_ask_tell_round_and_files(runner: CliRunner, oval, tmp_path: Path) -> None:
    run = tmp_path / "run"
    [(pid, path)] = _ask(runner, run, "--track", "oval")
    assert pid == "0001" and path == run / "proposals" / "0001.json"
    params = ParamsFile.load(path)
    assert params.planner == "vpmpcc" and params.track == "oval"
    reference_lap_log(oval.reference, 3.2, tmp_path / "lap.csv")
    out = _ok(runner.invoke(cli.cli, ["tell", str(run), pid, "--lap-log", str(tmp_path / "lap.csv")]))
    assert out.startswith("0001: J ") and "best J" in out
    records = read_log(run / LOG_NAME).records
    assert len(records) == 1 and records[0].asked == 1 and not records[0].failed
    assert ParamsFile.load(run / "best.json").theta == params.theta
    assert json.loads((run / "summary.json").read_text())["evaluations"] == 1
    # told twice, or an unknown id: one line, exit 2
    assert "was told already" in _error_line(runner.invoke(cli.cli, ["tell", str(run), pid, "--failed", "x"]))
    assert "does not exist" in _error_line(runner.invoke(cli.cli, ["tell", str(run), "0099", "--failed", "x"]))
    # --count 0: the summary and the outstanding proposals, nothing proposed
    status = _ok(runner.invoke(cli.cli, ["ask", str(run), "--count", "0"]))
    assert "1 evaluations, 1 successful" in status and status.rstrip().endswith("outstanding: none")
    # a started run takes no new settings
    assert "--track only starts a new one" in _error_line(runner.invoke(cli.cli, ["ask", str(run), "--track", "oval"]))


def test_failed_without_log_and_with_a_partial_log(runner: CliRunner, oval, tmp_path: Path) -> None:
    run = tmp_path / "run"
    (a, _), (b, _) = _ask(runner, run, "--track", "oval", "--count", "2")
    _ok(runner.invoke(cli.cli, ["tell", str(run), a, "--failed", "crash in turn 2"]))
    reference_lap_log(oval.reference, 1.5, tmp_path / "partial.csv")  # one lap, then the team stopped the car
    partial = runner.invoke(cli.cli, ["tell", str(run), b, "--lap-log", str(tmp_path / "partial.csv")])
    assert "1 completed laps, the run scores 3" in _error_line(partial)
    _ok(runner.invoke(cli.cli, ["tell", str(run), b, "--lap-log", str(tmp_path / "partial.csv"), "--failed", "spin"]))
    first, second = read_log(run / LOG_NAME).records
    assert first.failed and first.reason == "crash in turn 2" and first.laps == ()
    assert first.J == pytest.approx(CarRun(run).problem.objective.J_fail)
    assert second.failed and second.reason == "spin" and second.failed_lap == 1
    assert second.lap_times[0] == pytest.approx(oval.reference.lap_time, abs=0.026) and second.lap_times[1] is None


BAD_LOGS = {
    "wrong columns": ("t,x,y,yaw,speed\n" + "0.1,0,0,0,1\n" * 20, "missing column time"),
    "too short": ("time,x,y,yaw,speed\n" + "".join(f"{0.1 * i},{0.1 * i},0,0,1\n" for i in range(1, 6)),
                  "too short: 5 rows"),
    "no completed lap": ("time,x,y,yaw,speed\n" + "".join(f"{0.1 * i},{0.1 * i},0,0,1\n" for i in range(1, 40)),
                         "no completed lap"),
    "NaN": ("time,x,y,yaw,speed\n" + "".join(f"{0.1 * i},{0.1 * i},0,0,1\n" for i in range(1, 20))
            + "2.0,nan,0,0,1\n", "line 21: non-finite value"),
    "time going back": ("time,x,y,yaw,speed\n" + "".join(f"{0.1 * i},{0.1 * i},0,0,1\n" for i in range(1, 20))
                        + "0.5,2,0,0,1\n", "line 21: time 0.5 s does not increase"),
    "text": ("time,x,y,yaw,speed\n0.1,a,b,c,d\n", "line 2: expected numbers"),
}


@pytest.mark.parametrize("case", list(BAD_LOGS))
def test_bad_lap_logs_change_nothing(runner: CliRunner, oval, tmp_path: Path, case: str) -> None:
    run = tmp_path / "run"
    [(pid, _)] = _ask(runner, run, "--track", "oval")
    text, phrase = BAD_LOGS[case]
    (tmp_path / "bad.csv").write_text(text, encoding="utf-8")
    before = _snapshot(run)
    line = _error_line(runner.invoke(cli.cli, ["tell", str(run), pid, "--lap-log", str(tmp_path / "bad.csv")]))
    assert phrase in line and "bad.csv" in line
    assert _snapshot(run) == before


@pytest.mark.slow
def test_three_outstanding_proposals(runner: CliRunner, oval, tmp_path: Path) -> None:
    # Three proposals at a time, told out of order; nine evaluations in all, no point proposed twice.
    run = tmp_path / "run"
    (tmp_path / "cfg.yaml").write_text(CONFIG, encoding="utf-8")
    told = []
    for round_ in range(3):
        args = ["--track", "oval", "--config", str(tmp_path / "cfg.yaml")] if round_ == 0 else []
        batch = _ask(runner, run, *args, "--count", "3")
        assert len(batch) == 3
        for pid, path in (batch[1], batch[2], batch[0]):
            theta = ParamsFile.load(path).theta
            scale = 0.75 + 0.2 * np.exp(-((theta.q_v - 20.0) / 15.0) ** 2)  # the "car" is fastest at q_v = 20
            log = reference_lap_log(oval.reference, 3.2, tmp_path / f"{pid}.csv", scale=scale)
            _ok(runner.invoke(cli.cli, ["tell", str(run), pid, "--lap-log", str(log)]))
            told.append(pid)
    records = read_log(run / LOG_NAME).records
    assert [f"{r.asked:04d}" for r in records] == told and len(told) == 9
    points = np.array([[r.x[k] for k in sorted(r.x)] for r in records])
    gaps = np.linalg.norm(points[:, None] - points[None], axis=-1) + np.eye(9)
    assert gaps.min() > 1e-6
    assert CarRun(run).outstanding == ()
    assert ParamsFile.load(run / "best.json").info["J"] == min(r.J for r in records)


# ------------------------------------------------------- the simulator as the car
def _drive(setup, problem, params: Path, log_path: Path) -> list[str]:
    theta = ParamsFile.load(params).theta
    funcs = load_stage_functions(setup.spec.formulation, setup.spec.friction_aware, compile=problem.compile,
                                 model=setup.spec.model, regularization=setup.spec.regularization)
    log = run_race(make_controller(setup, theta, funcs=funcs), setup.make_simulator(problem.simulator), setup.track,
                   setup.reference, problem.race)
    write_lap_log(log, log_path)
    failure = log.laps[-1].failure if log.laps else None
    return ["--lap-log", str(log_path)] + (["--failed", failure] if failure else [])


@pytest.mark.slow
@pytest.mark.codegen
def test_simulator_as_the_car_reproduces_vpbo_tune(runner: CliRunner, tmp_path: Path) -> None:
    # One proposal outstanding at a time: the log of ask/tell is the log of `vpbo tune --workers 1`,
    # record for record (all but the timings, the worker and the clock).
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(CONFIG, encoding="utf-8")
    n = 5
    _ok(runner.invoke(cli.cli, ["tune", "four_corners", "--iterations", str(n), "--config", str(cfg), "--out",
                                str(tmp_path / "tune"), "--validate-laps", "0", "--workers", "1"]))
    settings = TuningSettings.from_yaml(cfg)
    setup = make_setup(load_track("four_corners"), "vpmpcc", options=settings.setup)
    problem = TuningProblem.from_settings(setup, settings)
    car = tmp_path / "car"
    for i in range(n):
        [(pid, path)] = _ask(runner, car, *(["--track", "four_corners", "--config", str(cfg)] if i == 0 else []))
        _ok(runner.invoke(cli.cli, ["tell", str(car), pid, *_drive(setup, problem, path, tmp_path / f"{pid}.csv")]))
    tuned, driven = read_log(tmp_path / "tune" / LOG_NAME).records, read_log(car / LOG_NAME).records
    assert len(tuned) == len(driven) == n
    for a, b in zip(tuned, driven, strict=True):
        da, db = asdict(a), asdict(b)
        assert {k: v for k, v in da.items() if k not in TIMING} == {k: v for k, v in db.items() if k not in TIMING}
    assert (tmp_path / "tune" / "best.json").read_text() != ""
    assert ParamsFile.load(car / "best.json").theta == ParamsFile.load(tmp_path / "tune" / "best.json").theta
