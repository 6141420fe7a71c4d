"""Smoothing noisy centerlines on load (vpbo.geometry.smoothing, Track.from_arrays(smooth=...),
the ``smooth`` key, ``--smooth``) and the warning when a spline bows between sparse points."""

from __future__ import annotations

import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from helpers_track import circle_points, yaml_track
from vpbo import cli
from vpbo.errors import TrackError, TrackWarning
from vpbo.geometry.smoothing import smooth_loop, spline_bowing
from vpbo.raceline import compute_raceline
from vpbo.track import Track, builtin_track_names, load_track
from vpbo.vehicle import VehicleParams


def noisy_samples(track: Track, spacing: float, sigma: float, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The centerline resampled every ``spacing`` m with Gaussian noise ``sigma`` m on each coordinate."""
    n = int(round(track.length / spacing))
    s = np.arange(n) * (track.length / n)
    rng = np.random.default_rng(seed)
    return track.centerline.position(s) + rng.normal(0.0, sigma, (n, 2)), track.width_left(s), track.width_right(s)


def stadium(step_deg: float) -> np.ndarray:
    """A hand-made track: two 10 m straights given only by their ends, semicircles of 3 m every ``step_deg``."""
    a = np.deg2rad(np.arange(-90.0, 90.0 + 1e-9, step_deg))
    right = np.column_stack([10 + 3 * np.cos(a), 3 + 3 * np.sin(a)])
    left = np.column_stack([-3 * np.cos(a), 3 - 3 * np.sin(a)])
    return np.vstack([right, left])


# ------------------------------------------------------------- the smoother
def test_smooth_loop_keeps_the_rms_bound_and_removes_most_of_the_noise() -> None:
    # Circle of 5 m radius, 200 points, 5 cm of radial noise: the smoothed points must keep an RMS
    # distance <= 5 cm from the input and sit much closer to the true circle than the input does.
    rng = np.random.default_rng(3)
    pts = circle_points(5.0, 200)
    noise = rng.normal(0.0, 0.05, 200)
    noisy = pts * (1.0 + noise / 5.0)[:, None]
    fit = smooth_loop(noisy, 0.05)
    assert fit.rms <= 0.05 + 1e-12
    assert fit.rms == pytest.approx(0.05, rel=0.02)  # the bound is used, not undershot
    radial = np.linalg.norm(fit.xy, axis=1) - 5.0
    assert np.sqrt(np.mean(radial**2)) < 0.02  # noise 5 cm -> under 2 cm
    # a smoothing spline shrinks a circle by about lam * kappa^3 -- far below the noise here
    assert abs(np.mean(radial)) < 0.01


def test_smooth_loop_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="tolerance"):
        smooth_loop(circle_points(5.0, 20), 0.0)
    with pytest.raises(ValueError, match="K >= 4"):
        smooth_loop(circle_points(5.0, 3), 0.05)


# -------------------------------------------------- noisy built-in tracks
@pytest.fixture(scope="module")
def vehicle() -> VehicleParams:
    return VehicleParams()


@pytest.mark.parametrize("name", builtin_track_names())
def test_noisy_builtin_folds_without_smoothing_and_loads_within_2_percent_with_it(name: str, vehicle) -> None:
    # Every built-in track resampled at 0.5 m with 5 cm Gaussian noise per coordinate (seeded). The
    # interpolating spline turns the noise into curvature spikes (a boundary would fold over: its width
    # is clipped there, and the one warning says how to smooth); smoothing with tolerance 0.05 m loads it
    # cleanly, and the limit lap is within 2 % (measured: -0.5, -0.2, -0.5 % for four_corners, oval, technical).
    clean = load_track(name)
    xy, wl, wr = noisy_samples(clean, 0.5, 0.05, seed=0)
    with pytest.warns(TrackWarning, match=r"would fold over.*--smooth 0\.05") as record:
        Track.from_arrays(name, xy, wl, wr)
    assert len(record) == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error", TrackWarning)
        smoothed = Track.from_arrays(name, xy, wl, wr, smooth=0.05)
    reference = compute_raceline(clean, vehicle).lap_time
    assert compute_raceline(smoothed, vehicle).lap_time == pytest.approx(reference, rel=0.02)
    _, d = clean.project(smoothed.centerline.xy)
    assert np.max(np.abs(d)) < 0.2  # never farther from the true centerline than 4 sigma


def test_sparse_noisy_oval_at_5m_loads_within_2_percent(vehicle) -> None:
    # The 5 m samples of a surveyed circuit, on the oval (radius 4.4 m): measured -0.4 % with smoothing.
    clean = load_track("oval")
    xy, wl, wr = noisy_samples(clean, 5.0, 0.05, seed=0)
    smoothed = Track.from_arrays("oval", xy, wl, wr, smooth=0.05)
    reference = compute_raceline(clean, vehicle).lap_time
    assert compute_raceline(smoothed, vehicle).lap_time == pytest.approx(reference, rel=0.02)


# ---------------------------------------------------------- files and CLI
def test_yaml_smooth_key_and_load_track_override(tmp_path: Path) -> None:
    clean = load_track("technical")
    xy, _, _ = noisy_samples(clean, 0.5, 0.05, seed=1)
    plain = yaml_track(tmp_path / "plain.yaml", xy, wl=0.85, wr=0.85)
    with pytest.warns(TrackWarning, match="would fold over"):
        load_track(plain)
    assert load_track(plain, smooth=0.05).length == pytest.approx(clean.length, rel=0.01)
    keyed = yaml_track(tmp_path / "keyed.yaml", xy, extra="smooth: 0.05\n", wl=0.85, wr=0.85)
    track = load_track(keyed)
    assert track.length == pytest.approx(clean.length, rel=0.01)
    # saving writes the smoothed nodes, which load back as they are
    track.to_yaml(tmp_path / "saved.yaml")
    again = load_track(tmp_path / "saved.yaml")
    np.testing.assert_allclose(again.centerline.xy, track.centerline.xy, atol=2e-6)


@pytest.mark.parametrize("value, shown", [("-0.1", "-0.1"), ("yes", "True"), ("fine", "'fine'"), (".nan", "nan")])
def test_bad_smooth_key(tmp_path: Path, value: str, shown: str) -> None:
    p = yaml_track(tmp_path / "bad.yaml", circle_points(5.0, 40), extra=f"smooth: {value}\n")
    with pytest.raises(TrackError, match=re.escape(f"bad.yaml: smooth [m]: must be a number > 0, got {shown}")):
        load_track(p)


def test_cli_smooth_option_and_fold_warning(tmp_path: Path) -> None:
    clean = load_track("four_corners")
    xy, wl, wr = noisy_samples(clean, 0.5, 0.05, seed=0)
    csv = tmp_path / "noisy.csv"
    csv.write_text("x,y,w_right,w_left\n" + "".join(f"{x:.9f},{y:.9f},{r:.9f},{l:.9f}\n" for (x, y), r, l
                                                      in zip(xy, wr, wl)), encoding="utf-8")
    cli._register()
    runner = CliRunner()
    bad = runner.invoke(cli.cli, ["tracks", "info", str(csv)])
    assert bad.exit_code == 0, bad.output  # loads, its widths clipped in the noise's spikes
    lines = [ln for ln in bad.output.splitlines() if "warning" in ln]
    assert len(lines) == 1 and "would fold over" in lines[0] and "--smooth" in lines[0]
    good = runner.invoke(cli.cli, ["tracks", "info", str(csv), "--smooth", "0.05"])
    assert good.exit_code == 0, good.output
    assert "warning" not in good.output
    assert "length:" in good.output


# ------------------------------------------------------------------ bowing
@pytest.mark.parametrize("step, bow", [(45.0, 0.55), (15.0, 0.18)])
def test_bowing_between_sparse_points_warns(step: float, bow: float) -> None:
    # The straights of the stadium are given by their ends only; the spline carries the semicircles'
    # curvature into them. The bow is measured on the loaded track (projection of the true straight).
    pts = stadium(step)
    with pytest.warns(TrackWarning, match=r"bows (\d\.\d\d) m off the straight line between points") as rec:
        track = Track.from_arrays("stadium", pts, 0.8, 0.8)
    _, d = track.project(np.column_stack([np.linspace(0.5, 9.5, 91), np.zeros(91)]))
    assert np.max(np.abs(d)) == pytest.approx(bow, abs=0.01)
    reported = float(str(rec[0].message).split("bows ")[1].split(" m")[0])
    assert reported == pytest.approx(np.max(np.abs(d)), abs=0.01)


def test_dense_straights_do_not_warn() -> None:
    # The same stadium with its straights sampled every 1 m: no sparse gap, no warning.
    a = np.deg2rad(np.arange(-90.0, 90.0 + 1e-9, 15.0))
    line = np.column_stack([np.arange(1.0, 10.0), np.zeros(9)])
    pts = np.vstack([np.column_stack([10 + 3 * np.cos(a), 3 + 3 * np.sin(a)]), line[::-1] * [1, 0] + [0, 6],
                     np.column_stack([-3 * np.cos(a), 3 - 3 * np.sin(a)]), line])
    assert spline_bowing(pts, Track.from_arrays("s", pts, 0.8, 0.8).centerline.xy) is None
    with warnings.catch_warnings():
        warnings.simplefilter("error", TrackWarning)
        for name in builtin_track_names():
            load_track(name)


def test_cli_prints_the_bowing_warning_on_one_line(tmp_path: Path) -> None:
    p = yaml_track(tmp_path / "stadium.yaml", stadium(45.0), wl=0.8, wr=0.8)
    cli._register()
    res = CliRunner().invoke(cli.cli, ["tracks", "info", str(p)])
    assert res.exit_code == 0
    warning = [ln for ln in res.output.splitlines() if ln.startswith("vpbo: warning:")]
    assert len(warning) == 1 and "bows 0.55 m" in warning[0]
    assert math.isfinite(float(res.output.split("length:")[1].split("m")[0]))


# ------------------------------------------------------------ tuning runs
def test_a_tuning_run_records_the_smoothing(tmp_path: Path) -> None:
    import json

    from conftest import Bowl
    from vpbo.bo import OptimizerConfig
    from vpbo.errors import LogError
    from vpbo.race import make_setup
    from vpbo.tuning import TuningProblem, TuningSettings, TuningStudy

    settings = TuningSettings(optimizer=OptimizerConfig(n_initial=2, n_candidates=64, n_restarts_optimizer=0))
    smoothed = make_setup(load_track("oval", smooth=0.05), "vpmpcc")
    assert smoothed.track.smooth == 0.05 and load_track("oval").smooth is None
    space = TuningProblem.from_settings(smoothed, settings).space
    with TuningStudy(smoothed, settings, tmp_path, evaluator=Bowl(space)) as study:
        study.run(2)
    assert json.loads((tmp_path / "settings.json").read_text())["track_smooth"] == 0.05
    plain = make_setup(load_track("oval"), "vpmpcc")
    with pytest.raises(LogError, match="started with track_smooth = 0.05"):
        TuningStudy(plain, settings, tmp_path, resume=True, evaluator=Bowl(space))
    with TuningStudy(smoothed, settings, tmp_path, resume=True, evaluator=Bowl(space)) as study:
        assert study.n_evaluations == 2
    # the command line takes the smoothing from the run when --resume is given without --smooth
    cli._register()
    runner = CliRunner()
    out = tmp_path / "cli"
    args = ["tune", "oval", "--iterations", "0", "--validate-laps", "0", "--out", str(out)]
    assert runner.invoke(cli.cli, [*args, "--smooth", "0.05"]).exit_code == 0
    res = runner.invoke(cli.cli, [*args, "--resume"])
    assert res.exit_code == 0, res.output
    other = runner.invoke(cli.cli, [*args, "--resume", "--smooth", "0.07"])
    assert other.exit_code == 2 and "track_smooth = 0.05, now 0.07" in other.output
