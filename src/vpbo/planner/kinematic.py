"""The kinematic bicycle model of the paper's eq. (1), written once for the OCP and the runtime.

State ζ = [x, y, φ, s] (rear-axle position [m], yaw [rad], arc length [m]), inputs
[v, δ, v_p] (speed [m/s], steering [rad], projected speed [m/s]):
``ẋ = v cos φ``, ``ẏ = v sin φ``, ``φ̇ = v tan δ / L``, ``ṡ = v_p``.
With the ``slip`` addition the rear axle's velocity turns away from its heading by the
linear steady-state slip angle ``k · a_y`` at the lateral acceleration ``a_y = v² tan δ / L``.

:func:`euler_step` is one explicit Euler step of the pose part; it takes its trigonometric
functions as arguments, so the OCP builds it in CasADi (``ca.cos``, ...) and the runtime's
pose prediction evaluates it with :mod:`math`, the same arithmetic in the same order.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple


class Trig(NamedTuple):
    """The cosine, sine and tangent a model is evaluated with (CasADi's or :mod:`math`'s)."""

    cos: Callable[[Any], Any]
    sin: Callable[[Any], Any]
    tan: Callable[[Any], Any]


def euler_step(
    x: Any, y: Any, phi: Any, v: Any, delta: Any, h: Any, wheelbase: Any, trig: Trig, course: Any = None
) -> tuple[Any, Any, Any]:
    """One Euler step of eq. (1) of length ``h`` [s].

    Parameters
    ----------
    x, y, phi
        Rear-axle position [m] and yaw [rad].
    v, delta
        Speed [m/s] and steering angle [rad], held over the step.
    h
        Step [s].
    wheelbase
        L [m].
    trig
        The functions to evaluate with.
    course
        Direction of the rear axle's velocity [rad]; ``None``: the heading ``phi`` (eq. (1) itself).
        With the ``slip`` addition it is ``phi − k a_y`` (:func:`lateral_acceleration`), which the
        OCP and the pose prediction each compute in their own order of operations.

    Returns
    -------
    The position and yaw after the step.

    Examples
    --------
    >>> import math
    >>> euler_step(0.0, 0.0, 0.0, 2.0, 0.0, 0.1, 0.32, Trig(math.cos, math.sin, math.tan))
    (0.2, 0.0, 0.0)
    """
    c = phi if course is None else course
    return (
        x + h * v * trig.cos(c),
        y + h * v * trig.sin(c),
        phi + h * v * trig.tan(delta) / wheelbase,
    )


def lateral_acceleration(v: Any, delta: Any, wheelbase: Any, trig: Trig) -> Any:
    """The kinematic lateral acceleration ``v² tan δ / L`` [m/s^2] of eq. (1)."""
    return v**2 * trig.tan(delta) / wheelbase
