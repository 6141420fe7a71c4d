"""A proposal of the optimizer, as :meth:`~vpbo.bo.optimizer.BayesianOptimizer.ask` returns it."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

__all__ = ["Trial"]


@dataclass(frozen=True)
class Trial:
    """One proposed point, pending until it is told.

    Attributes
    ----------
    id
        Identifier, unique within the optimizer (0, 1, 2, ... in the order of
        proposal); :meth:`~vpbo.bo.optimizer.BayesianOptimizer.tell` takes it back.
    x
        The parameter vector, shape ``(d,)`` (read-only; integer dimensions hold
        whole numbers on their grid).
    params
        The same point by name: ``int`` for integer dimensions, ``float`` otherwise
        (read-only).
    """

    id: int
    x: np.ndarray
    params: Mapping[str, int | float]

    def __post_init__(self) -> None:
        x = np.array(self.x, dtype=float)
        x.setflags(write=False)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))

    def __repr__(self) -> str:
        values = ", ".join(f"{k}={v}" if isinstance(v, int) else f"{k}={v:.6g}" for k, v in self.params.items())
        return f"Trial(id={self.id}, {values})"
