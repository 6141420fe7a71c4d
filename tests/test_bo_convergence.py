"""Tests of :func:`vpbo.bo.convergence.convergence_iteration`."""

from __future__ import annotations

import math

from vpbo.bo.convergence import convergence_iteration


def test_convergence_iteration() -> None:
    assert convergence_iteration([5.0, 3.0, 4.0, 2.0, 2.0, 2.5]) == 4
    assert convergence_iteration([1.0, 2.0, 3.0]) == 1
    assert convergence_iteration([]) == 0
    assert convergence_iteration([math.nan, 4.0, math.nan, 3.0]) == 4
