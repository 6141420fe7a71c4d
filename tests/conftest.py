"""Shared pytest fixtures."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    """Point the solver cache at a per-session temporary directory."""
    cache = os.environ.get("VPBO_TEST_CACHE") or str(tmp_path_factory.getbasetemp() / "vpbo-cache")
    monkeypatch.setenv("VPBO_CACHE_DIR", cache)
    monkeypatch.setenv("MPLBACKEND", "Agg")
