"""Loading a track by file or by name: the shipped tracks and the generated circuit suite.

:func:`load_track` takes a track file, the name of a track shipped with
vpbo (:func:`~vpbo.track.io.builtin_track_names`) or the name of a
generated circuit ``circuit_<seed>`` (:func:`~vpbo.track.circuits.generate_circuit`;
the development suite is :func:`suite_track_names`).
"""

from __future__ import annotations

import dataclasses
import os
import re
from pathlib import Path

from vpbo.errors import TrackError
from vpbo.track.circuits import SUITE_SEEDS, generate_circuit
from vpbo.track.io import TrackData, builtin_track_names, read_builtin_track, read_track_csv, read_track_yaml
from vpbo.track.model import Track

_CIRCUIT = re.compile(r"circuit_([1-9][0-9]{0,5})")


def suite_track_names() -> list[str]:
    """Names of the generated circuits of the development suite (``circuit_1`` ... ``circuit_8``)."""
    return [f"circuit_{seed}" for seed in SUITE_SEEDS]


def _build(data: TrackData, smooth: float | None) -> Track:
    return Track._from_data(data if smooth is None else dataclasses.replace(data, smooth=smooth))


def load_track(name_or_path: str | os.PathLike[str], smooth: float | None = None) -> Track:
    """Load a track file or a built-in track by name.

    Parameters
    ----------
    name_or_path
        Path of an existing ``.yaml``/``.yml``/``.csv`` file, the name of
        a built-in track (see :func:`~vpbo.track.io.builtin_track_names`), or
        ``circuit_<seed>``, a generated circuit (:func:`suite_track_names`).
    smooth
        ``None``: as the file says (its ``smooth`` key, else an interpolating
        spline). A tolerance [m] > 0: the centerline is the periodic smoothing
        spline whose RMS distance from the points is at most that, whatever
        the file says (see :meth:`Track.from_arrays`).

    Raises
    ------
    TrackError
        Neither an existing file nor a built-in name, or an invalid track.
    """
    p = Path(name_or_path)
    if p.is_file():
        suffix = p.suffix.lower()
        if suffix in (".yaml", ".yml"):
            return _build(read_track_yaml(p), smooth)
        if suffix == ".csv":
            return _build(read_track_csv(p), smooth)
        return Track.from_file(p)
    text = str(name_or_path)
    names = builtin_track_names()
    if text in names:
        return _build(read_builtin_track(text), smooth)
    circuit = _CIRCUIT.fullmatch(text)
    if circuit is not None and not p.exists():
        track = generate_circuit(int(circuit.group(1)))
        if smooth is None:
            return track
        return _build(track._to_data(), smooth)
    if p.exists():
        raise TrackError(f"{p}: not a regular file")
    raise TrackError(
        f"{text}: no such track file and not a built-in track "
        f"(built-ins: {', '.join(names) if names else 'none installed'}; generated: circuit_<seed>)"
    )
