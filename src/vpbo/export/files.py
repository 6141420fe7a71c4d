"""Writing output files atomically, one or several as a group."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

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
    """Write several files atomically as a group.

    Every file is first written to a temporary file beside it and synced;
    only then are all renamed into place. On a failure before the renames,
    the temporary files and any folder created here are removed.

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
    umask = os.umask(0)
    os.umask(umask)
    created: list[Path] = []
    temps: list[str] = []
    where = targets[0][0] if targets else Path()
    try:
        for p, _ in targets:
            where = p.parent
            missing = _missing_dirs(p.parent)
            p.parent.mkdir(parents=True, exist_ok=True)
            created.extend(missing)
        for p, data in targets:
            where = p
            fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent)
            temps.append(tmp)
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(tmp, 0o666 & ~umask)
        for (p, _), tmp in zip(targets, temps, strict=True):
            where = p
            os.replace(tmp, p)
    except BaseException as exc:
        for tmp in temps:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
        for d in reversed(created):
            try:
                d.rmdir()
            except OSError:
                pass
        if isinstance(exc, OSError):
            raise ExportError(f"{where}: cannot write ({exc.strerror or exc})") from None
        raise
