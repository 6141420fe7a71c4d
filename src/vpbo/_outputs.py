"""The one overwrite rule of every command that writes files.

A command replaces an existing file only when it is vpbo's own earlier
output, and anything else only when forced (``--force``). vpbo's own output
is recognised by a small manifest beside it, :data:`MANIFEST_NAME`: a JSON
object of file name → SHA-256 of the content vpbo wrote. A file that is not
listed, or whose content changed since (edited, or replaced by another
program), is not vpbo's any more.

The commands call :func:`check_outputs` with every path they are about to
write, before writing any (so that a refusal loses nothing), and
:func:`record_outputs` with the paths once written.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable
from pathlib import Path

from vpbo._config import atomic_write_text
from vpbo.errors import VpboError

__all__ = ["MANIFEST_NAME", "OverwriteError", "check_outputs", "is_own_output", "record_outputs"]

MANIFEST_NAME = ".vpbo-outputs.json"
"""File, in each directory vpbo writes into, that lists the files vpbo wrote there and their SHA-256."""

_MANIFEST_CAP = 4 * 1024 * 1024
"""Largest manifest read [bytes]; a larger one is not vpbo's and lists nothing."""


class OverwriteError(VpboError):
    """A command would replace a file it did not write."""


def _digest(path: Path) -> str | None:
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return None
    return h.hexdigest()


def _manifest(directory: Path) -> dict[str, str]:
    path = directory / MANIFEST_NAME
    try:
        if path.is_symlink() or not path.is_file() or path.stat().st_size > _MANIFEST_CAP:
            return {}
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    if not isinstance(data, dict):
        return {}
    return {str(k): v for k, v in data.items() if isinstance(v, str)}


def is_own_output(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a regular file vpbo wrote, unchanged since (its manifest entry matches its content)."""
    p = Path(path)
    if p.is_symlink() or not p.is_file():
        return False
    recorded = _manifest(p.parent).get(p.name)
    return recorded is not None and recorded == _digest(p)


def check_outputs(paths: Iterable[str | os.PathLike[str]], *, force: bool = False) -> None:
    """Refuse to write ``paths`` when one exists and is not vpbo's own earlier output.

    Parameters
    ----------
    paths
        Every file the command is about to write.
    force
        Replace existing files whoever wrote them (``--force``).

    Raises
    ------
    OverwriteError
        Naming the first such file (or a directory in the way, which even
        ``force`` does not replace).
    """
    for path in paths:
        p = Path(path)
        if not os.path.lexists(p):
            continue
        if p.is_dir() and not p.is_symlink():
            raise OverwriteError(f"{p}: is a directory, not a file to write")
        if not force and not is_own_output(p):
            raise OverwriteError(f"{p}: exists; pass --force to replace it (it is not an earlier output of vpbo)")


def record_outputs(paths: Iterable[str | os.PathLike[str]]) -> None:
    """Record ``paths``, just written, as vpbo's own output in their directories' manifests.

    A manifest that cannot be written leaves the files unrecorded (a later
    run then asks for ``--force``); the outputs themselves are not affected.
    """
    by_dir: dict[Path, list[Path]] = {}
    for path in paths:
        p = Path(path)
        by_dir.setdefault(p.parent, []).append(p)
    for directory, files in by_dir.items():
        entries = _manifest(directory)
        for p in files:
            digest = None if p.is_symlink() else _digest(p)
            if digest is not None:
                entries[p.name] = digest
        try:
            atomic_write_text(directory / MANIFEST_NAME, json.dumps(entries, indent=1, sort_keys=True) + "\n")
        except (OSError, VpboError):
            pass
