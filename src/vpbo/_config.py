"""Strict loading of typed settings from YAML and JSON mappings.

Settings are frozen dataclasses. :func:`from_mapping` builds one from a plain
mapping and rejects unknown keys, wrong types and non-finite numbers with a
:class:`~vpbo.errors.ConfigError` that names the source and the key.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tempfile
import typing
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any, TypeVar

import numpy as np
import yaml

from vpbo.errors import ConfigError

T = TypeVar("T")


def read_text(path: str | os.PathLike[str], error: type[Exception] = ConfigError) -> str:
    """Read a UTF-8 text file, turning a missing or unreadable file into one ``error`` naming it.

    Parameters
    ----------
    path
        File to read.
    error
        Exception class raised: ``"<path>: file not found"`` or
        ``"<path>: cannot read (<reason>)"``. Text that is not UTF-8 raises
        :class:`UnicodeDecodeError`.
    """
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{p}: file not found") from None
    except OSError as exc:
        raise error(f"{p}: cannot read ({exc.strerror or exc})") from None


def read_yaml(path: str | os.PathLike[str], error: type[Exception] = ConfigError) -> Any:
    """Read a YAML file with ``yaml.safe_load``.

    Parameters
    ----------
    path
        File to read.
    error
        Exception class raised (with the file name in the message) when the
        file is missing or is not valid YAML.
    """
    p = Path(path)
    text = read_text(p, error)
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise error(f"{p}: not valid YAML{where}") from None


def _coerce(value: Any, annotation: Any, where: str, error: type[Exception]) -> Any:
    origin = typing.get_origin(annotation)
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise error(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(float(value)):
            raise error(f"{where}: must be finite, got {value!r}")
        return float(value)
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise error(f"{where}: expected an integer, got {value!r}")
        return int(value)
    if annotation is bool:
        if not isinstance(value, bool):
            raise error(f"{where}: expected true or false, got {value!r}")
        return value
    if annotation is str:
        if not isinstance(value, str):
            raise error(f"{where}: expected a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(annotation)
        if not isinstance(value, list | tuple):
            raise error(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{where}[{i}]", error) for i, v in enumerate(value))
        if len(value) != len(args):
            raise error(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(_coerce(v, a, f"{where}[{i}]", error) for i, (v, a) in enumerate(zip(value, args)))
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        args = typing.get_args(annotation)
        if value is None and type(None) in args:
            return None
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(value, a, where, error)
            except error:
                continue
        raise error(f"{where}: invalid value {value!r}")
    if typing.get_origin(annotation) is typing.Literal:
        choices = typing.get_args(annotation)
        if value not in choices:
            raise error(f"{where}: must be one of {', '.join(map(str, choices))}, got {value!r}")
        return value
    if dataclasses.is_dataclass(annotation):
        return from_mapping(annotation, value, where, error)
    return value


def from_mapping(
    cls: type[T],
    data: Any,
    source: str = "settings",
    error: type[Exception] = ConfigError,
    base: T | None = None,
) -> T:
    """Build the frozen dataclass ``cls`` from a mapping, strictly.

    Parameters
    ----------
    cls
        Target dataclass type.
    data
        Mapping of field name to value. Unknown keys are an error.
    source
        Name used in error messages (a file name or a section).
    error
        Exception class to raise.
    base
        Instance whose values fill the fields missing from ``data``; when
        ``None`` the dataclass defaults are used.
    """
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise error(f"{source}: expected a mapping of settings, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(map(str, data)) - set(fields))
    if unknown:
        raise error(
            f"{source}: unknown key {unknown[0]!r} (allowed: {', '.join(sorted(fields))})"
        )
    values: dict[str, Any] = {}
    for name, value in data.items():
        values[name] = _coerce(value, hints[name], f"{source}: {name}", error)
    try:
        if base is not None:
            return dataclasses.replace(base, **values)  # type: ignore[type-var]
        return cls(**values)
    except TypeError as exc:
        raise error(f"{source}: {exc}") from None
    except ValueError as exc:
        raise error(f"{source}: {exc}") from None


def to_jsonable(obj: Any) -> Any:
    """JSON-ready copy: tuples to lists, non-finite floats to ``None``, numpy scalars to Python."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def atomic_write(
    path: str | os.PathLike[str],
    write: Callable[[IO[Any]], object],
    *,
    text: bool = False,
    permissions: int | None = None,
    suffix: str = "",
) -> None:
    """Write a file atomically: ``write`` fills a temporary file beside it, which is synced and renamed.

    Parameters
    ----------
    path
        Destination; parent directories are created.
    write
        Called with the open temporary file (text mode, UTF-8, when
        ``text``; binary otherwise).
    text
        Open the temporary file in text mode.
    permissions
        Mode of the file; ``None``: that of a new file (0666 less the umask).
    suffix
        Suffix of the temporary file's name.

    On any failure the temporary file is removed and the destination is
    left as it was.
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=suffix, dir=p.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") if text else os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        if permissions is None:
            umask = os.umask(0)
            os.umask(umask)
            permissions = 0o666 & ~umask
        os.chmod(tmp, permissions)
        os.replace(tmp, p)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically (temporary file, fsync, rename).

    The file gets the usual permissions of a new file (0666 less the umask).
    """
    atomic_write(path, lambda fh: fh.write(text), text=True)
