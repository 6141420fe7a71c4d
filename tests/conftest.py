"""Shared pytest fixtures."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import pytest

from vpbo.bo import Space
from vpbo.tuning import EvaluationOutcome


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    """Point the solver cache at a per-session temporary directory, one for all workers of ``pytest -n``.

    The cache publishes each entry with one rename, so the workers share it safely
    (tests/faults/test_fault_cache.py) and a library one of them compiled serves the other.
    """
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent  # pytest-xdist gives each worker its own directory under the run's
    cache = os.environ.get("VPBO_TEST_CACHE") or str(base / "vpbo-cache")
    monkeypatch.setenv("VPBO_CACHE_DIR", cache)
    monkeypatch.setenv("MPLBACKEND", "Agg")


@dataclass(frozen=True)
class Bowl:
    """J = 5 + |u - 0.4|^2 on the unit cube of the space; fails (J_fail = 20) when the last coordinate exceeds 0.85."""

    space: Space

    def __call__(self, x: tuple[float, ...]) -> EvaluationOutcome:
        u = self.space.to_unit(np.asarray(x, dtype=float))
        failed = bool(u[-1] > 0.85)
        J = 20.0 if failed else float(5.0 + np.sum((u - 0.4) ** 2))
        return EvaluationOutcome(J=J, failed=failed, status="failed" if failed else "ok",
                                 reason="spin" if failed else None, wall_time=0.01, worker="test")
