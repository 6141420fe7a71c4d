"""Tests of the minimum-curvature line, its velocity profile and ``vpbo raceline``."""

from __future__ import annotations

import math

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.optimize import brentq

from vpbo.errors import ConfigError, TrackError
from vpbo.export import write_f1tenth_raceline
from vpbo.raceline import CSV_HEADER, Raceline, compute_raceline, min_curvature_offsets, velocity_profile
from vpbo.track import Track, load_track
from vpbo.vehicle import G, VehicleParams

VEHICLE = VehicleParams()
CLEAR = 0.5 * VEHICLE.width + 0.1


def _circle_track(radius: float, half_width: float = 0.8) -> Track:
    theta = np.linspace(0.0, 2.0 * np.pi, 400, endpoint=False)
    xy = radius * np.column_stack([np.cos(theta), np.sin(theta)])
    return Track.from_arrays("circle", xy, half_width, half_width)


def _sq_curvature(line: Raceline) -> float:
    """Integral of kappa^2 over the lap [1/m]."""
    return float(np.sum(line.kappa**2) * line.length / len(line.s))


@pytest.fixture(scope="module", params=["oval", "four_corners"])
def lines(request: pytest.FixtureRequest) -> tuple[Track, Raceline, Raceline]:
    track = load_track(request.param)
    return track, compute_raceline(track), compute_raceline(track, kind="centerline")


# ------------------------------------------------------------------ profile
@pytest.mark.parametrize("friction_scale", [1.0, 0.8])
def test_circle_speed_is_the_cornering_limit(friction_scale: float) -> None:
    radius = 5.0
    line = compute_raceline(
        _circle_track(radius), VEHICLE, kind="centerline", friction_scale=friction_scale
    )
    expected = math.sqrt(friction_scale * VEHICLE.mu * G * radius)
    assert expected < VEHICLE.v_max
    np.testing.assert_allclose(line.v, expected, rtol=0.01)
    assert line.lap_time == pytest.approx(2.0 * math.pi * radius / expected, rel=0.01)
    assert line.length == pytest.approx(2.0 * math.pi * radius, rel=1e-4)


def test_circle_speed_capped_by_top_speed() -> None:
    vehicle = VEHICLE.with_overrides(v_max=4.0)
    s = np.arange(300) * 0.1
    v, ax = velocity_profile(s, np.full_like(s, 0.2), vehicle, length=30.0)
    np.testing.assert_allclose(v, 4.0, rtol=1e-9)
    np.testing.assert_allclose(ax, 0.0, atol=1e-9)


def test_straight_acceleration_matches_the_drive_limit_integral() -> None:
    # Without drag and with grip above the drive limit, a = A (1 - v / V) from
    # rest gives s(v) = (V / A) (-v - V ln(1 - v / V)).
    vehicle = VEHICLE.with_overrides(mu=2.0, drag=0.0)
    big_a, big_v = vehicle.accel_max, vehicle.accel_zero_speed
    ds = 0.1
    s = np.arange(201) * ds
    v, ax = velocity_profile(s, np.zeros_like(s), vehicle, closed=False)
    assert v[0] == 0.0
    for dist in (5.0, 10.0, 20.0):
        exact = brentq(
            lambda x, d=dist: (big_v / big_a) * (-x - big_v * math.log(1.0 - x / big_v)) - d,
            1e-9,
            big_v * (1.0 - 1e-12),
        )
        assert v[int(round(dist / ds))] == pytest.approx(exact, rel=5e-3)
    np.testing.assert_allclose(ax[:-1], vehicle.drive_accel_limit(v[:-1]), rtol=1e-9)


def test_straight_braking_into_a_corner_is_exact() -> None:
    # The last node is a corner of radius 1 m; before it the car brakes at
    # brake_max (no drag, straight): v^2 = v_end^2 + 2 b (s_end - s).
    vehicle = VEHICLE.with_overrides(mu=2.0, drag=0.0)
    s = np.arange(301) * 0.1
    kappa = np.zeros_like(s)
    kappa[-1] = 1.0
    v, _ = velocity_profile(s, kappa, vehicle, closed=False, v_start=5.0)
    v_end = math.sqrt(vehicle.a_lat_max * 1.0)
    assert v[-1] == pytest.approx(v_end, rel=1e-12)
    expected = np.sqrt(v_end**2 + 2.0 * vehicle.brake_max * (s[-1] - s))
    zone = np.flatnonzero(np.isclose(v, expected, rtol=1e-9))
    assert zone.size > 30 and zone[-1] == len(s) - 1
    np.testing.assert_allclose(v[zone], expected[zone], rtol=1e-9)
    assert np.all(v <= expected + 1e-9)


@pytest.mark.parametrize("friction_scale", [1.0, 0.9])
def test_profile_respects_the_friction_ellipse(friction_scale: float) -> None:
    track = load_track("four_corners")
    line = compute_raceline(track, VEHICLE, friction_scale=friction_scale)
    a_lat = friction_scale * VEHICLE.a_lat_max
    a_tyre = line.ax + VEHICLE.drag / VEHICLE.mass * line.v**2
    a_y = line.v**2 * np.abs(line.kappa)
    semi = np.where(
        a_tyre >= 0.0,
        np.minimum(VEHICLE.drive_accel_limit(line.v), a_lat),
        min(VEHICLE.brake_max, a_lat),
    )
    assert np.all((a_tyre / semi) ** 2 + (a_y / a_lat) ** 2 <= 1.0 + 1e-6)
    assert np.all(np.hypot(a_tyre, a_y) <= a_lat * (1.0 + 1e-6))
    assert np.all(line.v <= VEHICLE.v_max)
    assert np.all(a_tyre >= -VEHICLE.brake_max * (1.0 + 1e-9))


def test_profile_is_periodic_at_the_seam() -> None:
    line = compute_raceline(load_track("four_corners"))
    ds_close = line.length - line.s[-1]
    assert line.v[-1] ** 2 + 2.0 * line.ax[-1] * ds_close == pytest.approx(line.v[0] ** 2)
    assert abs(line.v[0] - line.v[-1]) <= 0.2
    # Starting the lap elsewhere gives the same profile, shifted.
    for shift in (1, 137, len(line.s) // 2):
        v_rot, _ = velocity_profile(
            line.s, np.roll(line.kappa, -shift), VEHICLE, length=line.length
        )
        np.testing.assert_allclose(v_rot, np.roll(line.v, -shift), atol=1e-6)


def test_profile_rejects_bad_input() -> None:
    s = np.arange(10) * 0.1
    k = np.zeros(10)
    with pytest.raises(ConfigError):
        velocity_profile(s[::-1], k, VEHICLE)
    with pytest.raises(ConfigError):
        velocity_profile(s, k[:5], VEHICLE)
    with pytest.raises(ConfigError):
        velocity_profile(s, k, VEHICLE, friction_scale=0.0)
    with pytest.raises(ConfigError):
        velocity_profile(s, k, VEHICLE, v_start=1.0)
    with pytest.raises(ConfigError):
        velocity_profile(s, k, VEHICLE, length=0.5)


# ----------------------------------------------------------- the line itself
def test_mincurv_is_shorter_and_smoother_than_the_centerline(
    lines: tuple[Track, Raceline, Raceline],
) -> None:
    track, line, center = lines
    assert line.kind == "mincurv" and center.kind == "centerline"
    assert center.length == pytest.approx(track.length, rel=1e-4)
    assert line.length < center.length
    assert _sq_curvature(line) < 0.9 * _sq_curvature(center)
    if track.name == "four_corners":
        assert np.max(np.abs(line.kappa)) < 0.8 * np.max(np.abs(center.kappa))
    spacing = np.diff(line.s)
    np.testing.assert_allclose(spacing, line.length / len(line.s), rtol=1e-9)
    assert spacing[0] == pytest.approx(0.1, rel=0.05)


def test_mincurv_peak_curvature_on_the_oval_is_bounded() -> None:
    # The linearised objective cuts the oval's long constant-radius turns, so
    # the peak curvature may exceed the centerline's, but not by much.
    track = load_track("oval")
    line = compute_raceline(track)
    center = compute_raceline(track, kind="centerline")
    assert np.max(np.abs(line.kappa)) < 1.3 * np.max(np.abs(center.kappa))


def test_mincurv_stays_inside_with_margin(lines: tuple[Track, Raceline, Raceline]) -> None:
    track, line, _ = lines
    s_c, d_c = track.project(np.column_stack([line.x, line.y]))
    assert np.all(d_c <= track.width_left(s_c) - CLEAR + 1e-3)
    assert np.all(d_c >= -track.width_right(s_c) + CLEAR - 1e-3)
    assert np.all(line.d_left >= CLEAR - 1e-3)
    assert np.all(line.d_right >= CLEAR - 1e-3)
    np.testing.assert_allclose(
        line.d_left + line.d_right, track.width_left(s_c) + track.width_right(s_c), atol=1e-9
    )
    assert np.min(np.minimum(line.d_left, line.d_right)) < CLEAR + 0.01


def test_mincurv_laps_faster_than_the_centerline(lines: tuple[Track, Raceline, Raceline]) -> None:
    _, line, center = lines
    assert line.lap_time < 0.95 * center.lap_time
    assert line.mean_speed == pytest.approx(line.length / line.lap_time)
    assert line.max_speed == pytest.approx(float(np.max(line.v)))


def test_lower_friction_laps_slower() -> None:
    track = load_track("four_corners")
    full = compute_raceline(track, friction_scale=1.0)
    derated = compute_raceline(track, friction_scale=0.9)
    np.testing.assert_allclose(derated.x, full.x)
    assert derated.lap_time > full.lap_time
    assert np.all(derated.v <= full.v + 1e-9)
    assert derated.friction_scale == 0.9


def test_offsets_are_within_bounds() -> None:
    track = load_track("four_corners")
    offsets = min_curvature_offsets(track, 0.1)
    assert offsets.shape == track.centerline.s.shape
    assert np.all(offsets <= track.w_left - CLEAR + 1e-4)
    assert np.all(offsets >= -track.w_right + CLEAR - 1e-4)
    line = compute_raceline(track)
    points = track.centerline.to_cartesian(track.centerline.s, offsets)
    _, dist = line.curve.project(points)
    assert np.max(np.abs(dist)) < 5e-3


def test_centerline_kind_follows_the_centerline() -> None:
    track = load_track("oval")
    line = compute_raceline(track, kind="centerline")
    np.testing.assert_allclose(line.d_left, track.width_left(0.0), atol=1e-3)
    np.testing.assert_allclose(line.d_right, track.width_right(0.0), atol=1e-3)
    assert line.track_name == "oval"


def test_raceline_accessors() -> None:
    line = compute_raceline(load_track("oval"))
    np.testing.assert_allclose(line.speed(line.s), line.v)
    np.testing.assert_allclose(line.speed(line.s + line.length), line.v)
    mid = 0.5 * (line.s[3] + line.s[4])
    assert line.speed(mid) == pytest.approx(0.5 * (line.v[3] + line.v[4]))
    assert line.speed(line.length - 1e-12) == pytest.approx(line.v[0], abs=1e-6)
    d_left, d_right = line.corridor(line.s)
    np.testing.assert_allclose(d_left, line.d_left)
    np.testing.assert_allclose(d_right, line.d_right)
    assert line.t[0] == 0.0 and np.all(np.diff(line.t) > 0.0)
    assert line.lap_time > line.t[-1]
    summary = line.summary()
    assert set(summary) >= {"length", "lap_time", "mean_speed", "max_speed", "friction_scale", "kind"}
    assert summary["lap_time"] == line.lap_time
    with pytest.raises(ValueError):
        line.v[0] = 1.0


def test_csv_round_trip(tmp_path) -> None:
    line = compute_raceline(load_track("oval"))
    path = tmp_path / "out" / "line.csv"
    write_f1tenth_raceline(line, path)
    text = path.read_text(encoding="utf-8")
    assert text.splitlines()[0] == CSV_HEADER
    data = np.loadtxt(path, delimiter=";", comments="#")
    assert data.shape == (len(line.s), 7)
    for col, values in enumerate([line.s, line.x, line.y, line.psi, line.kappa, line.v, line.ax]):
        np.testing.assert_allclose(data[:, col], values, atol=1e-6)


def test_bad_settings_are_errors() -> None:
    track = load_track("oval")
    with pytest.raises(ConfigError):
        compute_raceline(track, kind="shortest")  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        compute_raceline(track, friction_scale=1.5)
    with pytest.raises(ConfigError):
        compute_raceline(track, margin=-0.1)
    with pytest.raises(TrackError, match="too narrow"):
        compute_raceline(_circle_track(5.0, half_width=0.2))


# --------------------------------------------------------------------- CLI
def test_cli_writes_plot_and_csv(tmp_path) -> None:
    from vpbo import cli

    cli._register()
    png, csv = tmp_path / "x.png", tmp_path / "x.csv"
    result = CliRunner().invoke(
        cli.cli, ["raceline", "four_corners", "--plot", str(png), "--csv", str(csv)]
    )
    assert result.exit_code == 0, result.output
    assert "limit lap time" in result.output
    lap = float(result.output.split("limit lap time:")[1].split()[0])
    assert lap == pytest.approx(compute_raceline(load_track("four_corners")).lap_time, abs=1e-3)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert csv.read_text(encoding="utf-8").startswith(CSV_HEADER + "\n")


def test_cli_reports_errors_in_one_line(tmp_path) -> None:
    from vpbo import cli

    cli._register()
    runner = CliRunner()
    result = runner.invoke(cli.cli, ["raceline", "four_corners", "--friction-scale", "2"])
    assert result.exit_code == 2
    assert "friction_scale" in result.output
    result = runner.invoke(cli.cli, ["raceline", "oval", "--plot", str(tmp_path / "x.nope")])
    assert result.exit_code == 2
    assert "unknown image type" in result.output
    assert not (tmp_path / "x.nope").exists()
