"""The room the footprint leaves to the boundaries (planner addition ``footprint``), derived by hand.

The default car: rear axle 0.16 m behind the CG, footprint 0.58 m x 0.31 m centred on the CG, so the
corners sit at u = 0.45 m and u = -0.13 m along the car from the rear axle and v = +-0.155 m across.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vpbo.planner.footprint import footprint_room
from vpbo.planner.spec import CarLimits, PlannerSpec

CAR = CarLimits()  # rear_to_cg 0.16, car_length 0.58, car_width 0.31
NODES = np.linspace(0.0, 20.0, 201)


def _room(s: np.ndarray, psi: np.ndarray, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    tangent = np.column_stack([np.ones_like(s), np.zeros_like(s)])  # a straight line along x
    return footprint_room(CAR, s, tangent, psi, lambda x: np.asarray(x), (NODES, left, right))


def test_the_car_along_the_line_leaves_the_room_less_half_its_width() -> None:
    s = np.array([2.0, 5.0, 9.0])
    left, right = _room(s, np.zeros(3), np.full(201, 1.0), np.full(201, 0.8))
    np.testing.assert_allclose(left, 1.0 - 0.155, rtol=1e-12)
    np.testing.assert_allclose(right, 0.8 - 0.155, rtol=1e-12)


def test_a_heading_of_0_2_rad_to_the_left_swings_the_front_corner_out() -> None:
    # left: the front-left corner, 0.45 sin 0.2 + 0.155 cos 0.2 = 0.241311 m across;
    # right: the rear-right corner, 0.13 sin 0.2 + 0.155 cos 0.2 = 0.177737 m across
    s = np.array([5.0])
    sin, cos = math.sin(0.2), math.cos(0.2)
    left, right = _room(s, np.array([0.2]), np.full(201, 1.0), np.full(201, 1.0))
    assert 0.45 * sin + 0.155 * cos == pytest.approx(0.241311, abs=1e-6)
    assert left[0] == pytest.approx(1.0 - (0.45 * sin + 0.155 * cos), abs=1e-12)
    assert right[0] == pytest.approx(1.0 - (0.13 * sin + 0.155 * cos), abs=1e-12)
    # mirrored: a heading of -0.2 rad swaps the two sides
    left_m, right_m = _room(s, np.array([-0.2]), np.full(201, 1.0), np.full(201, 1.0))
    assert left_m[0] == pytest.approx(right[0], abs=1e-12) and right_m[0] == pytest.approx(left[0], abs=1e-12)


def test_a_narrowing_boundary_is_met_first_by_the_front_corners() -> None:
    # room to the left 1 - 0.1 s: at the front corners, 0.45 m ahead, it is 0.045 m less
    s = np.array([3.0, 6.0])
    left, right = _room(s, np.zeros(2), 1.0 - 0.1 * NODES, np.full(201, 1.0))
    np.testing.assert_allclose(left, 1.0 - 0.1 * (s + 0.45) - 0.155, rtol=1e-12)
    np.testing.assert_allclose(right, 1.0 - 0.155, rtol=1e-12)


def test_the_planner_rows_use_the_footprint_only_with_the_addition() -> None:
    """Without ``boundary_footprint`` (or without headings) the rows keep half the width and the margin."""
    from vpbo.planner import build_planner
    from vpbo.planner.ocp import STAGE
    from vpbo.planner.theta import Theta
    from vpbo.raceline import compute_raceline
    from vpbo.track import load_track
    from vpbo.vehicle import VehicleParams

    ref = compute_raceline(load_track("oval"), VehicleParams(), friction_scale=0.85, margin=0.3)
    s = np.linspace(0.0, 0.5 * ref.curve.length, 13)
    heading = np.unwrap(np.asarray(ref.curve.heading(s), dtype=float).reshape(-1))
    plain = build_planner(ref, Theta(N_p=12, xi=0.3), PlannerSpec(), compile=False)
    U = np.zeros((plain._lay.nu, 12))
    U[0], U[1] = 5.0, 0.1
    d_left, d_right = ref.corridor(s)
    margin = PlannerSpec().cost.boundary_margin
    P0 = plain._stage_params(s, U, 5.0, heading + 0.2)
    np.testing.assert_allclose(P0[STAGE.bound_hi], np.maximum(d_left - (0.155 + margin), 0.0), rtol=1e-12)
    spec = PlannerSpec().replace(boundary_footprint=True)
    fp = build_planner(ref, Theta(N_p=12, xi=0.3), spec, compile=False)
    P1 = fp._stage_params(s, U, 5.0, heading + 0.2)
    # the rows are the footprint's room at the reference line's own corridor, less the margin
    nodes = np.linspace(0.0, ref.curve.length, 2001)
    room = footprint_room(spec.car, s, ref.curve.frame(s)[1], heading + 0.2, ref.curve.wrap,
                          (nodes, *ref.corridor(nodes)))
    np.testing.assert_allclose(P1[STAGE.bound_hi], np.maximum(room[0] - margin, 0.0), atol=2e-3)
    np.testing.assert_allclose(P1[STAGE.bound_lo], -np.maximum(room[1] - margin, 0.0), atol=2e-3)
    # turned to the left: never more room to the left than with half the width
    assert np.all(P1[STAGE.bound_hi] <= P0[STAGE.bound_hi] + 1e-12)
    np.testing.assert_array_equal(fp._stage_params(s, U, 5.0, None)[STAGE.bound_hi], P0[STAGE.bound_hi])
