"""The foot-point search of ``ClosedCurve.locate`` written plainly, every sample through ``_eval_scalar``
(the Newton refinement from the nearest sample is the library's own, ``_refine_foot``).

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
    return curve._refine_foot(x, y, s0, w, h, best_s, best_f)
