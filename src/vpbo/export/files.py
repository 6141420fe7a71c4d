"""Writing output files atomically, one or several as a group."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, Any

from vpbo._config import atomic_write_files
from vpbo.errors import VpboError


class ExportError(VpboError):
    """An export destination cannot be written."""


def check_output_directory(directory: str | os.PathLike[str]) -> Path:
    """Check that a directory can hold output files, without creating it.

    Parameters
    ----------
    directory
        Folder to write into; it and missing parents are created on writing.

    Returns
    -------
    pathlib.Path
        ``directory`` as a path.

    Raises
    ------
    ExportError
        If ``directory`` or its nearest existing parent is not a directory.
    """
    p = Path(directory)
    for q in (p, *p.parents):
        if q.exists():
            if not q.is_dir():
                if q == p:
                    raise ExportError(f"{p}: exists and is not a directory")
                raise ExportError(f"{p}: cannot create the directory, {q} is not a directory")
            break
    return p


def _missing_dirs(directory: Path) -> list[Path]:
    """The folders ``mkdir(parents=True)`` would create, outermost first."""
    missing = []
    for q in (directory, *directory.parents):
        if q.exists():
            break
        missing.append(q)
    return missing[::-1]


def write_files(files: Sequence[tuple[Path, bytes]]) -> None:
    """Write several files atomically as a group (:func:`vpbo._config.atomic_write_files`).

    Every file is first written to a temporary file beside it and synced;
    only then are all renamed into place. Missing folders are created; on a
    failure before the renames, the temporary files and any folder created
    here are removed.

    Raises
    ------
    ExportError
        If a destination is a directory or cannot be written.
    """
    targets = [(Path(p), data) for p, data in files]
    for p, _ in targets:
        check_output_directory(p.parent)
        if p.is_dir():
            raise ExportError(f"{p}: is a directory")
    created: list[Path] = []
    where = Path()
    try:
        for p, _ in targets:
            where = p.parent
            missing = _missing_dirs(p.parent)
            p.parent.mkdir(parents=True, exist_ok=True)
            created.extend(missing)
        atomic_write_files([(p, _writer(data)) for p, data in targets])
    except BaseException as exc:
        for d in reversed(created):
            try:
                d.rmdir()
            except OSError:
                pass
        if isinstance(exc, OSError):
            if exc.filename is not None:
                where = Path(os.fsdecode(exc.filename))
            raise ExportError(f"{where}: cannot write ({exc.strerror or exc})") from None
        raise


def _writer(data: bytes) -> Callable[[IO[Any]], object]:
    return lambda fh: fh.write(data)
