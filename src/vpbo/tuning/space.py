"""The search space of a tuning run: the paper's θ space and the ``space`` section of the settings.

:func:`paper_space` is the paper's nine-dimensional θ with its bounds;
:class:`SpaceSettings` (the ``space`` section of
:class:`~vpbo.tuning.settings.TuningSettings`) puts the horizon on an
integer grid for a reference line and replaces or fixes dimensions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

from vpbo._config import Integer, check_fields, check_value, checked
from vpbo.bo import Dimension, Space, dimensions_from_list
from vpbo.errors import ConfigError, show
from vpbo.planner import THETA_NAMES
from vpbo.planner.theta import HORIZON_RANGE, THETA_LOWER, THETA_UPPER

__all__ = ["FALLBACK_HORIZON_MIN", "SpaceSettings", "paper_space"]

FALLBACK_HORIZON_MIN: int = 6
"""Shortest horizon [stages] of the default grid on a reference line too long for the paper's
fraction (``floor(0.1 * D_ref)`` above ``horizon_max``): the paper's reported optimum, N_p = 6."""


def paper_space() -> Space:
    """The paper's nine-dimensional θ search space with its bounds.

    The first dimension ``N_p`` is the continuous horizon multiplier in
    ``[0.1, 1]`` (the planner uses ``floor(N_p * D_ref)`` stages).

    Returns
    -------
    Space
        Nine continuous dimensions named :data:`~vpbo.planner.theta.THETA_NAMES`,
        bounded by :data:`~vpbo.planner.theta.THETA_LOWER` and
        :data:`~vpbo.planner.theta.THETA_UPPER`.
    """
    return Space(
        tuple(Dimension(n, lo, hi) for n, lo, hi in zip(THETA_NAMES, THETA_LOWER, THETA_UPPER, strict=True))
    )


@dataclass(frozen=True)
class SpaceSettings:
    """The search space: the paper's θ with the horizon on an integer grid.

    Attributes
    ----------
    horizon_min
        Smallest horizon [stages]; ``None`` means ``floor(0.1 * D_ref)``, the
        paper's lower bound of θ₁.
    horizon_max
        Largest horizon [stages]; the grid ends at the largest value not above
        it (and not above ``floor(D_ref)``, the paper's upper bound). Long
        horizons cost solve time; the paper's optimum is 6 stages.
    horizon_step
        Grid spacing [stages].
    dims
        Dimensions replacing the default of the same name (bounds, ``log``);
        a continuous ``N_p`` dimension is read as the paper's fraction θ₁
        (``N_p = floor(θ₁ · D_ref)``).
    fixed
        Parameters held at a value and not searched, ``(name, value)`` pairs.
        ``None`` means the planner's default: nothing for VPMPCC; for MPCC,
        which has no velocity-prediction term and no v_p input, ``q_v = 0``
        and ``q_dvp = 1`` (its lower bound; MPCC's cost does not use it).
    """

    horizon_min: int | None = checked(None, Integer(2))
    horizon_max: int = checked(40, Integer(1))
    horizon_step: int = checked(2, Integer(1))
    dims: tuple[Dimension, ...] = ()
    fixed: tuple[tuple[str, float], ...] | None = None

    def __post_init__(self) -> None:
        check_fields(self, what="space:")
        top = HORIZON_RANGE[1]
        if self.horizon_max > top or (self.horizon_min is not None and self.horizon_min > top):
            raise ConfigError(f"space: the horizon must stay within {HORIZON_RANGE[0]}-{top} stages, got "
                              f"min {show(self.horizon_min)}, max {show(self.horizon_max)}")
        dims = tuple(self.dims)
        names = [d.name for d in dims]
        for n in names:
            if n not in THETA_NAMES:
                raise ConfigError(f"space: unknown parameter {show(n)} in dims (have {', '.join(THETA_NAMES)})")
            if names.count(n) > 1:
                raise ConfigError(f"space: parameter {show(n)} appears twice in dims")
        object.__setattr__(self, "dims", dims)
        if self.fixed is not None:
            fixed = tuple((str(k), float(v)) for k, v in self.fixed)
            keys = [k for k, _ in fixed]
            for k in keys:
                if k not in THETA_NAMES:
                    raise ConfigError(f"space: unknown fixed parameter {show(k)} (have {', '.join(THETA_NAMES)})")
                if keys.count(k) > 1:
                    raise ConfigError(f"space: fixed parameter {show(k)} given twice")
                if k in names:
                    raise ConfigError(f"space: parameter {show(k)} is both fixed and in dims")
            object.__setattr__(self, "fixed", tuple(sorted(fixed)))

    def fixed_for(self, planner: str) -> dict[str, float]:
        """The fixed parameters for ``planner`` (``"vpmpcc"`` or ``"mpcc"``)."""
        if self.fixed is None:
            return {"q_v": 0.0, "q_dvp": 1.0} if planner == "mpcc" else {}
        return dict(self.fixed)

    def _searches_horizon_grid(self, planner: str) -> bool:
        """Whether the space searches the horizon on the stage grid (not a ``dims`` override, not fixed)."""
        return "N_p" not in {d.name for d in self.dims} and "N_p" not in self.fixed_for(planner)

    def horizon_grid(self, reference_length: float) -> tuple[int, int, int]:
        """``(n_min, n_max, step)`` of the horizon grid [stages] for ``D_ref`` [m].

        Without ``horizon_min`` the grid starts at the paper's ``floor(0.1 * D_ref)``;
        where that leaves no second value up to ``horizon_max`` (a reference
        line longer than about 10 ``horizon_max`` metres), it starts at
        :data:`FALLBACK_HORIZON_MIN` stages instead (:meth:`horizon_note` says so).

        Raises
        ------
        ConfigError
            The grid has one value.
        """
        return self._grid(reference_length)[0]

    def horizon_note(self, reference_length: float, planner: str = "vpmpcc") -> str | None:
        """The one-line warning of a horizon grid that cannot follow the paper's fraction, else ``None``."""
        if not self._searches_horizon_grid(planner):
            return None
        return self._grid(reference_length)[1]

    def _grid(self, reference_length: float) -> tuple[tuple[int, int, int], str | None]:
        step = self.horizon_step
        note = None
        if self.horizon_min is not None:
            lo = self.horizon_min
        else:
            lo = max(2, math.floor(0.1 * reference_length))
            fallback = min(FALLBACK_HORIZON_MIN, self.horizon_max - step)
            if lo + step > self.horizon_max and fallback >= HORIZON_RANGE[0]:
                note = (f"space: the paper's shortest horizon on this {reference_length:.0f} m reference line, "
                        f"floor(0.1 * D_ref) = {lo} stages, leaves no grid up to horizon max {self.horizon_max}; "
                        f"the horizon is searched in stages from {fallback} instead")
                lo = fallback
        cap = min(self.horizon_max, max(math.floor(reference_length), lo + step))
        hi = lo + step * ((cap - lo) // step)
        if hi <= lo:
            raise ConfigError(
                f"space: the horizon grid from {lo} with step {step} up to {self.horizon_max} has one value; "
                "widen horizon max"
            )
        return (lo, hi, step), note

    def space(self, planner: str, reference_length: float) -> Space:
        """The search space for ``planner`` on a reference line of ``D_ref`` [m]."""
        space = paper_space()
        if self._searches_horizon_grid(planner):
            space = space.with_horizon(*self.horizon_grid(reference_length))
        for dim in self.dims:
            space = space.with_dimension(dim)
        fixed = self.fixed_for(planner)
        kept = tuple(d for d in space.dims if d.name not in fixed)
        if not kept:
            raise ConfigError("space: every parameter is fixed; nothing to tune")
        return Space(kept)

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping accepted by :meth:`from_dict`."""
        out: dict[str, Any] = {
            "horizon": {"min": self.horizon_min, "max": self.horizon_max, "step": self.horizon_step},
            "dims": [asdict(d) for d in self.dims],
        }
        if self.fixed is not None:
            out["fixed"] = dict(self.fixed)
        return out

    @classmethod
    def from_dict(cls, data: Any, source: str = "space") -> SpaceSettings:
        """Strictly build from ``{horizon: {min, max, step}, dims: [...], fixed: {name: value}}``."""
        if data is None:
            return cls()
        if not isinstance(data, Mapping):
            raise ConfigError(f"{source}: expected a mapping")
        unknown = sorted(set(map(str, data)) - {"horizon", "dims", "fixed"})
        if unknown:
            raise ConfigError(f"{source}: unknown key {show(unknown[0])} (allowed: dims, fixed, horizon)")
        kwargs: dict[str, Any] = {}
        horizon = data.get("horizon")
        if horizon is not None:
            if not isinstance(horizon, Mapping):
                raise ConfigError(f"{source}: horizon: expected a mapping with min, max, step")
            bad = sorted(set(map(str, horizon)) - {"min", "max", "step"})
            if bad:
                raise ConfigError(f"{source}: horizon: unknown key {show(bad[0])} (allowed: max, min, step)")
            for key, attr in (("min", "horizon_min"), ("max", "horizon_max"), ("step", "horizon_step")):
                if key in horizon and not (key == "min" and horizon[key] is None):
                    value = horizon[key]
                    check_value(value, Integer(), f"{source}: horizon: {key}")
                    kwargs[attr] = value
        raw_dims = data.get("dims")
        if raw_dims is not None:
            if not isinstance(raw_dims, list | tuple):
                raise ConfigError(f"{source}: dims: expected a list of dimensions")
            kwargs["dims"] = dimensions_from_list(raw_dims, source)
        fixed = data.get("fixed")
        if fixed is not None:
            if not isinstance(fixed, Mapping):
                raise ConfigError(f"{source}: fixed: expected a mapping of parameter to value")
            pairs = []
            for k, v in fixed.items():
                if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(float(v)):
                    raise ConfigError(f"{source}: fixed: {k}: expected a finite number, got {show(v)}")
                pairs.append((str(k), float(v)))
            kwargs["fixed"] = tuple(pairs)
        try:
            return cls(**kwargs)
        except ConfigError as exc:
            message = str(exc).removeprefix("space: ")
            for attr, key in (("horizon_min", "min"), ("horizon_max", "max"), ("horizon_step", "step")):
                message = message.replace(f"{attr}:", f"horizon: {key}:")  # the YAML keys
            raise ConfigError(f"{source}: {message}") from None
