"""Racing objectives: OFR, the baseline and the three ablations.

All objectives are pure functions of one finished lap, the paper's
observation ``z = {T_lap, d, P}`` (:class:`LapObservation`), and are
minimised.

OFR (the paper's eqs. 7-10)::

    L = T_lap + lambda1 * min(T_lap - t_lb, 0)
    I = lambda2 * tanh(lambda3 * (sum_i |p_{i+1} - p_i| - D_ref))
    B = lambda4 * log(1 / max(max|d| / d_tol, 1))        (lambda4 < 0, so B >= 0)
    J = J_fail   if the lap failed, max_i |p_{i+1} - p_i| >= d_ub ("drift")
                 or the trajectory is shorter than D_lb ("short")
        L + I + B otherwise

``"ofr_relative"`` is OFR with track-relative weights: the same ``J``, with
``lambda2`` and ``lambda4`` (seconds) scaled by ``T_limit / 15.88 s`` and
``lambda3`` (per metre) by ``62.8 m / D_ref``, the paper's limits lap time
and reference length (:meth:`ObjectiveConfig.for_track`), so that every
term costs the same share of the lap for the same relative change of the
trajectory on any track.

The comparison objectives of the Experimental section replace ``L + I + B``
by: baseline ``T_lap + alpha * mean(|d|)``, ablation 1 ``L + B``, ablation 2
``T_lap + B + I``, ablation 3 ``L + I``; the failure rules are the same.

The paper's constants (``t_lb`` 17.6 s, ``D_lb`` 60 m, ``J_fail`` 17.6, and
35 for ablation 1) belong to its 62.8 m track;
:meth:`ObjectiveConfig.for_track` scales them to another track.

Head to head (a lap raced with opponents on the track) the lap is scored as
above, a contact being a failed lap (reason ``"contact"``), and the time the
ego lost behind others is added (:func:`time_lost_behind`,
:func:`with_time_lost`)::

    held_i  = some other car j ahead with 0 < p_j,i - p_i <= X
              and speed v_j,i < v_ref,i                  (the ego is held up)
    T_lost  = sum over held samples i of dt_i * max(1 - v_i / v_ref,i, 0)
    J_h2h   = J - B + w_lost * T_lost                    (J_fail if the lap failed)

with ``p`` the progress along the track's centerline [m], ``v_i`` the ego's
speed, ``v_ref,i`` the speed of its reference profile where it is, ``X`` the
following distance [m] and ``dt_i`` the sample's duration [s].
``dt (1 - v / v_ref) = dt - ds / v_ref`` is the time the ego took over the
sample's distance ``ds = v dt`` less the time its reference profile takes
for it: the time lost against its own profile while it is held up, the
quantity a second race alone would measure there, from the one race.
The barrier term ``B`` is not charged head to head (it is still reported):
a pass leaves the reference line, and with ``B`` a lap with a pass scored
worse than a contact.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from vpbo._config import OneOf, Range, Rule, check_fields, check_value, from_mapping
from vpbo.errors import ConfigError, show

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = [
    "KINDS",
    "LapObservation",
    "ObjectiveConfig",
    "ObjectiveResult",
    "evaluate",
    "max_step",
    "time_lost_behind",
    "trajectory_length",
    "with_time_lost",
]

KINDS: tuple[str, ...] = ("ofr", "ofr_relative", "baseline", "ablation1", "ablation2", "ablation3")

_POSITIVE = Range(0.0, closed="neither")
_LAMBDA_RULES = (Range(0.0), Range(0.0), _POSITIVE, Range(high=0.0, closed="neither"))
"""lambda1, lambda2 >= 0, lambda3 > 0, lambda4 < 0 (a penalty weight)."""
"""Known objective kinds."""

PAPER_T_LIMIT = 15.88
"""Lap time of the vehicle-limits row on the paper's track [s]."""

PAPER_D_REF = 62.8
"""Length of the reference line on the paper's track [m]."""

PAPER_LIMIT_RATIO_T_LB = 1.108
"""``t_lb / T_limit`` on the paper's track (17.6 s over its ideal-handling lap)."""

PAPER_RATIO_D_LB = 60.0 / 62.8
"""``D_lb / D_ref`` on the paper's track (about 0.955)."""

PAPER_J_FAIL_RATIO: Mapping[str, float] = MappingProxyType({"ablation1": 35.0 / 17.6})
"""``J_fail / t_lb`` where the paper departs from ``J_fail = t_lb`` (read-only)."""

_TERM_UNITS: Mapping[str, str] = MappingProxyType({
    "T_lap": "s", "L": "s", "I": "s", "B": "s", "deviation": "s",
    "trajectory_length": "m", "max_step": "m", "max_abs_d": "m", "mean_abs_d": "m", "time_lost": "s",
})
"""Units of :attr:`ObjectiveResult.terms`, in display order (read-only)."""


@dataclass(frozen=True)
class LapObservation:
    """The observation of one lap (the paper's ``z``).

    Attributes
    ----------
    lap_time
        Lap time ``T_lap`` [s]; ``nan`` when the lap did not finish.
    d
        Orthogonal (signed or unsigned) distances of the logged trajectory
        points to the reference line [m], shape ``(N,)``.
    points
        Logged trajectory points ``P`` [m], shape ``(N, 2)``, in driving order.
    failure
        Why the lap failed (``"off_track"``, ``"spin"``, ``"stall"``,
        ``"timeout"``, ...), or ``None`` for a finished lap.
    """

    lap_time: float
    d: np.ndarray
    points: np.ndarray
    failure: str | None = None

    def __post_init__(self) -> None:
        d = np.array(self.d, dtype=float).reshape(-1)
        points = np.array(self.points, dtype=float)
        if points.size == 0:
            points = points.reshape(0, 2)
        if points.ndim != 2 or points.shape[1] != 2:
            raise ValueError(f"points must have shape (N, 2), got {np.shape(self.points)}")
        if self.failure is not None and (not isinstance(self.failure, str) or not self.failure):
            raise ValueError(f"failure must be a non-empty string or None, got {show(self.failure)}")
        d.setflags(write=False)
        points.setflags(write=False)
        object.__setattr__(self, "d", d)
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "lap_time", float(self.lap_time))

    def __repr__(self) -> str:
        max_d = float(np.max(np.abs(self.d))) if self.d.size else 0.0
        return (f"LapObservation(T_lap {self.lap_time:.3f} s, {self.points.shape[0]} points, "
                f"length {trajectory_length(self.points):.2f} m, max |d| {max_d:.3f} m, failure {self.failure})")


@dataclass(frozen=True)
class ObjectiveConfig:
    """Which objective, and its constants.

    Attributes
    ----------
    kind
        ``"ofr"``, ``"ofr_relative"`` (OFR; :meth:`for_track` scales its
        weights to the track), ``"baseline"``, ``"ablation1"``,
        ``"ablation2"`` or ``"ablation3"``.
    lambdas
        ``(lambda1, lambda2, lambda3, lambda4)``: lap-time reward slope [-],
        trajectory-length term amplitude [s], its slope [1/m], and the
        distance-barrier weight [s] (negative).
    t_lb
        Lap time below which ``L`` falls with slope ``1 + lambda1`` [s].
    d_tol
        Distance to the reference line beyond which ``B`` penalises [m].
    d_ub
        Largest allowed step between consecutive trajectory points [m].
    D_lb
        Shortest allowed trajectory [m].
    D_ref
        Length of the reference line [m].
    J_fail
        Objective value of a failed lap [s].
    alpha
        Baseline weight on ``mean(|d|)`` [s/m]. The paper writes
        ``mean(d)``; the absolute value keeps deviations to either side from
        cancelling. The paper does not print the weight; 10 s/m makes a mean
        deviation of 0.1 m cost one second, of the order of the lap-time
        differences between tuned planners.

    Notes
    -----
    With the paper's constants the baseline's ``J_fail`` (17.6) is below the
    value of its own best lap (17.73 s plus the deviation term), so a failed
    lap scores better than any successful lap slower than ``J_fail``; choose
    ``J_fail`` above the expected lap times when the baseline is tuned on
    its own.
    """

    field_rules: ClassVar[Mapping[str, Rule]] = {
        "kind": OneOf(KINDS),
        **{name: _POSITIVE for name in ("t_lb", "d_tol", "d_ub", "D_ref")},
        **{name: Range(0.0) for name in ("D_lb", "alpha")},
    }

    kind: str = "ofr"
    lambdas: tuple[float, float, float, float] = (20.0, 10.0, 0.5, -100.0)
    t_lb: float = 17.6
    d_tol: float = 0.5
    d_ub: float = 0.6
    D_lb: float = 60.0
    D_ref: float = 62.8
    J_fail: float = 17.6
    alpha: float = 10.0

    def __post_init__(self) -> None:
        check_fields(self, what="objective")
        try:
            lambdas = tuple(float(v) for v in self.lambdas)
        except (TypeError, ValueError):
            raise ConfigError(f"objective lambdas must be four numbers, got {show(self.lambdas)}") from None
        if len(lambdas) != 4 or not all(math.isfinite(v) for v in lambdas):
            raise ConfigError(f"objective lambdas must be four finite numbers, got {show(self.lambdas)}")
        for i, (value, rule) in enumerate(zip(lambdas, _LAMBDA_RULES, strict=True)):
            check_value(value, rule, f"objective lambda{i + 1}")
        object.__setattr__(self, "lambdas", lambdas)

    @classmethod
    def paper(cls, kind: str = "ofr") -> ObjectiveConfig:
        """The paper's settings for ``kind`` on its 62.8 m track (``J_fail``
        35 for ablation 1, 17.6 otherwise)."""
        j_fail = 17.6 * PAPER_J_FAIL_RATIO.get(kind, 1.0)
        return cls(kind=kind, J_fail=j_fail)

    @classmethod
    def for_track(
        cls, limit_lap_time: float, reference_length: float, **overrides: Any
    ) -> ObjectiveConfig:
        """Settings scaled to a track.

        Parameters
        ----------
        limit_lap_time
            Lap time of the vehicle-limits velocity profile ``T_limit`` [s].
        reference_length
            Length of the reference line ``D_ref`` [m].
        **overrides
            Any field, applied after scaling (for example ``kind``).

        Returns
        -------
        Settings with ``t_lb = 1.108 * T_limit``, ``D_lb = 0.955 * D_ref``
        (``60 / 62.8``), ``D_ref = reference_length`` and ``J_fail = t_lb``
        (the paper's 17.6 = its ``t_lb``), or ``J_fail = t_lb * 35 / 17.6``
        for ablation 1, unless overridden. For ``kind="ofr_relative"`` the
        weights are scaled too (unless ``lambdas`` is given): with
        ``tau = T_limit / 15.88 s`` and ``rho = D_ref / 62.8 m``,
        ``(lambda1, lambda2 * tau, lambda3 / rho, lambda4 * tau)`` -- the
        seconds-valued weights with the limits lap time, the per-metre one
        with the reference length, the dimensionless ``lambda1`` unchanged.
        """
        check_value(limit_lap_time, _POSITIVE, "limit lap time [s]")
        check_value(reference_length, _POSITIVE, "reference length [m]")
        kind = overrides.get("kind", "ofr")
        t_lb = PAPER_LIMIT_RATIO_T_LB * float(limit_lap_time)
        values: dict[str, Any] = {
            "t_lb": t_lb,
            "D_ref": float(reference_length),
            "D_lb": PAPER_RATIO_D_LB * float(reference_length),
            "J_fail": t_lb * PAPER_J_FAIL_RATIO.get(str(kind), 1.0),
        }
        unknown = sorted(set(overrides) - {f.name for f in fields(cls)})
        if unknown:
            raise ConfigError(f"objective: unknown setting {show(unknown[0])}")
        if kind == "ofr_relative" and "lambdas" not in overrides:
            tau = float(limit_lap_time) / PAPER_T_LIMIT
            rho = float(reference_length) / PAPER_D_REF
            l1, l2, l3, l4 = cls.lambdas
            values["lambdas"] = (l1, l2 * tau, l3 / rho, l4 * tau)
        values.update(overrides)
        return cls(**values)

    @classmethod
    def from_dict(cls, data: Any, source: str = "objective") -> ObjectiveConfig:
        """Strictly build settings from a mapping (unknown keys are an error)."""
        return from_mapping(cls, data, source)

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping accepted by :meth:`from_dict`."""
        return {
            "kind": self.kind,
            "lambdas": list(self.lambdas),
            "t_lb": self.t_lb,
            "d_tol": self.d_tol,
            "d_ub": self.d_ub,
            "D_lb": self.D_lb,
            "D_ref": self.D_ref,
            "J_fail": self.J_fail,
            "alpha": self.alpha,
        }


@dataclass(frozen=True)
class ObjectiveResult:
    """The objective value of one lap.

    Attributes
    ----------
    J
        Objective value [s] (``J_fail`` when failed).
    failed
        Whether the lap counts as failed.
    reason
        ``obs.failure``, ``"unfinished"`` (no finite lap time),
        ``"non_finite"`` (a non-finite point or distance), ``"drift"`` or
        ``"short"`` when failed; ``None`` otherwise.
    terms
        The measured quantities ``T_lap`` [s], ``trajectory_length`` [m],
        ``max_step`` [m], ``max_abs_d`` [m], ``mean_abs_d`` [m], and the
        components that are finite: ``L``, ``I``, ``B`` [s] and, for the
        baseline, ``deviation`` = ``alpha * mean_abs_d`` [s].
    """

    J: float
    failed: bool
    reason: str | None
    terms: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping (non-finite terms become ``None``)."""
        return {
            "J": self.J,
            "failed": self.failed,
            "reason": self.reason,
            "terms": {k: (v if math.isfinite(v) else None) for k, v in self.terms.items()},
        }

    def _status(self) -> str:
        return f"failed: {self.reason}" if self.failed else "ok"

    def __repr__(self) -> str:
        from vpbo._format import fmt

        parts = [f"{k} {fmt(self.terms[k], 3, 's')}" for k in _TERM_UNITS if k in self.terms and _TERM_UNITS[k] == "s"]
        return f"ObjectiveResult(J {fmt(self.J, 3, 's')}, {self._status()}; " + ", ".join(parts) + ")"

    def _repr_html_(self) -> str:
        from vpbo._format import fmt, html_table

        rows = [(k, fmt(self.terms[k], 3, _TERM_UNITS[k])) for k in _TERM_UNITS if k in self.terms]
        return html_table(f"Objective J = {self.J:.3f} s ({self._status()})", rows)

    def plot(self, ax: Axes | None = None, *, title: str | None = None) -> Axes:
        """Draw the components ``L``, ``I``, ``B`` and ``J`` as bars [s].

        Parameters
        ----------
        ax
            Axes to draw onto; a new pyplot figure when ``None``.
        title
            Axes title; by default ``J`` and the failure reason, if any
            (:func:`vpbo.viz.tuning.plot_objective_terms`).

        Returns
        -------
        matplotlib.axes.Axes
        """
        from vpbo.viz.figure import axes_for
        from vpbo.viz.tuning import plot_objective_terms

        return plot_objective_terms(self, axes_for(ax, (6.0, 2.8), pyplot=True), title)


def _steps(points: np.ndarray) -> np.ndarray:
    P = np.asarray(points, dtype=float)
    if P.shape[0] < 2:
        return np.zeros(0)
    return np.asarray(np.linalg.norm(np.diff(P, axis=0), axis=1), dtype=float)


def trajectory_length(points: np.ndarray) -> float:
    """Polyline length ``sum_i |p_{i+1} - p_i|`` [m] of points ``(N, 2)``.

    Returns 0 for fewer than two points.
    """
    return float(_steps(points).sum())


def max_step(points: np.ndarray) -> float:
    """Largest distance between consecutive points ``(N, 2)`` [m] (0 if N < 2)."""
    s = _steps(points)
    return float(s.max()) if s.size else 0.0


def evaluate(obs: LapObservation, config: ObjectiveConfig) -> ObjectiveResult:
    """Objective value of one lap.

    Parameters
    ----------
    obs
        The lap.
    config
        Objective kind and constants.

    Returns
    -------
    The value, whether the lap failed and why, and the terms.
    """
    l1, l2, l3, l4 = config.lambdas
    T = obs.lap_time
    length = trajectory_length(obs.points)
    step = max_step(obs.points)
    abs_d = np.abs(obs.d)
    max_abs_d = float(abs_d.max()) if abs_d.size else 0.0
    mean_abs_d = float(abs_d.mean()) if abs_d.size else 0.0
    terms: dict[str, float] = {
        "T_lap": T,
        "trajectory_length": length,
        "max_step": step,
        "max_abs_d": max_abs_d,
        "mean_abs_d": mean_abs_d,
    }
    finite_geometry = bool(np.isfinite(obs.points).all() and np.isfinite(obs.d).all())
    if math.isfinite(T):
        terms["L"] = T + l1 * min(T - config.t_lb, 0.0)
    if finite_geometry:
        terms["I"] = l2 * math.tanh(l3 * (length - config.D_ref))
        terms["B"] = l4 * math.log(1.0 / max(max_abs_d / config.d_tol, 1.0))
        if config.kind == "baseline":
            terms["deviation"] = config.alpha * mean_abs_d

    reason: str | None = None
    if obs.failure is not None:
        reason = obs.failure
    elif not math.isfinite(T):
        reason = "unfinished"
    elif not finite_geometry:
        reason = "non_finite"
    elif step >= config.d_ub:
        reason = "drift"
    elif length < config.D_lb:
        reason = "short"
    if reason is not None:
        return ObjectiveResult(float(config.J_fail), True, reason, terms)

    kind = config.kind
    if kind in ("ofr", "ofr_relative"):
        J = terms["L"] + terms["I"] + terms["B"]
    elif kind == "baseline":
        J = T + terms["deviation"]
    elif kind == "ablation1":
        J = terms["L"] + terms["B"]
    elif kind == "ablation2":
        J = T + terms["B"] + terms["I"]
    else:
        J = terms["L"] + terms["I"]
    return ObjectiveResult(float(J), False, None, terms)


def time_lost_behind(
    dt: np.ndarray, speed: np.ndarray, reference_speed: np.ndarray, ahead: np.ndarray, others_speed: np.ndarray,
    follow_distance: float,
) -> np.ndarray:
    """The time the ego loses behind other cars, per sample (see the module notes) [s].

    Parameters
    ----------
    dt
        Duration of each of the ego's samples [s], shape ``(N,)``.
    speed
        The ego's speed [m/s], shape ``(N,)``.
    reference_speed
        Its reference profile's speed where it is [m/s], shape ``(N,)``, > 0.
    ahead
        Progress of every other car less the ego's [m], shape ``(N, M)``; NaN
        where that car is not racing.
    others_speed
        Speed of every other car [m/s], shape ``(N, M)``.
    follow_distance
        ``X``: the largest distance ahead at which a car holds the ego up [m], > 0.

    Returns
    -------
    numpy.ndarray
        ``dt * max(1 - speed / reference_speed, 0)`` where the ego is held
        up, 0 elsewhere, shape ``(N,)``.
    """
    check_value(follow_distance, _POSITIVE, "follow distance [m]")
    dt = np.asarray(dt, dtype=float).reshape(-1)
    v = np.asarray(speed, dtype=float).reshape(-1)
    v_ref = np.asarray(reference_speed, dtype=float).reshape(-1)
    n = dt.size
    gap = np.asarray(ahead, dtype=float).reshape(n, -1)
    v_o = np.asarray(others_speed, dtype=float).reshape(n, -1)
    with np.errstate(invalid="ignore"):
        slow = (gap > 0.0) & (gap <= follow_distance) & (v_o < v_ref[:, None])
    held = slow.any(axis=1) if gap.shape[1] else np.zeros(n, dtype=bool)
    lost = dt * np.maximum(1.0 - v / v_ref, 0.0)
    return np.where(held, lost, 0.0)


def with_time_lost(result: ObjectiveResult, time_lost: float, weight: float = 1.0) -> ObjectiveResult:
    """``result`` with ``weight * time_lost`` added to ``J`` (``J_h2h`` of the module notes).

    Parameters
    ----------
    result
        A lap's value (:func:`evaluate`).
    time_lost
        ``T_lost`` of the lap [s], >= 0.
    weight
        ``w_lost`` [-], >= 0.

    Returns
    -------
    ObjectiveResult
        A failed lap unchanged but for the term ``time_lost``; otherwise ``J``
        plus ``weight * time_lost``, with the term ``time_lost`` [s].
    """
    check_value(time_lost, Range(0.0), "time lost [s]")
    check_value(weight, Range(0.0), "time-lost weight")
    terms = {**result.terms, "time_lost": float(time_lost)}
    if result.failed:
        return ObjectiveResult(result.J, True, result.reason, terms)
    return ObjectiveResult(float(result.J + weight * time_lost), False, None, terms)
