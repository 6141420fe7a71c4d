"""The room the car's footprint leaves to the track boundaries, for the planner's boundary rows.

The planner's position is the rear axle; the footprint is a rectangle centred on the CG. At a
heading relative to the reference line its corners reach further across the line than half the
car's width, and the front corners sit where the boundary may already be closer
(:attr:`vpbo.planner.spec.CostSettings.boundary_footprint`). :func:`foot_points` finds the stages' arc
lengths on the reference line from their positions (:attr:`~vpbo.planner.spec.CostSettings.reference_at_position`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from vpbo.geometry import ClosedCurve
from vpbo.planner.spec import CarLimits

__all__ = ["foot_points", "footprint_room"]


def footprint_room(
    car: CarLimits,
    s: np.ndarray,
    tangent: np.ndarray,
    psi: np.ndarray,
    wrap: Callable[[np.ndarray], np.ndarray],
    tables: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray]:
    """How far the planned rear axle may move to the left and right of the reference line [m].

    Parameters
    ----------
    car
        The footprint: ``car_length`` × ``car_width``, centred ``rear_to_cg`` ahead of the rear axle.
    s
        (K,) arc length of the stages on the reference line [m].
    tangent
        (K, 2) unit tangents of the reference line there.
    psi
        (K,) the car's heading at the stages [rad].
    wrap
        Maps an arc length of any shape [m] onto the reference line's first lap.
    tables
        ``(nodes, room_left, room_right)``, (M,) each: arc lengths [m] of the first lap and the
        distance from the reference line to the left / right boundary there [m], interpolated
        linearly.

    Returns
    -------
    left, right : numpy.ndarray
        (K,) the largest contouring error to the left and to the right [m] with every corner of the
        footprint on the track: with ``φ`` the heading relative to the tangent, the corner at
        ``(u, v)`` in the car's frame (``u = rear_to_cg ± car_length / 2``, ``v = ± car_width / 2``)
        lies ``Δs = u cos φ - v sin φ`` along the line and ``Δe = u sin φ + v cos φ`` across it,
        so ``left = min(room_left(s + Δs) - Δe)`` and ``right = min(room_right(s + Δs) + Δe)``
        over the four corners (the line taken as straight over the car's length).
    """
    phi = np.asarray(psi, dtype=float) - np.arctan2(tangent[:, 1], tangent[:, 0])
    cos_phi, sin_phi = np.cos(phi), np.sin(phi)
    front, rear = car.rear_to_cg + 0.5 * car.car_length, car.rear_to_cg - 0.5 * car.car_length
    half = 0.5 * car.car_width
    uu = np.array([[front], [rear], [front], [rear]])  # (4, 1): the corners
    vv = np.array([[half], [half], [-half], [-half]])
    along = s + uu * cos_phi - vv * sin_phi
    across = uu * sin_phi + vv * cos_phi
    nodes, room_left, room_right = tables
    at = wrap(along)
    left = np.min(np.interp(at, nodes, room_left) - across, axis=0)
    right = np.min(np.interp(at, nodes, room_right) + across, axis=0)
    return left, right


def foot_points(curve: ClosedCurve, xy: np.ndarray, s_guess: np.ndarray, iterations: int = 1) -> np.ndarray:
    """Unwrapped arc lengths (K,) of the foot points of the positions ``xy`` (2, K) near ``s_guess`` (K,) [m].

    Newton steps on the tangential offset, ``s += t·(p − r(s)) / (1 − κ(s) n·(p − r(s)))``.
    """
    s = np.asarray(s_guess, dtype=float).copy()
    for _ in range(iterations):
        r = curve.position(s).T
        tan = curve.tangent(s).T
        dp = xy - r
        d = tan[0] * dp[1] - tan[1] * dp[0]
        denom = np.maximum(1.0 - curve.curvature(s) * d, 0.2)
        s += (tan[0] * dp[0] + tan[1] * dp[1]) / denom
    return s
