"""An opponent scenario of a tuning run: the opponent, its start, the tracker and the ego's settings.

The ``opponents:`` list of :class:`~vpbo.tuning.settings.TuningSettings` holds
:class:`OpponentScenario` s; :mod:`vpbo.tuning.headtohead` races and scores them.
In YAML a scenario is a mapping::

    opponents:
      - {kind: vtapp, scale: 0.85, gap: 1.0s}
      - {kind: defender, scale: 0.8, gap: 8m, tracker_noise: 0.05, overtake: {clearance: 0.3}}

``gap`` is seconds of the reference profile ahead of the start line
(``1.0s`` or a bare number) or metres (``8m``); negative: behind. ``overtake``
holds fields of :class:`~vpbo.planner.opponents.OvertakeSettings` (the ego's
margins and decision thresholds), fixed for the run.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Literal

from vpbo._config import Integer, OneOf, Range, check_fields, checked, from_mapping
from vpbo.bo import Dimension
from vpbo.errors import ConfigError, show
from vpbo.planner.opponents import OvertakeSettings
from vpbo.race.multi import StartSlot
from vpbo.race.opponents import OPPONENT_KINDS
from vpbo.race.tracker import TrackerConfig

__all__ = ["OVERTAKE_SEARCHABLE", "OpponentScenario", "check_overtake_dims"]

OVERTAKE_SEARCHABLE: tuple[str, ...] = tuple(
    f.name for f in fields(OvertakeSettings) if f.type in (float, "float"))
"""The :class:`~vpbo.planner.opponents.OvertakeSettings` fields an ``overtake_space`` may search (the numbers)."""

_GAP = re.compile(r"^\s*(?P<value>[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(?P<unit>[sm]?)\s*$")


@dataclass(frozen=True)
class OpponentScenario:
    """One opponent scenario (see the module notes).

    A value outside its range raises :class:`~vpbo.errors.ConfigError`.

    Attributes
    ----------
    kind
        ``"vtapp"``, ``"vpmpcc"`` (the shipped θ of the track) or ``"defender"``.
    scale
        Factor on the reference profile [-], in (0, 1.5].
    gap
        The opponent's start ahead of the start line, in ``gap_unit``; negative: behind.
    gap_unit
        ``"s"`` (seconds of the reference profile) or ``"m"``.
    tracker_noise
        Standard deviation of the ego's tracker noise on each position coordinate [m], >= 0 (yaw
        0.05 rad and speed 0.1 m/s per metre of it, as ``vpbo race --tracker-noise``).
    tracker_seed
        Seed of that noise [-].
    follow_distance
        ``X`` of the time-lost term: the largest progress ahead at which a car holds the ego up [m], > 0.
        The default is the distance within which the planner reacts to a car
        (:attr:`~vpbo.planner.opponents.OvertakeSettings.look_ahead`, 15 m): with a shorter one, an
        ego that follows further back than ``X`` loses no time by the term while it follows.
    lost_weight
        ``w_lost``: weight of the time lost behind in ``J`` [-], >= 0.
    overtake
        The ego's decision settings in this scenario (margins, thresholds), fixed for the run.
    """

    kind: str = checked("vtapp", OneOf(OPPONENT_KINDS))
    scale: float = checked(0.85, Range(0.0, 1.5, closed="right"))
    gap: float = 1.0
    gap_unit: Literal["s", "m"] = "s"
    tracker_noise: float = checked(0.0, Range(0.0, 10.0))
    tracker_seed: int = checked(0, Integer(0))
    follow_distance: float = checked(15.0, Range(0.0, closed="neither"))
    lost_weight: float = checked(1.0, Range(0.0))
    overtake: OvertakeSettings = field(default_factory=OvertakeSettings)

    def __post_init__(self) -> None:
        check_fields(self, what="opponent")
        if not isinstance(self.overtake, OvertakeSettings):
            raise ConfigError(f"opponent overtake: expected overtake settings, got {show(self.overtake)}")

    @property
    def label(self) -> str:
        """``kind:scale@gap``, its name in the outputs."""
        return f"{self.kind}:{self.scale:g}@{self.gap:g}{self.gap_unit}"

    @property
    def condition(self) -> str:
        """The scenario in a failure's reason, without a colon (reasons are grouped by their text before one):
        ``"against vtapp 0.85, 1 s ahead"``."""
        where = "ahead" if self.gap >= 0 else "behind"
        return f"against {self.kind} {self.scale:g}, {abs(self.gap):g} {self.gap_unit} {where}"

    @property
    def slot(self) -> StartSlot:
        """The opponent's start slot."""
        return StartSlot(self.gap, self.gap_unit)

    @property
    def tracker(self) -> TrackerConfig:
        """The ego's opponent tracker."""
        n = self.tracker_noise
        return TrackerConfig(noise_pos=n, noise_yaw=0.05 * n, noise_speed=0.1 * n, seed=self.tracker_seed)

    @classmethod
    def from_dict(cls, data: Any, source: str = "opponent") -> OpponentScenario:
        """Strictly build a scenario from its YAML mapping (``gap`` a number of seconds or ``"<number>s"``,
        ``"<number>m"``; ``overtake`` a mapping of :class:`~vpbo.planner.opponents.OvertakeSettings` fields).

        Raises
        ------
        ConfigError
            An unknown key, a missing ``kind`` or ``scale``, or an invalid value, named with ``source``.
        """
        if not isinstance(data, Mapping):
            raise ConfigError(f"{source}: expected a mapping such as {{kind: vtapp, scale: 0.85, gap: 1.0s}}, "
                              f"got {show(data)}")
        values = dict(data)
        if "gap_unit" in values:
            raise ConfigError(f"{source}: unknown key 'gap_unit' (give the unit with the gap: 1.0s or 8m)")
        for key in ("kind", "scale"):
            if key not in values:
                raise ConfigError(f"{source}: {key}: missing (e.g. {{kind: vtapp, scale: 0.85, gap: 1.0s}})")
        if "gap" in values:
            values["gap"], values["gap_unit"] = _gap(values["gap"], f"{source}: gap")
        try:
            return from_mapping(cls, values, source)
        except ConfigError as exc:
            msg = str(exc)
            raise ConfigError(msg if msg.startswith(source) else f"{source}: {msg.removeprefix('opponent ')}") from None

    def to_dict(self) -> dict[str, Any]:
        """The YAML mapping :meth:`from_dict` reads (the gap with its unit)."""
        return {"kind": self.kind, "scale": self.scale, "gap": f"{self.gap!r}{self.gap_unit}",
                "tracker_noise": self.tracker_noise, "tracker_seed": self.tracker_seed,
                "follow_distance": self.follow_distance, "lost_weight": self.lost_weight,
                "overtake": asdict(self.overtake)}


def _gap(value: Any, where: str) -> tuple[float, str]:
    """A YAML gap: a number of seconds, or a string ``<number>s`` / ``<number>m``."""
    if isinstance(value, bool):
        raise ConfigError(f"{where}: expected a number of seconds or e.g. 1.0s or 8m, got {show(value)}")
    if isinstance(value, int | float):
        number, unit = float(value), "s"
    elif isinstance(value, str) and (m := _GAP.match(value)) is not None:
        number, unit = float(m["value"]), m["unit"] or "s"
    else:
        raise ConfigError(f"{where}: expected a number of seconds or e.g. 1.0s or 8m, got {show(value)}")
    if not math.isfinite(number):
        raise ConfigError(f"{where}: must be finite, got {show(value)}")
    return number, unit




def check_overtake_dims(dims: Sequence[Dimension], source: str = "overtake_space") -> None:
    """Refuse an ``overtake_space`` dimension that is no searchable field, a repeated one, or one whose bounds
    break the field's own rule.

    Raises
    ------
    ConfigError
        Naming ``source``, the dimension and the rule.
    """
    seen: set[str] = set()
    for i, dim in enumerate(dims):
        where = f"{source}[{i}]"
        if dim.name not in OVERTAKE_SEARCHABLE:
            raise ConfigError(f"{where}: unknown overtake setting {show(dim.name)} (searchable: "
                              f"{', '.join(OVERTAKE_SEARCHABLE)})")
        if dim.name in seen:
            raise ConfigError(f"{where}: {show(dim.name)} appears twice")
        seen.add(dim.name)
        if dim.integer:
            raise ConfigError(f"{where}: {dim.name}: an overtake setting is continuous, not integer")
        for bound in (dim.low, dim.high):
            try:
                values: dict[str, Any] = {dim.name: float(bound)}
                OvertakeSettings(**values)
            except ConfigError as exc:
                raise ConfigError(f"{where}: {exc}") from None
