"""The tuning problem: the paper's θ search space and the θ ↔ x mapping.

:class:`TuningProblem` resolves :class:`~vpbo.tuning.settings.TuningSettings`
on a set-up (search space, fixed parameters, objective scaled to the track,
closed-loop settings, the further tracks of a multi-track run as
:class:`TrackCase` objects, and the opponents of a head-to-head run with
their :class:`Rival` set-ups) and maps a point ``x`` of the space to the
planner's θ and back.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from vpbo.bo import Space
from vpbo.control import OCP_PLANNERS
from vpbo.errors import ConfigError, ParamsError, VpboError, show
from vpbo.objective import ObjectiveConfig
from vpbo.planner import Theta, horizon_from_fraction
from vpbo.planner.theta import THETA_NAMES, check_theta_range
from vpbo.race import RaceConfig, RaceSetup, make_setup
from vpbo.sim import SimConfig
from vpbo.track import load_track
from vpbo.tuning.scenario import OpponentScenario
from vpbo.tuning.settings import LapSettings, TuningSettings
from vpbo.tuning.space import paper_space

OVERTAKE_PREFIX = "overtake."
"""Prefix of the searched overtake settings' names in the search space (``overtake.max_curvature``)."""

__all__ = ["Rival", "TrackCase", "TuningProblem", "paper_space"]


@dataclass(frozen=True)
class TrackCase:
    """A further track of a multi-track tuning run (see :attr:`TuningSettings.tracks`).

    Attributes
    ----------
    setup
        Its set-up: the same planner, vehicle, options and spec as the tuned track.
    objective
        The objective scaled to this track.
    race
        Closed-loop settings on this track (its lap timeout).
    scale
        Factor [-] that puts this track's J on the tuned track's scale: the
        tuned track's limits lap time over this track's.
    """

    setup: RaceSetup
    objective: ObjectiveConfig
    race: RaceConfig
    scale: float


@dataclass(frozen=True)
class Rival:
    """What the opponents of a head-to-head run race with on one track (see :attr:`TuningSettings.opponents`).

    Attributes
    ----------
    setup
        Their set-up: the tuned set-up, or for MPCC (which races the centerline) VPMPCC's on the
        same track, car and options (the opponents race the minimum-curvature line).
    theta
        θ of a ``vpmpcc`` opponent: the shipped θ of the track (of the generic default on a track
        vpbo ships none for), the same in every evaluation; ``None`` without such an opponent.
    """

    setup: RaceSetup
    theta: Theta | None = None


@dataclass(frozen=True)
class TuningProblem:
    """A tuning problem resolved against a set-up: what one evaluation needs.

    Attributes
    ----------
    setup
        Track, reference line, limits and planner spec.
    space
        The search space.
    fixed
        Parameters not searched, ``(name, value)`` pairs.
    objective
        The objective, scaled to the track.
    race
        Closed-loop settings, with ``laps = warmup + timed``.
    laps
        Lap counts and the combination rule.
    simulator
        Plant settings.
    compile
        Use compiled stage functions.
    plants
        Further plants each evaluation races (see :attr:`TuningSettings.plants`).
    tracks
        Further tracks each evaluation races on every plant (see :attr:`TuningSettings.tracks`).
    opponents
        Opponent scenarios each evaluation races on every track and plant (see
        :attr:`TuningSettings.opponents`).
    rivals
        The opponents' set-up on each track, the tuned track first then ``tracks`` (empty without
        opponents).
    """

    setup: RaceSetup
    space: Space
    fixed: tuple[tuple[str, float], ...]
    objective: ObjectiveConfig
    race: RaceConfig
    laps: LapSettings
    simulator: SimConfig
    compile: bool = True
    plants: tuple[SimConfig, ...] = ()
    tracks: tuple[TrackCase, ...] = ()
    opponents: tuple[OpponentScenario, ...] = ()
    rivals: tuple[Rival, ...] = ()

    @classmethod
    def from_settings(cls, setup: RaceSetup, settings: TuningSettings) -> TuningProblem:
        """Resolve ``settings`` on ``setup``.

        Raises
        ------
        ConfigError
            The planner is not tunable, or the space reaches values a params
            file would reject.
        """
        if setup.planner not in OCP_PLANNERS:
            raise ConfigError(
                f"only the planners {' and '.join(OCP_PLANNERS)} can be tuned, not {show(setup.planner)}"
            )
        d_ref = setup.reference_length
        where = f"{settings.source}: " if settings.source else ""
        try:
            space = settings.space.space(setup.planner, d_ref)
        except ConfigError as exc:
            raise ConfigError(f"{where}{exc}") from None
        if settings.overtake_space:
            space = Space((*space.dims, *(replace(d, name=OVERTAKE_PREFIX + d.name) for d in settings.overtake_space)))
        fixed = tuple(sorted(settings.space.fixed_for(setup.planner).items()))
        limit = setup.limits.lap_time
        objective = settings.objective_config(limit, d_ref)
        race = settings.race.race_config(settings.laps.warmup + settings.laps.timed, setup.spec.control_period, limit)
        laps = settings.laps.warmup + settings.laps.timed
        cases = []
        for name in settings.tracks:
            try:
                other = make_setup(load_track(name), setup.planner, setup.vehicle, settings.setup, setup.spec)
            except VpboError as exc:
                raise ConfigError(f"{where}tracks: {show(name)}: {exc}") from None
            other_limit = other.limits.lap_time
            cases.append(TrackCase(
                other, settings.objective_config(other_limit, other.reference_length),
                settings.race.race_config(laps, other.spec.control_period, other_limit), limit / other_limit,
            ))
        rivals = _rivals(setup, [c.setup for c in cases], settings.opponents, where)
        problem = cls(setup, space, fixed, objective, race, settings.laps, settings.simulator, settings.compile,
                      settings.plants, tuple(cases), settings.opponents, rivals)
        problem._check_corners(where)
        return problem

    def _check_corners(self, where: str = "") -> None:
        for corner, label in ((self.space.bounds[:, 0], "lower"), (self.space.bounds[:, 1], "upper")):
            try:
                theta = self.theta(corner)
                check_theta_range(theta, "θ")
            except ParamsError as exc:
                raise ConfigError(f"{where}space: its {label} bounds give an invalid θ ({exc})") from None

    def theta(self, x: np.ndarray | Sequence[float]) -> Theta:
        """The planner's θ at a point ``x`` of the space, shape ``(d,)``.

        An integer ``N_p`` dimension is the horizon in stages; a continuous one
        is the paper's fraction θ₁ (``N_p = floor(θ₁ · D_ref)``).
        """
        values: dict[str, object] = dict(self.fixed)
        for dim, v in zip(self.space.dims, np.asarray(x, dtype=float)):
            if not dim.name.startswith(OVERTAKE_PREFIX):
                values[dim.name] = float(v)
        if "N_p" in values:
            n_p = float(values["N_p"])  # type: ignore[arg-type]
            np_dim = next((d for d in self.space.dims if d.name == "N_p"), None)
            if np_dim is not None and not np_dim.integer:
                values["N_p"] = horizon_from_fraction(n_p, self.setup.reference_length)
            else:
                values["N_p"] = int(round(n_p))
        defaults = Theta()
        for name in THETA_NAMES:
            values.setdefault(name, getattr(defaults, name))
        return Theta.from_dict(values, "θ")

    def point(self, theta: Theta) -> np.ndarray:
        """The point of the space nearest to ``theta``, shape ``(d,)``: values
        clipped to the bounds, integer dimensions rounded onto their grid."""
        out = []
        for dim in self.space.dims:
            if dim.name.startswith(OVERTAKE_PREFIX):
                v = float(getattr(self.opponents[0].overtake, dim.name[len(OVERTAKE_PREFIX):]))
            else:
                v = float(getattr(theta, dim.name))
            if dim.name == "N_p" and not dim.integer:
                v = (theta.N_p + 0.5) / self.setup.reference_length
            v = min(max(v, dim.low), dim.high)
            if dim.integer:
                v = dim.low + dim.step * round((v - dim.low) / dim.step)
                v = min(max(v, dim.low), dim.high)
            out.append(v)
        return np.array(out, dtype=float)

    def overtake_values(self, x: np.ndarray | Sequence[float]) -> dict[str, float]:
        """The searched overtake settings at a point ``x`` of the space, shape ``(d,)``: ``{field: value}``
        (empty without ``overtake_space``)."""
        return {dim.name[len(OVERTAKE_PREFIX):]: float(v) for dim, v in zip(self.space.dims, np.asarray(x, dtype=float))
                if dim.name.startswith(OVERTAKE_PREFIX)}

    def scenario(self, index: int, x: np.ndarray | Sequence[float]) -> OpponentScenario:
        """Opponent scenario ``index`` with the searched overtake settings at the point ``x``, shape ``(d,)``,
        in place of its own."""
        scenario = self.opponents[index]
        values: dict[str, Any] = dict(self.overtake_values(x))
        return replace(scenario, overtake=replace(scenario.overtake, **values)) if values else scenario

    def x_by_name(self, x: np.ndarray | Sequence[float]) -> dict[str, float]:
        """A point ``x`` of the space, shape ``(d,)``, as ``{dimension name: value}``: the
        coordinates unchanged, integer dimensions rounded to ``int``."""
        out: dict[str, float] = {}
        for dim, v in zip(self.space.dims, np.asarray(x, dtype=float)):
            out[dim.name] = int(round(v)) if dim.integer else float(v)
        return out


def _rivals(setup: RaceSetup, others: Sequence[RaceSetup], opponents: Sequence[OpponentScenario],
            where: str) -> tuple[Rival, ...]:
    """The :class:`Rival` of ``setup``'s track and of each of ``others`` (none without ``opponents``).

    Raises
    ------
    ConfigError
        An opponent's start more than half a lap from the line on a track.
    """
    if not opponents:
        return ()
    from vpbo.planner.theta import default_params

    out = []
    for own in (setup, *others):
        track = own.track
        rival = own if own.planner != "mpcc" else make_setup(track, "vpmpcc", own.vehicle, own.options)
        theta = None
        if any(o.kind == "vpmpcc" for o in opponents):
            builtin = track.name if track.source == f"builtin:{track.name}" else None
            theta = default_params("vpmpcc", builtin, own.vehicle).theta
        for i, scenario in enumerate(opponents):
            try:
                scenario.slot.arc_length(rival.reference, 0.0)
            except ConfigError as exc:
                raise ConfigError(f"{where}opponents[{i}]: on {show(track.name)}: {exc}") from None
        out.append(Rival(rival, theta))
    return tuple(out)
