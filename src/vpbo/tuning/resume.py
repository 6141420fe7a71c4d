"""Resuming a tuning run: its ``settings.json``, read in one place, and what a resume takes from it.

A study's directory records the run's resolved settings in ``settings.json``
(:data:`SETTINGS_NAME`): the track, the planner, the settings mapping, the
track's smoothing when it was smoothed, and their digest, which every line of
``evaluations.jsonl`` carries. :class:`StoredRun` reads that file (the only
reader of it), tells a resume what the run was started with (:meth:`StoredRun.planner_name`,
:attr:`StoredRun.track_smooth`, :meth:`StoredRun.tuning_settings`) and refuses a
resume with other settings (:meth:`StoredRun.check`). :func:`named_additions`
writes the planner's additions by name, so that a later change of the
default additions cannot change the planner of a resumed run.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from vpbo.control import OCP_PLANNERS
from vpbo.errors import LogError
from vpbo.tuning.settings import TuningSettings

__all__ = ["SETTINGS_NAME", "StoredRun", "named_additions", "settings_digest"]

SETTINGS_NAME = "settings.json"
"""File of a study's resolved settings (track, planner, settings, hash)."""

_RECORDED = ("track", "planner", "settings", "track_smooth")
"""Keys of ``settings.json`` a resume must match (``settings_hash`` is derived from them)."""


def settings_digest(track: str, planner: str, settings: Mapping[str, Any], smooth: float | None = None) -> str:
    """The 16-hex-digit digest of a run's settings, recorded in ``settings.json`` and every log line."""
    extra = {} if smooth is None else {"track_smooth": smooth}
    body = json.dumps({"track": track, "planner": planner, "settings": settings, **extra}, sort_keys=True)
    return hashlib.sha256(body.encode()).hexdigest()[:16]


def _first_difference(a: Any, b: Any, prefix: str = "") -> str | None:
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        for key in sorted(set(a) | set(b)):
            where = f"{prefix}.{key}" if prefix else str(key)
            if key not in a or key not in b:
                return where
            diff = _first_difference(a[key], b[key], where)
            if diff is not None:
                return diff
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return prefix
        for i, (u, v) in enumerate(zip(a, b)):
            diff = _first_difference(u, v, f"{prefix}[{i}]")
            if diff is not None:
                return diff
        return None
    return None if a == b else prefix


def _lookup(data: Any, path: str) -> Any:
    cur = data
    for part in path.replace("[", ".[").split("."):
        if not part:
            continue
        try:
            cur = cur[int(part[1:-1])] if part.startswith("[") else cur[part]
        except (KeyError, IndexError, TypeError, ValueError):
            return "<absent>"
    return cur


@dataclass(frozen=True)
class StoredRun:
    """The ``settings.json`` of a run's directory.

    Attributes
    ----------
    path
        The file.
    data
        Its content, a JSON object.
    """

    path: Path
    data: Mapping[str, Any]

    @classmethod
    def read(cls, directory: str | os.PathLike[str]) -> StoredRun | None:
        """The ``settings.json`` in ``directory``, or ``None`` when there is none.

        Raises
        ------
        LogError
            The file is unreadable or not a JSON object.
        """
        path = Path(directory) / SETTINGS_NAME
        if not path.exists():
            return None
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            raise LogError(f"{path}: not a valid settings file") from None
        if not isinstance(data, dict):
            raise LogError(f"{path}: not a valid settings file")
        return cls(path, data)

    @property
    def settings(self) -> Mapping[str, Any] | None:
        """The settings mapping (the layout of :meth:`TuningSettings.to_dict`), or ``None``."""
        value = self.data.get("settings")
        return value if isinstance(value, dict) else None

    @property
    def track_smooth(self) -> float | None:
        """The smoothing tolerance the run's track was loaded with [m], or ``None``."""
        value = self.data.get("track_smooth")
        return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None

    def planner_name(self) -> str | None:
        """The tuned planner, when it is one that can be tuned."""
        value = self.data.get("planner")
        return value if value in OCP_PLANNERS else None

    def tuning_settings(self) -> TuningSettings | None:
        """The run's :class:`TuningSettings`, or ``None`` when the file records none.

        Raises
        ------
        ConfigError
            The recorded settings are invalid (the error names the file).
        """
        settings = self.settings
        if settings is None:
            return None
        return replace(TuningSettings.from_dict(settings, str(self.path)), source=str(self.path))

    def additions(self) -> tuple[str, ...] | None:
        """The planner additions the run recorded by name, or ``None`` when it recorded none."""
        settings = self.settings
        setup = settings.get("setup") if settings is not None else None
        value = setup.get("additions") if isinstance(setup, dict) else None
        return tuple(str(n) for n in value) if isinstance(value, list) else None

    def check(self, current: Mapping[str, Any], log: Path) -> None:
        """Refuse a resume whose ``current`` settings (the layout of the file) differ from the recorded ones.

        Raises
        ------
        LogError
            Naming the first differing key and both values.
        """
        stored = {k: self.data[k] for k in _RECORDED if k in self.data}
        now = {k: current[k] for k in _RECORDED if k in current}
        diff = _first_difference(stored, now)
        if diff is not None:
            raise LogError(
                f"{log}: the run was started with {diff} = {json.dumps(_lookup(stored, diff))}, now "
                f"{json.dumps(_lookup(now, diff))}; resume with the original options"
            )


def named_additions(settings: TuningSettings, stored: StoredRun | None) -> tuple[TuningSettings, str | None]:
    """The settings with the planner additions named, as they are written to ``settings.json``.

    ``settings.setup.additions`` of ``None`` (the defaults) becomes the default
    names for a new run (``stored`` None) and the names the run recorded for
    a resumed one. A resumed run that recorded none keeps ``None`` and gets a
    warning message, returned second (``None`` otherwise).
    """
    if settings.setup.additions is not None:
        return settings, None
    names = settings.setup.chosen_additions if stored is None else stored.additions()
    if names is None:
        return settings, (f"{stored.path if stored else SETTINGS_NAME} names no planner additions; the run "
                          f"continues with today's default ones ({', '.join(settings.setup.chosen_additions)})")
    return replace(settings, setup=replace(settings.setup, additions=names)), None
