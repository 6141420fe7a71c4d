"""The search space of the optimizer: named, bounded dimensions mapped to and from the unit cube.

A :class:`Space` is a box of :class:`Dimension` objects (continuous, log-scaled or integer
on a grid); :func:`dimensions_from_list` parses them strictly from plain mappings. Build a
space explicitly, for example:

>>> from vpbo.bo import Dimension, Space
>>> names, lower, upper = ("q_v", "gamma"), (1.0, 1.0), (50.0, 10.0)
>>> space = Space(tuple(Dimension(n, lo, hi) for n, lo, hi in zip(names, lower, upper)))
>>> space.names
('q_v', 'gamma')
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, cast

import numpy as np

from vpbo._config import Integer, check_fields, checked, from_mapping
from vpbo.errors import ConfigError, ParamsError, show

__all__ = ["Dimension", "Space", "dimensions_from_list"]


@dataclass(frozen=True)
class Dimension:
    """One named, bounded parameter.

    Attributes
    ----------
    name
        Parameter name (unique within a :class:`Space`).
    low, high
        Bounds, ``low < high``, in the parameter's own unit.
    integer
        Integer parameter searched on the grid ``low, low + step, ..., high``.
    log
        Search on a logarithmic scale (requires ``low > 0``; not combinable
        with ``integer``).
    step
        Grid spacing of an integer dimension (``high - low`` must be a
        multiple of it); must stay 1 for continuous dimensions.
    """

    name: str
    low: float
    high: float
    integer: bool = False
    log: bool = False
    step: int = checked(1, Integer(1))

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"dimension name must be a non-empty string, got {show(self.name)}")
        check_fields(self, what=f"dimension {self.name}")
        if not self.low < self.high:
            raise ConfigError(
                f"dimension {self.name}: low ({self.low}) must be below high ({self.high})"
            )
        if self.log and self.low <= 0.0:
            raise ConfigError(f"dimension {self.name}: a log dimension needs low > 0")
        if self.integer:
            if self.log:
                raise ConfigError(f"dimension {self.name}: integer dimensions cannot be log")
            if float(self.low) != round(self.low) or float(self.high) != round(self.high):
                raise ConfigError(f"dimension {self.name}: integer bounds must be integers")
            if round(self.high - self.low) % self.step != 0:
                raise ConfigError(
                    f"dimension {self.name}: high - low ({self.high - self.low:g}) is not a "
                    f"multiple of step ({self.step})"
                )
        elif self.step != 1:
            raise ConfigError(f"dimension {self.name}: step applies to integer dimensions only")

    @property
    def grid(self) -> np.ndarray | None:
        """Grid values of an integer dimension, shape ``(k,)``; ``None`` otherwise."""
        if not self.integer:
            return None
        return np.arange(round(self.low), round(self.high) + 1, self.step, dtype=float)


@dataclass(frozen=True)
class Space:
    """A box of named parameters, mapped to and from the unit cube.

    Attributes
    ----------
    dims
        The dimensions, in the order of the parameter vector.
    """

    dims: tuple[Dimension, ...]

    def __post_init__(self) -> None:
        dims = tuple(self.dims)
        if not dims:
            raise ConfigError("a search space needs at least one dimension")
        for d in dims:
            if not isinstance(d, Dimension):
                raise ConfigError(f"space dimensions must be Dimension objects, got {show(d)}")
        names = [d.name for d in dims]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ConfigError(f"duplicate dimension name {show(dup[0])}")
        object.__setattr__(self, "dims", dims)

    def __len__(self) -> int:
        return len(self.dims)

    @property
    def ndim(self) -> int:
        """Number of dimensions ``d``."""
        return len(self.dims)

    @property
    def names(self) -> tuple[str, ...]:
        """Dimension names, length ``d``."""
        return tuple(d.name for d in self.dims)

    @property
    def bounds(self) -> np.ndarray:
        """Bounds ``[[low, high], ...]``, shape ``(d, 2)``."""
        return np.array([[d.low, d.high] for d in self.dims], dtype=float)

    def _as_2d(self, X: np.ndarray | Sequence[Any], what: str) -> tuple[np.ndarray, bool]:
        A = np.asarray(X, dtype=float)
        one = A.ndim == 1
        A = np.atleast_2d(A)
        if A.ndim != 2 or A.shape[1] != self.ndim:
            raise ParamsError(
                f"{what}: expected shape (n, {self.ndim}), got {np.shape(X)}"
            )
        return A, one

    def to_unit(self, X: np.ndarray | Sequence[Any]) -> np.ndarray:
        """Map parameter vectors to the unit cube.

        Parameters
        ----------
        X
            Parameter vectors, shape ``(n, d)`` (or ``(d,)``), in the
            dimensions' own units.

        Returns
        -------
        Unit-cube coordinates, same shape as ``X``. Log dimensions map
        ``log(x)`` linearly, the others ``x``.
        """
        A, one = self._as_2d(X, "to_unit")
        U = np.empty_like(A)
        for j, d in enumerate(self.dims):
            if d.log:
                U[:, j] = (np.log(A[:, j]) - math.log(d.low)) / (math.log(d.high) - math.log(d.low))
            else:
                U[:, j] = (A[:, j] - d.low) / (d.high - d.low)
        return U[0] if one else U

    def from_unit(self, U: np.ndarray | Sequence[Any]) -> np.ndarray:
        """Map unit-cube coordinates to parameter vectors.

        Parameters
        ----------
        U
            Coordinates, shape ``(n, d)`` (or ``(d,)``); values are clipped to
            ``[0, 1]``.

        Returns
        -------
        Parameter vectors, same shape as ``U``, inside the bounds; integer
        dimensions are rounded onto their grid.
        """
        A, one = self._as_2d(U, "from_unit")
        A = np.clip(A, 0.0, 1.0)
        X = np.empty_like(A)
        for j, d in enumerate(self.dims):
            if d.log:
                X[:, j] = np.exp(math.log(d.low) + A[:, j] * (math.log(d.high) - math.log(d.low)))
            elif d.integer:
                k = np.round(A[:, j] * (d.high - d.low) / d.step)
                X[:, j] = d.low + k * d.step
            else:
                X[:, j] = d.low + A[:, j] * (d.high - d.low)
            X[:, j] = np.clip(X[:, j], d.low, d.high)
        return cast("np.ndarray", X[0] if one else X)

    def snap_unit(self, U: np.ndarray) -> np.ndarray:
        """Round unit coordinates so that integer dimensions sit on their grid.

        Parameters
        ----------
        U
            Coordinates, shape ``(n, d)``.

        Returns
        -------
        Coordinates, shape ``(n, d)``, clipped to ``[0, 1]``; continuous
        dimensions are unchanged.
        """
        A = np.clip(np.asarray(U, dtype=float), 0.0, 1.0)
        idx = [j for j, d in enumerate(self.dims) if d.integer]
        if idx:
            A = A.copy()
            for j in idx:
                d = self.dims[j]
                n_steps = (d.high - d.low) / d.step
                A[:, j] = np.round(A[:, j] * n_steps) / n_steps
        return cast("np.ndarray", A)

    def validate(self, x: np.ndarray | Sequence[Any]) -> np.ndarray:
        """Check one parameter vector.

        Parameters
        ----------
        x
            Parameter vector, shape ``(d,)``.

        Returns
        -------
        The vector as a float array, shape ``(d,)``.

        Raises
        ------
        ParamsError
            Wrong length, a non-finite value, a value out of bounds, or an
            integer dimension off its grid; the message names the dimension.
        """
        try:
            a = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            raise ParamsError(f"parameter vector is not numeric: {show(x)}") from None
        if a.ndim != 1 or a.shape[0] != self.ndim:
            raise ParamsError(
                f"parameter vector must have {self.ndim} values ({', '.join(self.names)}), "
                f"got shape {a.shape}"
            )
        for j, d in enumerate(self.dims):
            v = float(a[j])
            if not math.isfinite(v):
                raise ParamsError(f"parameter {d.name}: must be finite, got {v}")
            tol = 1e-9 * max(1.0, abs(d.high - d.low))
            if v < d.low - tol or v > d.high + tol:
                raise ParamsError(f"parameter {d.name} = {v:g} is outside [{d.low:g}, {d.high:g}]")
            if d.integer:
                k = (v - d.low) / d.step
                if abs(k - round(k)) > 1e-9:
                    raise ParamsError(
                        f"parameter {d.name} = {v:g} is not on its grid "
                        f"({d.low:g}, {d.low + d.step:g}, ..., {d.high:g})"
                    )
        return a.copy()

    def params(self, x: np.ndarray | Sequence[Any]) -> dict[str, int | float]:
        """One parameter vector as a mapping ``name -> value``.

        Parameters
        ----------
        x
            Parameter vector, shape ``(d,)`` (checked by :meth:`validate`).

        Returns
        -------
        dict
            In the order of the dimensions; integer dimensions as Python
            ``int`` on their grid, the others as ``float``.
        """
        a = self.validate(x)
        out: dict[str, int | float] = {}
        for d, v in zip(self.dims, a, strict=True):
            if d.integer:
                out[d.name] = int(round(d.low)) + d.step * int(round((float(v) - d.low) / d.step))
            else:
                out[d.name] = float(v)
        return out

    def contains(self, x: np.ndarray | Sequence[Any]) -> bool:
        """Whether ``x`` (shape ``(d,)``) passes :meth:`validate`."""
        try:
            self.validate(x)
        except ParamsError:
            return False
        return True

    def with_horizon(self, n_min: int, n_max: int, step: int = 1) -> Space:
        """Replace dimension 0 by an integer horizon ``N_p`` in stages.

        Parameters
        ----------
        n_min, n_max
            Smallest and largest horizon [stages].
        step
            Grid spacing [stages]; ``n_max - n_min`` must be a multiple.
        """
        dim = Dimension("N_p", float(n_min), float(n_max), integer=True, step=int(step))
        return Space((dim,) + self.dims[1:])

    def with_dimension(self, dim: Dimension) -> Space:
        """Replace the dimension of the same name by ``dim``."""
        if dim.name not in self.names:
            raise ConfigError(f"no dimension named {show(dim.name)} (have {', '.join(self.names)})")
        return Space(tuple(dim if d.name == dim.name else d for d in self.dims))

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping accepted by :meth:`from_dict` (JSON/YAML-ready)."""
        return {"dims": [asdict(d) for d in self.dims]}

    @classmethod
    def from_dict(cls, data: Any, source: str = "space") -> Space:
        """Build a space from ``{"dims": [{"name", "low", "high", ...}, ...]}``.

        Unknown keys, missing fields and invalid bounds raise
        :class:`~vpbo.errors.ConfigError` naming ``source``.
        """
        if not isinstance(data, Mapping):
            raise ConfigError(f"{source}: expected a mapping with key 'dims'")
        unknown = sorted(set(map(str, data)) - {"dims"})
        if unknown:
            raise ConfigError(f"{source}: unknown key {show(unknown[0])} (allowed: dims)")
        raw = data.get("dims")
        if not isinstance(raw, list | tuple) or not raw:
            raise ConfigError(f"{source}: dims must be a non-empty list")
        return cls(dimensions_from_list(raw, source))


def dimensions_from_list(raw: Sequence[Any], source: str = "space") -> tuple[Dimension, ...]:
    """Strictly parse a list of dimension mappings (``name``, ``low``, ``high``, ...)."""
    dims = []
    for i, item in enumerate(raw):
        where = f"{source}: dims[{i}]"
        if not isinstance(item, Mapping):
            raise ConfigError(f"{where}: expected a mapping")
        for key in ("name", "low", "high"):
            if key not in item:
                raise ConfigError(f"{where}: missing key {show(key)}")
        dims.append(from_mapping(Dimension, item, where))
    return tuple(dims)
