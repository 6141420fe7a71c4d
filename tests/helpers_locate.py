"""The foot-point search of ``ClosedCurve.locate`` written plainly, every sample through ``_eval_scalar``.

The library's ``locate`` evaluates its samples inline (the same operations, for speed); the tests
hold it to this plain form bit for bit, alone and in a whole tuning evaluation.
"""
from __future__ import annotations

import math

from vpbo.geometry import ClosedCurve


def plain_locate(curve: ClosedCurve, x: float, y: float, s_guess: float, window: float = 1.0) -> tuple[float, float]:
    """``curve.locate(x, y, s_guess, window)``: window sampled every ``min(0.25, window / 4)`` m, the
    nearest sample refined by safeguarded Newton steps within one spacing either side."""
    w = max(float(window), 1e-6)
    n = max(2, int(math.ceil(w / min(0.25, w / 4.0))))
    h = w / n
    s0 = float(s_guess)
    best_s, best_f = s0, math.inf
    ev = curve._eval_scalar
    for k in range(-n, n + 1):
        sk = s0 + k * h
        px, py = ev(sk)[:2]
        f = (px - x) ** 2 + (py - y) ** 2
        if f < best_f:
            best_s, best_f = sk, f
    lo, hi = max(best_s - h, s0 - w), min(best_s + h, s0 + w)
    s, scale = best_s, 1.0
    px, py, dx, dy, ddx, ddy = ev(s)
    for _ in range(10):
        ex, ey = px - x, py - y
        g = ex * dx + ey * dy
        gp = dx * dx + dy * dy + ex * ddx + ey * ddy
        step = -g / gp if gp > 1e-12 else (lo - s if g > 0 else hi - s)
        s_new = min(max(s + scale * step, lo), hi)
        if abs(s_new - s) < 1e-10:
            break
        qx, qy, qdx, qdy, qddx, qddy = ev(s_new)
        f_new = (qx - x) ** 2 + (qy - y) ** 2
        if f_new < best_f:
            s, best_f, scale = s_new, f_new, 1.0
            px, py, dx, dy, ddx, ddy = qx, qy, qdx, qdy, qddx, qddy
        else:
            scale *= 0.5
    d = (dx * (y - py) - dy * (x - px)) / math.hypot(dx, dy)
    return s, d
