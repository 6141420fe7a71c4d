"""One compile of a cache entry at a time: an advisory lock per key in the cache directory.

Processes that miss the same entry of a cold cache at once (the workers of ``vpbo tune``, or of
``pytest -n``) would each compile it, and all but one compile be thrown away at publication.
:func:`build_lock` makes the later ones wait for the first, then find its entry. The lock is an
``flock`` on ``.lock-<key>`` in the cache directory, so the kernel releases it when its holder
exits, however it exits; a holder that takes longer than ``timeout`` no longer holds the others
back, which then compile as before. Where ``fcntl`` is missing (Windows) nothing is locked.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

__all__ = ["build_lock"]

POLL = 0.05
"""Seconds between two attempts to take a held lock."""


@contextlib.contextmanager
def build_lock(root: Path, key: str, timeout: float = 600.0) -> Iterator[bool]:
    """Hold the compile lock of ``key`` in the cache ``root`` for the body of the ``with``.

    Parameters
    ----------
    root
        The cache directory (trusted: created by vpbo, mode 0700).
    key
        The entry's key.
    timeout
        Longest wait for another holder [s].

    Yields
    ------
    True when this process holds the lock, False when it gave up waiting or cannot lock.
    """
    if fcntl is None:
        yield False
        return
    try:
        fd = os.open(root / f".lock-{key}", os.O_RDWR | os.O_CREAT, 0o600)
    except OSError:
        yield False
        return
    try:
        deadline = time.monotonic() + timeout
        held = False
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                held = True
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    break
                time.sleep(POLL)
        yield held
    finally:
        os.close(fd)  # releases the lock
