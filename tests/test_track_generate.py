"""Track generation (vpbo.track.generate): layouts from straights and turns, seeded random tracks."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from vpbo.cli import _register, cli
from vpbo.errors import TrackError
from vpbo.track import Straight, Track, Turn, builtin_layouts, centerline_from_segments, generate_track, load_track


def test_rounded_square_length_and_radius() -> None:
    # Four 5 m straights and four sharp quarter circles of radius 2 m:
    # length 4 * 5 + 2 * pi * 2, curvature 1/2 in the corners (the spline
    # overshoots right at the curvature jumps, so compare the median).
    segs = [Straight(5.0), Turn(math.pi / 2, 2.0, 0.0)] * 4
    pts = centerline_from_segments(segs, spacing=0.1)
    t = Track.from_arrays("square", pts, 0.5, 0.5)
    assert t.length == pytest.approx(20.0 + 4.0 * math.pi, rel=2e-3)
    k = t.centerline.curvature(t.centerline.s)
    assert np.median(k[k > 0.25]) == pytest.approx(0.5, rel=0.01)
    assert np.sum(k > 0.25) * t.length / len(k) == pytest.approx(4.0 * math.pi, abs=0.3)


def test_ramped_turn_peak_curvature_and_closure() -> None:
    # With ramps the closing straights are solved for; peak curvature stays 1/r.
    segs = [
        Straight(8.0),
        Turn(math.pi / 2, 3.0, 1.5),
        Straight(6.0),
        Turn(math.pi / 2, 3.0, 1.5),
        Straight(0.0),
        Turn(math.pi / 2, 3.0, 1.5),
        Straight(0.0),
        Turn(math.pi / 2, 3.0, 1.5),
    ]
    pts = centerline_from_segments(segs, spacing=0.05, close_with=(4, 6))
    # Symmetry: the solved straights equal the given opposite ones.
    c = Track.from_arrays("r", pts, 0.5, 0.5).centerline
    assert c.length == pytest.approx(2 * (8.0 + 6.0) + 4 * (3.0 * math.pi / 2 + 1.5), rel=1e-3)
    assert np.max(c.curvature(c.s)) == pytest.approx(1.0 / 3.0, rel=0.01)


def test_segments_errors() -> None:
    with pytest.raises(ValueError, match="add up"):
        centerline_from_segments([Straight(1.0), Turn(math.pi, 1.0)])
    with pytest.raises(ValueError, match="does not close"):
        centerline_from_segments(
            [Straight(5.0), Turn(math.pi, 2.0), Straight(3.0), Turn(math.pi, 2.0)]
        )
    with pytest.raises(ValueError, match="parallel"):
        centerline_from_segments(
            [Straight(5.0), Turn(math.pi, 2.0), Straight(3.0), Turn(math.pi, 2.0)],
            close_with=(0, 2),
        )


def test_same_seed_same_track() -> None:
    a, b = generate_track(7), generate_track(7)
    assert a.name == b.name == "random_7"
    np.testing.assert_array_equal(a.centerline.xy, b.centerline.xy)
    np.testing.assert_array_equal(a.w_left, b.w_left)
    c = generate_track(8)
    assert c.centerline.xy.shape != a.centerline.xy.shape or not np.allclose(
        c.centerline.xy, a.centerline.xy
    )


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 11, 12345])
def test_generated_tracks_valid(seed: int) -> None:
    width, min_radius, mean_radius = 1.8, 2.0, 10.0
    t = generate_track(seed, width=width, min_radius=min_radius, mean_radius=mean_radius)
    c = t.centerline
    s = np.linspace(0.0, c.length, 8 * len(c.s), endpoint=False)
    r_min = 1.0 / np.max(np.abs(c.curvature(s)))
    assert r_min >= min_radius * 0.999
    assert r_min > width / 2
    np.testing.assert_allclose(t.w_left + t.w_right, width)
    assert 0.4 * 2 * math.pi * mean_radius < t.length < 1.6 * 2 * math.pi * mean_radius
    # Round trip through a file re-validates it.
    assert Track.from_arrays("copy", c.xy, t.w_left, t.w_right).length == pytest.approx(
        t.length, rel=1e-6
    )


def test_generate_width_option() -> None:
    t = generate_track(4, width=1.2)
    np.testing.assert_allclose(t.w_left, 0.6)


def test_generate_bad_arguments() -> None:
    with pytest.raises(TrackError, match="n_control"):
        generate_track(0, n_control=3)
    with pytest.raises(TrackError, match="width"):
        generate_track(0, width=-1.0)
    with pytest.raises(TrackError, match="no valid track for seed 0 in 3 attempts"):
        generate_track(0, min_radius=50.0, max_attempts=3)


def test_cli_generate(tmp_path: Path) -> None:
    _register()
    runner = CliRunner()
    out = tmp_path / "gen.yaml"
    result = runner.invoke(cli, ["tracks", "generate", "--seed", "5", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "random_5" in result.stdout and str(out) in result.stdout
    t = Track.from_yaml(out)
    assert t.name == "random_5"
    assert f"{t.length:.2f} m" in result.stdout
    first = out.read_text()
    runner.invoke(cli, ["tracks", "generate", "--seed", "5", "--out", str(out)])
    assert out.read_text() == first
    bad = runner.invoke(
        cli, ["tracks", "generate", "--seed", "5", "--out", str(tmp_path / "x.txt")]
    )
    assert bad.exit_code == 2 and "x.txt" in bad.stderr


def test_builtin_tracks_match_their_layouts() -> None:
    for name, layout in builtin_layouts().items():
        shipped = load_track(name)
        rebuilt = Track.from_arrays(name, layout.points(0.25), layout.half_width, layout.half_width)
        assert rebuilt.length == pytest.approx(shipped.length, abs=1e-3)
        np.testing.assert_allclose(rebuilt.centerline.xy, shipped.centerline.xy, atol=1e-3)
        np.testing.assert_allclose(shipped.w_left, layout.half_width)
