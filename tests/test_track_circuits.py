"""Generated circuits (vpbo.track.circuits) and loading them by name (vpbo.track.catalog)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vpbo.errors import TrackError
from vpbo.track import Track, load_track
from vpbo.track.catalog import suite_track_names
from vpbo.track.circuits import LENGTH_RANGE, SUITE_SEEDS, WIDTH_RANGE, circuit_suite, generate_circuit

DS = 0.05  # [m] sampling step along the centerline for the geometric checks


@pytest.fixture(scope="module")
def suite() -> list[Track]:
    """The development suite, generated once for the module (about 1 s per circuit)."""
    return circuit_suite()


def _samples(track: Track) -> np.ndarray:
    """Arc lengths [m] every DS along the centerline."""
    return np.arange(0.0, track.centerline.length, DS)


def _radius(track: Track) -> np.ndarray:
    """|R| [m] of the centerline at the samples."""
    k = track.centerline.curvature(_samples(track))
    return 1.0 / np.maximum(np.abs(k), 1e-12)


def _longest_run(mask: np.ndarray) -> float:
    """Length [m] of the longest run of True samples (the track is closed: the run may wrap)."""
    if mask.all():
        return mask.size * DS
    rolled = np.roll(mask, -int(np.argmin(mask)))  # start on a False sample so no run wraps
    best = run = 0
    for v in rolled:
        run = run + 1 if v else 0
        best = max(best, run)
    return best * DS


def test_generate_circuit_is_deterministic() -> None:
    """The same seed gives identical centerline nodes and widths (the seed is the layout's only input)."""
    a, b = generate_circuit(3), generate_circuit(3)
    np.testing.assert_array_equal(a.centerline.xy, b.centerline.xy)
    np.testing.assert_array_equal(a.w_left, b.w_left)
    np.testing.assert_array_equal(a.w_right, b.w_right)
    assert a.name == b.name == "circuit_3"
    assert a.source == "generated:circuit:seed=3"
    other = generate_circuit(4)
    assert other.centerline.xy.shape != a.centerline.xy.shape or not np.array_equal(other.centerline.xy,
                                                                                     a.centerline.xy)


@pytest.mark.parametrize("index", range(len(SUITE_SEEDS)))
def test_circuit_geometry(suite: list[Track], index: int) -> None:
    """Every suite circuit has the documented features: length in LENGTH_RANGE, total width in
    WIDTH_RANGE (1e-9 m), R >= 3.4 m everywhere (hairpins are drawn with R >= 3.5 m), a hairpin
    (R < 5.1 m), a fast sweeper (>= 5 m with 9 m < R < 20 m) and a counter-clockwise loop."""
    track = suite[index]
    seed = SUITE_SEEDS[index]
    assert track.name == f"circuit_{seed}"
    assert LENGTH_RANGE[0] <= track.length <= LENGTH_RANGE[1]
    s = _samples(track)
    width = track.width_left(s) + track.width_right(s)
    assert width.min() >= WIDTH_RANGE[0] - 1e-9
    assert width.max() <= WIDTH_RANGE[1] + 1e-9
    radius = _radius(track)
    assert radius.min() >= 3.4
    assert (radius < 5.1).any(), "no hairpin-like corner"
    assert _longest_run((radius > 9.0) & (radius < 20.0)) >= 5.0, "no fast sweeper"
    xy = track.centerline.position(s)
    x, y = xy[:, 0], xy[:, 1]
    area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    assert area > 0.0
    # Net heading change: the integral of the signed curvature is +2π (one left-hand loop), to 1e-3 rad.
    turning = float(np.sum(track.centerline.curvature(s))) * DS
    assert turning == pytest.approx(2.0 * math.pi, abs=1e-3)


def test_circuit_suite_is_eight_distinct_tracks(suite: list[Track]) -> None:
    """circuit_suite() is seeds 1..8, all different; suite_track_names() names the same tracks."""
    assert SUITE_SEEDS == tuple(range(1, 9))
    assert [t.name for t in suite] == [f"circuit_{k}" for k in range(1, 9)]
    assert suite_track_names() == [t.name for t in suite]
    lengths = [round(t.length, 6) for t in suite]
    assert len(set(lengths)) == 8


def test_load_track_generates_circuits_by_name() -> None:
    """load_track("circuit_3") is generate_circuit(3)."""
    loaded, generated = load_track("circuit_3"), generate_circuit(3)
    assert loaded.name == generated.name and loaded.source == generated.source
    np.testing.assert_array_equal(loaded.centerline.xy, generated.centerline.xy)
    np.testing.assert_array_equal(loaded.w_left, generated.w_left)
    np.testing.assert_array_equal(loaded.w_right, generated.w_right)


@pytest.mark.parametrize("name", ["circuit_0", "circuit_x", "circuit_01"])
def test_load_track_bad_circuit_names(name: str) -> None:
    """Seeds start at 1 and are decimal without a leading zero: anything else is one clear TrackError."""
    with pytest.raises(TrackError) as info:
        load_track(name)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"{name}: no such track file and not a built-in track")
    assert "circuit_<seed>" in msg


def test_file_named_like_a_circuit_takes_precedence(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A file called circuit_3 in the current directory is read as a track file, not generated: being a
    file without a track suffix, it is one clear error rather than a silently generated circuit."""
    load_track("oval").to_yaml(tmp_path / "circuit_3")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(TrackError, match=r"^circuit_3: unknown track file type ''"):
        load_track("circuit_3")


def test_file_named_like_a_circuit_with_suffix(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """circuit_3.yaml in the current directory is a track file, not the generated circuit."""
    oval = load_track("oval")
    oval.to_yaml(tmp_path / "circuit_3.yaml")
    monkeypatch.chdir(tmp_path)
    assert load_track("circuit_3.yaml").name == "oval"


@pytest.mark.parametrize("attempts", [0, -1])
def test_generate_circuit_needs_an_attempt(attempts: int) -> None:
    """max_attempts < 1 is a TrackError naming the value."""
    with pytest.raises(TrackError, match=f"^generate: max_attempts: must be an integer >= 1, got {attempts}$"):
        generate_circuit(1, max_attempts=attempts)
