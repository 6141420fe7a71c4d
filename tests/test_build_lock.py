"""The compile lock of a cache entry: one holder at a time, and a bounded wait."""

from __future__ import annotations

import time

import pytest

from vpbo._build_lock import build_lock, fcntl

pytestmark = pytest.mark.skipif(fcntl is None, reason="no fcntl: nothing is locked")


def test_a_second_holder_waits_at_most_its_timeout(tmp_path) -> None:
    with build_lock(tmp_path, "key") as first:
        t0 = time.monotonic()
        with build_lock(tmp_path, "key", timeout=0.3) as second:
            waited = time.monotonic() - t0
        with build_lock(tmp_path, "other", timeout=0.3) as third:
            pass
    assert first and not second and third
    assert waited >= 0.3
    with build_lock(tmp_path, "key", timeout=0.0) as again:  # released with its holder
        assert again


def test_a_directory_that_cannot_hold_the_lock_file_locks_nothing(tmp_path) -> None:
    with build_lock(tmp_path / "missing", "key") as held:
        assert not held
