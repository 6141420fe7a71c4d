"""`vpbo race` and params-file errors through the command line."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from vpbo import cli
from vpbo.planner.theta import ParamsFile, default_params


@pytest.fixture(scope="module")
def runner() -> CliRunner:
    cli._register()
    return CliRunner()


def test_race_writes_summary_log_and_figures(runner: CliRunner, tmp_path) -> None:
    res = runner.invoke(cli.cli, ["race", "--laps", "1", "--out", str(tmp_path), "--plot"])
    assert res.exit_code == 0, res.output
    assert "vehicle limits" in res.output and "1/1" in res.output
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["summary"]["laps_completed"] == 1
    for name in ("log.csv", "trajectory.png", "speed.png", "solve_time.png"):
        assert (tmp_path / name).stat().st_size > 0


def test_params_round_trip(tmp_path) -> None:
    p = default_params("vpmpcc")
    p.save(tmp_path / "best.json")
    assert ParamsFile.load(tmp_path / "best.json").theta == p.theta


def test_shipped_parameters_per_track() -> None:
    """Built-in tracks with tuned parameters get them; other tracks the generic default."""
    from vpbo.planner.theta import check_theta_range, tuned_tracks

    assert "four_corners" in tuned_tracks("vpmpcc")
    tuned = default_params("vpmpcc", "four_corners")
    generic = default_params("vpmpcc")
    assert tuned.track == "four_corners" and tuned.theta != generic.theta
    assert default_params("vpmpcc", "oval").theta == generic.theta
    assert default_params("mpcc", "four_corners").theta == default_params("mpcc").theta
    check_theta_range(tuned.theta)


@pytest.mark.parametrize(
    "mutate, phrase",
    [
        (lambda d: d["theta"].pop("gamma"), "missing parameter 'gamma'"),
        (lambda d: d["theta"].update(extra=1.0), "unknown parameter 'extra'"),
        (lambda d: d["theta"].update(q_con=99.0), "q_con = 99.0 is outside"),
        (lambda d: d.update(planner="pid"), "planner must be one of"),
        (lambda d: d.pop("theta"), "missing key 'theta'"),
    ],
)
def test_bad_params_file_one_line_error(runner: CliRunner, tmp_path, mutate, phrase: str) -> None:
    data = json.loads(default_params("vpmpcc").to_json())
    mutate(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("earlier result")
    res = runner.invoke(cli.cli, ["race", "--params", str(path), "--laps", "1", "--out", str(out)])
    assert res.exit_code == 2
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("vpbo: error:") and phrase in lines[0]
    assert str(path) in lines[0]
    assert (out / "keep.txt").read_text() == "earlier result"


def test_corrupt_params_json(runner: CliRunner, tmp_path) -> None:
    path = tmp_path / "best.json"
    path.write_text('{"planner": "vpmpcc", "theta": {')
    res = runner.invoke(cli.cli, ["race", "--params", str(path)])
    assert res.exit_code == 2 and "not valid JSON" in res.output


def test_unknown_track(runner: CliRunner) -> None:
    res = runner.invoke(cli.cli, ["race", "--track", "no_such_track", "--laps", "1"])
    assert res.exit_code == 2 and "vpbo: error:" in res.output


def test_params_file_that_is_not_utf8_is_one_clear_error(runner: CliRunner, tmp_path) -> None:
    path = tmp_path / "best.json"
    path.write_bytes(b"\xff\xfe{")
    r = runner.invoke(cli.cli, ["race", "--params", str(path), "--laps", "1", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2
    assert "not UTF-8 text" in r.output and r.output.count("\n") == 1


def test_a_failed_race_exits_3_after_writing_its_outputs(runner: CliRunner, tmp_path) -> None:
    """The paper's eq. (6) as printed leaves four_corners on the first lap with the shipped θ."""
    res = runner.invoke(cli.cli, ["race", "--as-printed", "--laps", "3", "--out", str(tmp_path), "--quiet"])
    assert res.exit_code == 3, res.output
    assert "stopped: " in res.stdout and "0/3" in res.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["summary"]["laps_completed"] == 0 and summary["summary"]["failure"] is not None
    assert summary["race"]["laps_requested"] == 3 and summary["race"]["options"]["as_printed"] is True
    assert (tmp_path / "log.csv").stat().st_size > 0


def test_params_from_another_track_are_raced_with_a_warning(runner: CliRunner, tmp_path) -> None:
    params = default_params("vpmpcc", "four_corners")
    path = tmp_path / "best.json"
    params.save(path)
    res = runner.invoke(cli.cli, ["race", "--track", "oval", "--params", str(path), "--laps", "1",
                                  "--out", str(tmp_path / "o"), "--quiet"])
    assert res.exit_code in (0, 3), res.output
    warnings = [ln for ln in res.stderr.splitlines() if ln.startswith("vpbo: warning:")]
    assert len(warnings) == 1 and "tuned on four_corners, not on oval" in warnings[0]
    res = runner.invoke(cli.cli, ["race", "--params", str(path), "--laps", "1", "--out", str(tmp_path / "p"),
                                  "--quiet"])
    assert res.exit_code == 0 and "vpbo: warning:" not in res.output


def test_quiet_race_prints_the_table_and_no_progress(runner: CliRunner, tmp_path) -> None:
    res = runner.invoke(cli.cli, ["race", "--laps", "1", "--out", str(tmp_path), "--quiet"])
    assert res.exit_code == 0 and res.stderr == ""
    assert "vehicle limits" in res.stdout
    res = runner.invoke(cli.cli, ["race", "--laps", "1", "--out", str(tmp_path)])
    assert res.exit_code == 0
    assert "set-up: reference line and vehicle limits of four_corners ..." in res.stderr
    assert "1/1" in res.stderr  # the bar, left on the screen at the end
