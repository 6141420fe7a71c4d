"""Strict loading of typed settings from YAML and JSON mappings, and their declared checks.

Settings are frozen dataclasses. :func:`from_mapping` builds one from a plain
mapping and rejects unknown keys, wrong types and non-finite numbers with a
:class:`~vpbo.errors.ConfigError` that names the source and the key.

Declared checks
---------------
The rules a settings class's fields must obey are declared once, beside the
fields, and checked in one place, :func:`check_fields`, which the class's
``__post_init__`` calls:

- :class:`Range`: a real number (``bool`` refused), finite unless
  ``finite=False``, within optional bounds, each open or closed
  (``closed="both"``, ``"left"``, ``"right"`` or ``"neither"``);
- :class:`Integer`: an integer (``bool`` refused) within optional closed
  bounds;
- :class:`OneOf`: one of a few values. A field annotated ``Literal[...]``
  needs no rule: its choices are read from the annotation
  (``typing.get_args``).

A field annotated ``float``, ``int`` or ``bool`` without a rule is checked to
be a finite number, an integer or ``True``/``False``; one annotated
``X | None`` also accepts ``None``. A rule is declared either on the field,
``name: float = checked(default, rule)``, or in a class-level table
``field_rules: ClassVar[Mapping[str, Rule]]`` (handy for a group of fields
sharing a rule); other fields are not checked. The first field that breaks
its rule raises ``error`` (:class:`~vpbo.errors.ConfigError` by default) with
one message naming the field and the rule:

>>> import typing
>>> from dataclasses import dataclass
>>> from vpbo._config import Integer, Range, check_fields, checked
>>> @dataclass(frozen=True)
... class Gains:
...     xi: float = checked(0.5, Range(0, 1, closed="right"))
...     horizon: int = checked(20, Integer(1))
...     scheme: typing.Literal["rti", "sqp"] = "rti"
...     def __post_init__(self) -> None:
...         check_fields(self, what="gain")
>>> Gains(xi=1.0).xi
1.0
>>> Gains(xi=-0.1)
Traceback (most recent call last):
    ...
vpbo.errors.ConfigError: gain xi: must be a number in (0, 1], got -0.1
>>> Gains(horizon=True)
Traceback (most recent call last):
    ...
vpbo.errors.ConfigError: gain horizon: must be an integer >= 1, got True
>>> Gains(scheme="ipopt")
Traceback (most recent call last):
    ...
vpbo.errors.ConfigError: gain scheme: must be one of rti, sqp, got 'ipopt'

Checks that tie fields together (``low < high``) stay hand-written after the
call to :func:`check_fields`. :func:`check_value` applies one rule to one
value (a function's argument, an entry of a file) with the same message.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import re
import tempfile
import typing
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, TypeVar

import numpy as np
import yaml

from vpbo._config.checks import (
    RULE_KEY,
    Integer,
    OneOf,
    Range,
    Rule,
    as_float,
    check_fields,
    check_value,
    checked,
    is_integer,
    is_real,
)
from vpbo.errors import ConfigError, VpboError, show

__all__ = [
    "Integer", "MAX_INPUT_BYTES", "MAX_NESTING", "OneOf", "RULE_KEY", "Range", "Rule", "StrictYamlLoader",
    "atomic_write", "atomic_write_files", "atomic_write_text", "check_fields", "check_value", "check_yaml_events",
    "as_float", "checked", "from_mapping", "is_integer", "is_real", "parse_json", "parse_yaml", "read_text",
    "read_yaml",
    "to_jsonable",
]

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")

MAX_INPUT_BYTES = 16 * 1024 * 1024
"""Largest settings, track, vehicle or params file read [bytes] (16 MiB)."""

MAX_NESTING = 64
"""Deepest nesting of lists and mappings accepted in a YAML or JSON input [-]."""


def read_text(
    path: str | os.PathLike[str], error: type[Exception] = ConfigError, max_bytes: int = MAX_INPUT_BYTES
) -> str:
    """Read a UTF-8 text file, turning every way it can fail into one ``error`` naming it.

    Parameters
    ----------
    path
        File to read.
    error
        Exception class raised: ``"<path>: file not found"``,
        ``"<path>: cannot read (<reason>)"`` (also for text that is not UTF-8),
        ``"<path>: larger than <n> MiB"``.
    max_bytes
        Largest file accepted [bytes]; only that much (plus one byte) is
        ever read, so a huge file or an endless device costs nothing.
    """
    p = Path(path)
    try:
        if p.is_dir():
            raise error(f"{p}: is a directory, not a file")
        with open(p, "rb") as fh:
            raw = fh.read(max_bytes + 1)
    except FileNotFoundError:
        raise error(f"{p}: file not found") from None
    except OSError as exc:
        raise error(f"{p}: cannot read ({exc.strerror or exc})") from None
    if len(raw) > max_bytes:
        raise error(f"{p}: larger than {max_bytes / 2**20:g} MiB; not read")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{p}: cannot read (not UTF-8 text at byte {exc.start}; a binary file?)") from None


_BASE_LOADER: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""libyaml's safe loader when PyYAML was built with it (about 8 times faster), else the Python one."""


_EXPONENT_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$")
"""A number with an exponent but no dot or no exponent sign (``1e3``, ``1E-5``, ``.5e2``, ``-2e+3``)."""


class StrictYamlLoader(_BASE_LOADER):  # type: ignore[misc]
    """A safe YAML loader that refuses a key given twice in one mapping.

    :func:`parse_yaml` first checks the document's event stream for aliases
    and deep nesting (:func:`check_yaml_events`), then loads it with this
    loader; a key given twice is an error rather than the last one silently
    winning. A plain scalar such as ``1e3`` or ``1E-5``, which YAML 1.1's
    resolver leaves as text (its floats need a dot and a signed exponent),
    is read as the number YAML 1.2 and JSON make of it.
    """

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:  # noqa: D102
        if isinstance(node, yaml.MappingNode):
            seen: set[tuple[str, str]] = set()
            for key_node, _ in node.value:
                if not isinstance(key_node, yaml.ScalarNode):
                    continue
                key = (key_node.tag, key_node.value)
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"key {show(key_node.value)} appears twice in one mapping",
                        key_node.start_mark)
                seen.add(key)
        return super().construct_mapping(node, deep)


StrictYamlLoader.add_implicit_resolver("tag:yaml.org,2002:float", _EXPONENT_FLOAT, list("-+0123456789."))


def check_yaml_events(text: str) -> None:
    """Refuse aliases and nesting deeper than :data:`MAX_NESTING` by reading the document's events.

    Aliases (``*name``) are refused outright: they are what makes a few
    hundred bytes of YAML expand into gigabytes ("billion laughs"), and no
    vpbo file needs them. Reading the events costs a fraction of loading.

    Raises
    ------
    yaml.YAMLError
        With the position of the alias or of the collection nested too deeply.
    """
    depth = 0
    for event in yaml.parse(text, Loader=_BASE_LOADER):
        if isinstance(event, yaml.AliasEvent):
            raise yaml.constructor.ConstructorError(
                None, None, "YAML aliases (*name) are not accepted", event.start_mark)
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_NESTING:
                raise yaml.constructor.ConstructorError(
                    None, None, f"nested more than {MAX_NESTING} levels deep", event.start_mark)
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def parse_yaml(text: str, source: str, error: type[Exception] = ConfigError) -> Any:
    """Parse YAML text safely and strictly: no aliases, no duplicate keys, at most 64 levels deep.

    Parameters
    ----------
    text
        The document.
    source
        Name of the document in error messages (a file name).
    error
        Exception class raised: ``"<source>: not valid YAML at line <n> (<problem>)"``.
    """
    try:
        check_yaml_events(text)
        return yaml.load(text, Loader=StrictYamlLoader)  # noqa: S506 (a safe loader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None)
        detail = f" ({' '.join(str(problem).split())})" if problem else ""
        raise error(f"{source}: not valid YAML{where}{detail}") from None
    except RecursionError:
        raise error(f"{source}: not valid YAML (nested too deeply)") from None


def parse_json(text: str, source: str, error: type[Exception] = ConfigError) -> Any:
    """Parse JSON text, turning a syntax error or nesting too deep for Python into one ``error``.

    Parameters
    ----------
    text
        The document.
    source
        Name of the document in error messages.
    error
        Exception class raised: ``"<source>: not valid JSON (line <n>)"`` or
        ``"<source>: not valid JSON (nested too deeply)"``.
    """
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{source}: not valid JSON (line {exc.lineno})") from None
    except RecursionError:
        raise error(f"{source}: not valid JSON (nested too deeply)") from None


def read_yaml(path: str | os.PathLike[str], error: type[Exception] = ConfigError) -> Any:
    """Read a YAML file with :func:`parse_yaml` (no aliases, no duplicate keys).

    Parameters
    ----------
    path
        File to read (at most :data:`MAX_INPUT_BYTES`).
    error
        Exception class raised (with the file name in the message) when the
        file is missing, unreadable, too large, not UTF-8 or not valid YAML.
    """
    p = Path(path)
    return parse_yaml(read_text(p, error), str(p), error)


def _coerce(value: Any, annotation: Any, where: str, error: type[Exception]) -> Any:
    origin = typing.get_origin(annotation)
    if annotation is float:
        if not is_real(value):
            raise error(f"{where}: expected a number, got {show(value)}")
        number = as_float(value)
        if not math.isfinite(number):
            raise error(f"{where}: must be finite, got {show(value)}")
        return number
    if annotation is int:
        if not is_integer(value):
            raise error(f"{where}: expected an integer, got {show(value)}")
        return int(value)
    if annotation is bool:
        if not isinstance(value, bool):
            raise error(f"{where}: expected true or false, got {show(value)}")
        return value
    if annotation is str:
        if not isinstance(value, str):
            raise error(f"{where}: expected a string, got {show(value)}")
        return value
    if origin is tuple:
        args = typing.get_args(annotation)
        if not isinstance(value, list | tuple):
            raise error(f"{where}: expected a list, got {show(value)}")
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
        raise error(f"{where}: invalid value {show(value)}")
    if typing.get_origin(annotation) is typing.Literal:
        choices = typing.get_args(annotation)
        if value not in choices:
            raise error(f"{where}: must be one of {', '.join(map(str, choices))}, got {show(value)}")
        return value
    if isinstance(annotation, type) and dataclasses.is_dataclass(annotation):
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
            f"{source}: unknown key {show(unknown[0])} (allowed: {', '.join(sorted(fields))})"
        )
    values: dict[str, Any] = {}
    for name, value in data.items():
        values[name] = _coerce(value, hints[name], f"{source}: {name}", error)
    try:
        if base is not None:
            return dataclasses.replace(base, **values)
        return cls(**values)
    except VpboError:
        raise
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


def atomic_write_files(
    files: Sequence[tuple[str | os.PathLike[str], Callable[[IO[Any]], object]]],
    *,
    text: bool = False,
    permissions: int | None = None,
    suffix: str = "",
) -> None:
    """Write several files atomically as a group, the one way vpbo writes a file.

    Each ``write`` fills a temporary file beside its destination, with a
    unique name (``.<name>.<random><suffix>``), which is flushed and synced
    to disk; only when every file is written are they renamed into place
    (``os.replace``, atomic on POSIX), and their folders synced. A reader
    sees each file either as it was or complete, never in part.

    Parameters
    ----------
    files
        ``(destination, write)`` pairs; each destination's folder must exist.
        ``write`` is called with the open temporary file (text mode, UTF-8,
        no newline translation, when ``text``; binary otherwise).
    text
        Open the temporary files in text mode.
    permissions
        Mode of the files; ``None``: that of a new file (0666 less the umask).
    suffix
        Suffix of the temporary files' names.

    Raises
    ------
    OSError
        As raised, with ``filename`` set to the destination being written;
        the temporary files are removed, and the destinations not yet
        renamed are left as they were.
    """
    targets = [(Path(p), write) for p, write in files]
    if permissions is None:
        umask = os.umask(0)
        os.umask(umask)
        permissions = 0o666 & ~umask
    temps: list[str] = []
    current = Path()
    try:
        for current, write in targets:
            fd, tmp = tempfile.mkstemp(prefix=f".{current.name}.", suffix=suffix, dir=current.parent)
            temps.append(tmp)
            with os.fdopen(fd, "w", encoding="utf-8", newline="") if text else os.fdopen(fd, "wb") as fh:
                write(fh)
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(tmp, permissions)
        for (current, _), tmp in zip(targets, temps, strict=True):
            os.replace(tmp, current)
    except BaseException as exc:
        for tmp in temps:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        if isinstance(exc, OSError):
            exc.filename, exc.filename2 = str(current), None  # the destination, not a temporary name
        raise
    for folder in dict.fromkeys(p.parent for p, _ in targets):
        _sync_directory(folder)


def _sync_directory(folder: Path) -> None:
    """Sync a folder, so that the renames into it survive a crash (where the system allows it)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write(
    path: str | os.PathLike[str],
    write: Callable[[IO[Any]], object],
    *,
    text: bool = False,
    permissions: int | None = None,
    suffix: str = "",
) -> None:
    """Write one file atomically with :func:`atomic_write_files`; parent directories are created.

    Parameters
    ----------
    path
        Destination.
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
    atomic_write_files([(p, write)], text=text, permissions=permissions, suffix=suffix)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically (temporary file, fsync, rename).

    The file gets the usual permissions of a new file (0666 less the umask).
    """
    atomic_write(path, lambda fh: fh.write(text), text=True)
