"""Track files: the YAML and CSV formats and the built-in tracks, as plain data.

This module reads and writes the files; it knows nothing of
:class:`~vpbo.track.model.Track`, which builds on it (``Track.from_yaml``,
``Track.from_csv``, ``Track.to_yaml``, :func:`~vpbo.track.model.load_track`).
Every reader returns a :class:`TrackData`: the points and widths as given in
the file, not yet resampled or validated as a geometry.

YAML format::

    name: oval                  # optional, defaults to the file stem
    description: text           # optional
    closed: true                # optional, must be true
    spacing: 0.1                # optional resample spacing [m], default 0.1
    centerline: [[x, y], ...]   # metres, in the direction of travel
    width_left: 1.0             # metres, one number or one per point
    width_right: 1.0
    smooth: 0.05                # optional: fit a smoothing spline whose RMS distance
                                # from the points is at most this [m] (noisy points)

CSV format: one point per line ``x,y,w_right,w_left`` [m]; a header line
(a first line of names, none of them a number), ``#`` comments and blank
lines are allowed.

Built-in tracks live in the package data (``vpbo/data/tracks/<name>.yaml``).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from vpbo._config import Range, as_float, check_value, is_real, parse_yaml, read_text, read_yaml
from vpbo._format import fmt_trimmed
from vpbo.errors import TrackError, show

_YAML_KEYS = ("name", "description", "closed", "spacing", "centerline", "width_left", "width_right", "smooth")
_REQUIRED = ("centerline", "width_left", "width_right")


@dataclass(frozen=True, eq=False)
class TrackData:
    """The contents of a track file, before the geometry is built.

    Attributes
    ----------
    name
        Track name.
    xy
        (K, 2) centerline points [m], in the direction of travel.
    w_left, w_right
        Widths to the left / right boundary [m]: shape () for one number,
        else (K,).
    spacing
        Node spacing of the resampled centerline [m].
    source
        Where the data came from (file path or ``"builtin:<name>"``), for
        error messages.
    description
        Free text, may be empty.
    smooth
        ``None``: the centerline interpolates the points; else the
        root-mean-square distance [m] a smoothing spline may keep from them.
    """

    name: str
    xy: np.ndarray
    w_left: np.ndarray
    w_right: np.ndarray
    spacing: float = 0.1
    source: str = "<memory>"
    description: str = ""
    smooth: float | None = None


def _number(value: Any, what: str, source: str) -> float:
    if not is_real(value):
        raise TrackError(f"{source}: {what} must be a number, got {show(value)}")
    v = as_float(value)
    if not math.isfinite(v):
        raise TrackError(f"{source}: {what} is non-finite ({show(value)})")
    return v


_POSITIVE = Range(0.0, closed="neither")


NAME_MAX = 64
"""Longest track name [characters]."""

_NAME_PUNCTUATION = frozenset(" ._+-()")


def check_track_name(name: object, source: str) -> str:
    """Check that a track name is safe to use in a file or directory name.

    A name is 1 to :data:`NAME_MAX` characters: letters, digits, spaces and
    ``. _ + - ( )``, not starting with ``.`` or a space. So a name never
    holds a path separator, ``..``, a control character or a leading dash,
    and ``tune-<name>-...`` always stays in the working directory.

    Parameters
    ----------
    name
        The name to check.
    source
        Where the name came from, for the message.

    Raises
    ------
    TrackError
        The name is not a string or breaks the rule above.
    """
    if not isinstance(name, str) or not name:
        raise TrackError(f"{source}: name must be a non-empty string, got {show(name)}")
    if len(name) > NAME_MAX:
        raise TrackError(f"{source}: name is longer than {NAME_MAX} characters")
    bad = next((c for c in name if not (c.isalnum() or c in _NAME_PUNCTUATION)), None)
    if bad is not None or name[0] in ". -" or ".." in name:
        what = f"the character {bad!r}" if bad is not None else "a leading '.', ' ' or '-', or '..'"
        raise TrackError(
            f"{source}: name {show(name)} contains {what}; a track name may hold letters, digits, "
            "spaces and . _ + - ( ) and becomes part of file names"
        )
    return name


def parse_track_mapping(data: Any, source: str, default_name: str) -> TrackData:
    """Check a parsed YAML document against the track format.

    Parameters
    ----------
    data
        The parsed document.
    source
        Where it came from, named in error messages.
    default_name
        Name used when the document has no ``name``.

    Returns
    -------
    TrackData

    Raises
    ------
    TrackError
        Unknown or missing keys, or values of the wrong type or range.
    """
    if not isinstance(data, dict):
        raise TrackError(f"{source}: expected a mapping with keys {', '.join(_REQUIRED)}")
    unknown = sorted(str(k) for k in data if k not in _YAML_KEYS)
    if unknown:
        raise TrackError(
            f"{source}: unknown key {show(unknown[0])} (allowed: {', '.join(_YAML_KEYS)})"
        )
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise TrackError(f"{source}: missing required field {show(missing[0])}")
    name = check_track_name(data.get("name", default_name), source)
    description = data.get("description", "")
    if description is None:
        description = ""
    if not isinstance(description, str):
        raise TrackError(f"{source}: description must be a string")
    closed = data.get("closed", True)
    if not isinstance(closed, bool):
        raise TrackError(f"{source}: closed must be true or false, got {show(closed)}")
    if not closed:
        raise TrackError(
            f"{source}: open centerline (closed: false) is not supported; "
            "a track must be a closed loop so that a lap can be driven"
        )
    spacing = data.get("spacing", 0.1)
    check_value(spacing, _POSITIVE, f"{source}: spacing [m]", error=TrackError)
    smooth = data.get("smooth")
    if smooth is not None:
        check_value(smooth, _POSITIVE, f"{source}: smooth [m]", error=TrackError)
        smooth = float(smooth)
    raw = data["centerline"]
    if not isinstance(raw, list):
        raise TrackError(f"{source}: centerline must be a list of [x, y] points")
    pts = np.empty((len(raw), 2))
    for i, point in enumerate(raw):
        if not (isinstance(point, list | tuple) and len(point) == 2):
            raise TrackError(f"{source}: centerline point {i} must be [x, y], got {show(point)}")
        for j, v in enumerate(point):
            pts[i, j] = _number(v, f"centerline point {i}", source)
    widths = {}
    for key in ("width_left", "width_right"):
        value = data[key]
        if isinstance(value, list):
            widths[key] = np.array(
                [_number(v, f"{key}[{i}]", source) for i, v in enumerate(value)]
            )
        else:
            widths[key] = np.array(_number(value, key, source))
    return TrackData(
        name=name,
        xy=pts,
        w_left=widths["width_left"],
        w_right=widths["width_right"],
        spacing=float(spacing),
        source=source,
        description=description,
        smooth=smooth,
    )


def read_track_yaml(path: str | os.PathLike[str]) -> TrackData:
    """Read a YAML track file (format in the module docstring).

    Parameters
    ----------
    path
        YAML file; its stem is the default name.

    Returns
    -------
    TrackData

    Raises
    ------
    TrackError
        Unreadable file, invalid YAML, unknown or missing keys; the message
        names the file.
    """
    p = Path(path)
    data = read_yaml(p, error=TrackError)
    return parse_track_mapping(data, str(p), p.stem)


CSV_COLUMNS = ("x", "y", "w_right", "w_left")
"""The columns of a CSV track file [m]."""


def _csv_number(field: str) -> float | None:
    """The number in one CSV cell, or ``None`` when it is not one."""
    try:
        return float(field)
    except ValueError:
        return None


def read_track_csv(path: str | os.PathLike[str]) -> TrackData:
    """Read a CSV track file with columns ``x,y,w_right,w_left``.

    One point per line, metres. A header line is allowed: the first line,
    when none of its cells is a number (``x_m, y_m, w_tr_right_m,
    w_tr_left_m``); ``#`` comments and blank lines too. A first line with
    numbers in some cells is data, and a cell that is not a number is an
    error naming its line and column. The track
    name is the file stem; the spacing is the default 0.1 m.

    Parameters
    ----------
    path
        CSV file.

    Returns
    -------
    TrackData

    Raises
    ------
    TrackError
        Unreadable file, malformed line or no points.
    """
    p = Path(path)
    text = read_text(p, TrackError)
    rows: list[list[float]] = []
    first = True
    for lineno, line in enumerate(text.splitlines(), start=1):
        content = line.split("#", 1)[0].strip()
        if not content:
            continue
        fields = [f.strip() for f in content.split(",")]
        numbers = [_csv_number(f) for f in fields]
        if first and all(f and v is None for f, v in zip(fields, numbers, strict=True)):
            first = False  # a header: a name, not a number, in every column
            continue
        first = False
        if len(fields) != 4:
            raise TrackError(
                f"{p}: line {lineno}: expected 4 comma-separated values x,y,w_right,w_left, "
                f"got {len(fields)}"
            )
        bad = next((j for j, v in enumerate(numbers) if v is None), None)
        if bad is not None:
            raise TrackError(
                f"{p}: line {lineno}, column {bad + 1} ({CSV_COLUMNS[bad]}): not a number: {show(fields[bad])}"
            )
        values = [v for v in numbers if v is not None]
        if not all(math.isfinite(v) for v in values):
            raise TrackError(f"{p}: line {lineno}: non-finite number in {show(content)}")
        rows.append(values)
    if not rows:
        raise TrackError(f"{p}: no track points found")
    arr = np.array(rows)
    return TrackData(p.stem, arr[:, :2], arr[:, 3], arr[:, 2], source=str(p))


def _widths_yaml(w: np.ndarray) -> str:
    if np.allclose(w, w[0], rtol=0.0, atol=1e-9):
        return fmt_trimmed(float(w[0]))
    return "[" + ", ".join(fmt_trimmed(float(v)) for v in w) + "]"


def track_yaml_text(data: TrackData) -> str:
    """The YAML track file of some track data.

    Parameters
    ----------
    data
        Name, description, node spacing [m], (K, 2) centerline points [m]
        and (K,) widths [m]; a width constant to 1e-9 m is written as one
        number.

    Returns
    -------
    str
        YAML text (format in the module docstring), coordinates and widths
        with at most six decimals.
    """
    # JSON strings are valid YAML double-quoted scalars.
    lines = [f"name: {json.dumps(data.name)}"]
    if data.description:
        lines.append(f"description: {json.dumps(data.description)}")
    lines += [
        "closed: true",
        f"spacing: {data.spacing!r}",
        *([f"smooth: {data.smooth!r}"] if data.smooth is not None else []),
        f"width_left: {_widths_yaml(data.w_left)}",
        f"width_right: {_widths_yaml(data.w_right)}",
        "centerline:",
    ]
    lines += [f"  - [{fmt_trimmed(x)}, {fmt_trimmed(y)}]" for x, y in data.xy]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------- built-ins
def _builtin_dir() -> Any:
    return resources.files("vpbo").joinpath("data", "tracks")


def builtin_track_names() -> list[str]:
    """Names of the tracks shipped with vpbo.

    Returns
    -------
    list of str
        Sorted names, each loadable with :func:`vpbo.track.load_track`.
    """
    try:
        entries = list(_builtin_dir().iterdir())
    except (FileNotFoundError, NotADirectoryError):
        return []
    return sorted(e.name[: -len(".yaml")] for e in entries if e.name.endswith(".yaml"))


def read_builtin_track(name: str) -> TrackData:
    """Read a built-in track.

    Parameters
    ----------
    name
        One of :func:`builtin_track_names`.

    Returns
    -------
    TrackData
        With source ``"builtin:<name>"``.

    Raises
    ------
    TrackError
        If the package data cannot be read or is not a valid track file.
    """
    source = f"builtin:{name}"
    try:
        raw = _builtin_dir().joinpath(f"{name}.yaml").read_text(encoding="utf-8")
    except OSError as exc:
        raise TrackError(f"{source}: cannot read built-in track ({exc})") from None
    data = parse_yaml(raw, source, TrackError)
    return parse_track_mapping(data, source, name)
