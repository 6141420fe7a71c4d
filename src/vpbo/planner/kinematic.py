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
    x: Any, y: Any, phi: Any, v: Any, delta: Any, h: Any, wheelbase: Any, slip_gain: Any, trig: Trig
) -> tuple[Any, Any, Any, Any]:
    """One Euler step of eq. (1) of length ``h`` [s], with the rear-axle slip of gain ``slip_gain``.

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
    slip_gain
        k [rad/(m/s^2)]; 0 gives eq. (1) itself.
    trig
        The functions to evaluate with.

    Returns
    -------
    The position and yaw after the step, and the lateral acceleration ``v² tan δ / L`` [m/s^2].

    Examples
    --------
    >>> import math
    >>> x, y, phi, a_y = euler_step(0.0, 0.0, 0.0, 2.0, 0.0, 0.1, 0.32, 0.0, Trig(math.cos, math.sin, math.tan))
    >>> (x, y, phi, a_y)
    (0.2, 0.0, 0.0, 0.0)
    """
    a_y = v**2 * trig.tan(delta) / wheelbase
    course = phi - slip_gain * a_y
    return (
        x + h * v * trig.cos(course),
        y + h * v * trig.sin(course),
        phi + h * v * trig.tan(delta) / wheelbase,
        a_y,
    )
