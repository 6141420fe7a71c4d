"""Track fixtures shared by the track tests: circle points and YAML track files."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vpbo.errors import TrackError
from vpbo.track import load_track


def circle_points(radius: float, n: int) -> np.ndarray:
    """(n, 2) points of a counter-clockwise circle [m]."""
    th = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return np.column_stack([radius * np.cos(th), radius * np.sin(th)])


def yaml_track(
    path: Path,
    pts: np.ndarray | list,
    extra: str = "",
    wl: object = 1.0,
    wr: object = 1.0,
    name: str = "t",
) -> Path:
    """Write a YAML track file with these points and widths; ``extra`` is appended."""
    lines = [f"name: {name}", f"width_left: {wl}", f"width_right: {wr}", "centerline:"]
    lines += [f"  - [{float(x)!r}, {float(y)!r}]" for x, y in np.asarray(pts, dtype=float)]
    path.write_text("\n".join(lines) + "\n" + extra, encoding="utf-8")
    return path


def load_error(path: Path, phrase: str) -> str:
    """Load ``path``, expecting a TrackError naming the file and saying ``phrase``; the message."""
    with pytest.raises(TrackError) as info:
        load_track(path)
    msg = str(info.value)
    assert path.name in msg
    assert phrase in msg
    return msg
