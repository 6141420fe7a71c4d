"""ClosedCurve: arc length, curvature, normals, Frenet projection, unwrap."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vpbo.geometry import ClosedCurve, wrap_angle, wrap_offset
from vpbo.track import load_track

R = 5.0


def circle_points(radius: float, n: int, ccw: bool = True) -> np.ndarray:
    th = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    if not ccw:
        th = -th
    return np.column_stack([radius * np.cos(th), radius * np.sin(th)])


@pytest.fixture(scope="module")
def circle() -> ClosedCurve:
    return ClosedCurve.from_points(circle_points(R, 200))


@pytest.fixture(scope="module")
def four_corners() -> ClosedCurve:
    return load_track("four_corners").centerline


def ds(curve: ClosedCurve, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Shortest signed distance along the loop from b to a [m]."""
    L = curve.length
    return (np.asarray(a) - np.asarray(b) + 0.5 * L) % L - 0.5 * L


def test_circle_length_and_curvature(circle: ClosedCurve) -> None:
    assert circle.length == pytest.approx(2.0 * math.pi * R, rel=1e-4)
    s = np.linspace(0.0, circle.length, 997)
    np.testing.assert_allclose(circle.curvature(s), 1.0 / R, rtol=1e-3)


def test_circle_normal_points_to_centre_ccw(circle: ClosedCurve) -> None:
    s = np.linspace(0.0, circle.length, 311, endpoint=False)
    p = circle.position(s)
    np.testing.assert_allclose(circle.normal(s), -p / R, atol=1e-4)
    t = circle.tangent(s)
    np.testing.assert_allclose(np.linalg.norm(t, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", t, circle.normal(s)), 0.0, atol=1e-12)


def test_clockwise_circle_negative_curvature_normal_outward() -> None:
    c = ClosedCurve.from_points(circle_points(R, 200, ccw=False))
    s = np.linspace(0.0, c.length, 101, endpoint=False)
    np.testing.assert_allclose(c.curvature(s), -1.0 / R, rtol=1e-3)
    np.testing.assert_allclose(c.normal(s), c.position(s) / R, atol=1e-4)


def test_heading_of_circle(circle: ClosedCurve) -> None:
    # Starting at (R, 0) heading +y: heading(s) = pi/2 + s/R.
    s = np.array([0.0, 0.25, 0.5]) * circle.length
    expected = np.angle(np.exp(1j * (math.pi / 2 + s / R)))
    np.testing.assert_allclose(circle.heading(s), expected, atol=1e-4)


def test_nodes_evenly_spaced_in_true_arc_length(circle: ClosedCurve) -> None:
    m = len(circle.s)
    assert circle.s[0] == 0.0
    assert m * (circle.s[1] - circle.s[0]) == pytest.approx(circle.length, rel=1e-12)
    assert circle.length / m == pytest.approx(0.1, rel=0.01)
    # node i sits at angle s_i / R on the circle.
    ang = np.arctan2(circle.xy[:, 1], circle.xy[:, 0]) % (2 * math.pi)
    np.testing.assert_allclose(ang * R, circle.s, atol=1e-5)


def test_spacing_none_keeps_point_count_and_closing_point_optional() -> None:
    pts = circle_points(R, 40)
    a = ClosedCurve.from_points(pts, spacing=None)
    b = ClosedCurve.from_points(np.vstack([pts, pts[:1]]), spacing=None)
    assert len(a.s) == 40 and len(b.s) == 40
    np.testing.assert_allclose(a.xy, b.xy, atol=1e-12)


def test_vectorised_shapes_and_wrapping(circle: ClosedCurve) -> None:
    s = np.zeros((3, 4))
    assert circle.position(s).shape == (3, 4, 2)
    assert circle.curvature(s).shape == (3, 4)
    L = circle.length
    np.testing.assert_allclose(circle.position(-1.0), circle.position(L - 1.0), atol=1e-12)
    np.testing.assert_allclose(circle.position(2 * L + 1.0), circle.position(1.0), atol=1e-12)
    w = circle.wrap(np.array([-1e-12, L, 3 * L + 0.5]))
    assert np.all((w >= 0) & (w < L))
    s_out, d_out = circle.project(np.zeros((3, 4, 2)) + [R + 1.0, 0.0])
    assert s_out.shape == (3, 4) and d_out.shape == (3, 4)
    np.testing.assert_allclose(d_out, -1.0, atol=1e-9)


def test_project_at_seam(circle: ClosedCurve) -> None:
    # Points just before and after the start at (R, 0), one inside, one outside.
    eps = 1e-3
    pts = np.array([[R - 0.5, -eps * (R - 0.5) / R], [R + 0.5, eps * (R + 0.5) / R]])
    s, d = circle.project(pts)
    assert s[0] == pytest.approx(circle.length - eps, abs=1e-6)
    assert s[1] == pytest.approx(eps, abs=1e-6)
    np.testing.assert_allclose(d, [0.5, -0.5], atol=1e-6)
    s_h, d_h = circle.project(pts, s_hint=np.array([0.1, circle.length - 0.1]))
    np.testing.assert_allclose(ds(circle, s_h, s), 0.0, atol=1e-8)
    np.testing.assert_allclose(d_h, d, atol=1e-8)


def test_project_prefers_true_nearest_branch(four_corners: ClosedCurve) -> None:
    # Deep inside the hairpin, at 0.9 of its radius from the apex.
    c = four_corners
    s = np.linspace(0.0, c.length, 4000, endpoint=False)
    k = c.curvature(s)
    i = int(np.argmax(np.abs(k)))
    d0 = 0.9 / abs(k[i]) * np.sign(k[i])
    p = c.to_cartesian(s[i], d0)
    s1, d1 = c.project(p)
    assert abs(ds(c, s1, s[i])) < 1e-6
    assert d1 == pytest.approx(d0, abs=1e-6)


def test_frame_is_position_and_tangent(four_corners: ClosedCurve) -> None:
    """One batched evaluation gives the spline's own position and unit tangent, bit for bit, on any lap."""
    s = np.linspace(-1.5 * four_corners.length, 2.5 * four_corners.length, 97)
    pos, tan = four_corners.frame(s)
    assert pos.shape == tan.shape == (97, 2)
    assert np.linalg.norm(tan, axis=1) == pytest.approx(1.0, abs=1e-14)
    s = np.concatenate([s, four_corners.s, four_corners.s + four_corners.length])
    pos, tan = four_corners.frame(s)
    np.testing.assert_array_equal(pos, four_corners.position(s))
    np.testing.assert_array_equal(tan, four_corners.tangent(s))


def test_unwrap_several_laps(circle: ClosedCurve) -> None:
    progress = np.linspace(0.3, 3.7 * circle.length, 500)
    np.testing.assert_allclose(circle.unwrap(circle.wrap(progress)), progress, atol=1e-9)
    back = progress[::-1]
    np.testing.assert_allclose(
        circle.unwrap(circle.wrap(back)), circle.wrap(back[0]) + back - back[0], atol=1e-9
    )
    assert circle.unwrap(np.array([])).shape == (0,)


def test_to_cartesian_broadcasts(circle: ClosedCurve) -> None:
    p = circle.to_cartesian(np.array([0.0, 0.0]), 1.0)
    np.testing.assert_allclose(p, [[R - 1.0, 0.0], [R - 1.0, 0.0]], atol=1e-9)


# ------------------------------------------------------------- property tests
def _frac_with_seam() -> st.SearchStrategy[float]:
    return st.one_of(
        st.floats(0.0, 1.0, exclude_max=True),
        st.floats(0.0, 1e-4),
        st.floats(1.0 - 1e-4, 1.0, exclude_max=True),
    )


def _round_trip(curve: ClosedCurve, frac: float, dfrac: float, hint_off: float | None) -> None:
    s0 = frac * curve.length
    dense = np.linspace(0.0, curve.length, 8000, endpoint=False)
    r_min = 1.0 / float(np.max(np.abs(curve.curvature(dense))))
    d0 = dfrac * 0.9 * r_min
    p = curve.to_cartesian(s0, d0)
    hint = None if hint_off is None else np.asarray(curve.wrap(s0 + hint_off))
    s1, d1 = curve.project(p, s_hint=hint)
    assert 0.0 <= float(s1) < curve.length
    assert abs(float(ds(curve, s1, s0))) < 1e-6
    assert float(d1) == pytest.approx(d0, abs=1e-6)


@settings(max_examples=120, deadline=None)
@given(
    frac=_frac_with_seam(),
    dfrac=st.floats(-1.0, 1.0),
    hint=st.one_of(st.none(), st.floats(-1.5, 1.5)),
)
def test_frenet_round_trip_circle(
    circle: ClosedCurve, frac: float, dfrac: float, hint: float | None
) -> None:
    _round_trip(circle, frac, dfrac, hint)


@settings(max_examples=150, deadline=None)
@given(
    frac=_frac_with_seam(),
    dfrac=st.floats(-1.0, 1.0),
    hint=st.one_of(st.none(), st.floats(-1.5, 1.5)),
)
def test_frenet_round_trip_four_corners(
    four_corners: ClosedCurve, frac: float, dfrac: float, hint: float | None
) -> None:
    _round_trip(four_corners, frac, dfrac, hint)


def test_batch_round_trip_four_corners(four_corners: ClosedCurve) -> None:
    c = four_corners
    rng = np.random.default_rng(1)
    s0 = rng.uniform(0.0, c.length, 3000)
    dense = np.linspace(0.0, c.length, 8000, endpoint=False)
    r_min = 1.0 / float(np.max(np.abs(c.curvature(dense))))
    d0 = rng.uniform(-0.9, 0.9, s0.size) * r_min
    p = c.to_cartesian(s0, d0)
    for hint in (None, c.wrap(s0 + rng.uniform(-1.0, 1.0, s0.size))):
        s1, d1 = c.project(p, s_hint=hint)
        assert np.max(np.abs(ds(c, s1, s0))) < 1e-6
        assert np.max(np.abs(d1 - d0)) < 1e-6


def test_locate_matches_project_and_stays_on_the_guess_lap() -> None:
    """The scalar fast path finds the same foot point as the array projection."""
    from vpbo.track import load_track

    curve = load_track("four_corners").centerline
    rng = np.random.default_rng(3)
    s_true = rng.uniform(0.0, curve.length, 200)
    d_true = rng.uniform(-0.8, 0.8, 200)
    pts = curve.to_cartesian(s_true, d_true)
    for (x, y), s0, d0 in zip(pts, s_true, d_true):
        guess = s0 + rng.uniform(-1.0, 1.0) + 2.0 * curve.length
        s, d = curve.locate(float(x), float(y), guess, window=1.5)
        assert abs(s - guess) <= 1.5 + 1e-12
        assert abs(s - 2.0 * curve.length - s0) < 1e-6
        assert d == pytest.approx(d0, abs=1e-9)


@pytest.mark.parametrize("name", ["four_corners", "oval", "circuit_3"])
def test_locate_is_the_plain_search_to_the_last_bit(name: str) -> None:
    """The inlined samples of ``locate`` give the plain search's answer exactly (points near and
    off the line, guesses on other laps and across the seam, several windows)."""
    from helpers_locate import plain_locate

    curve = load_track(name).centerline
    rng = np.random.default_rng(11)
    s_true = rng.uniform(0.0, curve.length, 400)
    pts = curve.to_cartesian(s_true, rng.uniform(-1.0, 1.0, 400))
    guesses = s_true + rng.uniform(-1.2, 1.2, 400) + curve.length * rng.integers(-1, 3, 400)
    guesses[:20] = rng.uniform(-0.5, 0.5, 20)  # across the seam
    for (x, y), guess, window in zip(pts, guesses, rng.choice([0.5, 1.0, 1.5, 3.0], 400)):
        fast = curve.locate(float(x), float(y), float(guess), float(window))
        assert [v.hex() for v in fast] == [v.hex() for v in plain_locate(curve, float(x), float(y),
                                                                         float(guess), float(window))]


# ------------------------------------------------------------------ angles
def test_wrap_angle_scalars_and_arrays() -> None:
    a = np.array([0.0, 0.5, math.pi, -math.pi, 3 * math.pi, -0.5 - 4 * math.pi, 7.0])
    w = wrap_angle(a)
    assert w.shape == a.shape
    assert np.all((w > -math.pi) & (w <= math.pi))
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)
    assert w[2] == math.pi and w[3] == math.pi
    assert isinstance(wrap_angle(7.0), float)
    assert [wrap_angle(float(v)) for v in a] == w.tolist()


def test_wrap_offset_takes_the_shorter_way_round() -> None:
    # On a 10 m loop: 3 m ahead stays 3, 7 m ahead is 3 m behind, a lap and 1 m is 1 m, and half a
    # lap wraps to the lower end of [-5, 5).
    assert wrap_offset(3.0, 10.0) == 3.0
    assert wrap_offset(7.0, 10.0) == -3.0
    assert wrap_offset(11.0, 10.0) == 1.0
    assert wrap_offset(-12.5, 10.0) == -2.5
    assert wrap_offset(5.0, 10.0) == -5.0
