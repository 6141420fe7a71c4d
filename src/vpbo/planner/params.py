"""Named parameter vectors: the position of every entry of a CasADi parameter vector, by name.

The OCP reads three parameter vectors: the per-stage references (:data:`~vpbo.planner.ocp.STAGE`),
the global weights and constants (:data:`~vpbo.planner.ocp.GLOBAL`) and the car's numbers of the
dynamic model (:data:`~vpbo.planner.dynamics.DYNAMIC`). Each is a :class:`ParamTable` made from its
tuple of names, which is the only place where the order is written down: the OCP reads an entry as
``p[STAGE.v_rvp]``, the runtime fills it as ``P[STAGE.v_rvp] = ...`` or packs a whole vector from a
mapping, so adding a parameter is one edit of its tuple of names.

Reading an attribute of a table is an ordinary attribute look-up of a precomputed int, cheap
enough for the planner's tick.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np


class ParamTable:
    """The positions of the entries of one parameter vector.

    Parameters
    ----------
    names
        The entries' names in their order in the vector; each name is also an attribute of the
        table holding its position (``table.v_rvp == table.names.index("v_rvp")``).

    Examples
    --------
    >>> t = ParamTable(("ref_x", "ref_y", "v_rvp"))
    >>> t.v_rvp, len(t), t.span("ref_x", "ref_y")
    (2, 3, slice(0, 2, None))
    >>> t.pack({"ref_x": 1.0, "ref_y": 2.0, "v_rvp": 3.0}).tolist()
    [1.0, 2.0, 3.0]
    """

    def __init__(self, names: Sequence[str]) -> None:
        names = tuple(names)
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate parameter names in {names}")
        reserved = {n for n in names if n.startswith("_") or hasattr(ParamTable, n)}
        if reserved:
            raise ValueError(f"parameter name {sorted(reserved)[0]!r} is reserved")
        self.names: tuple[str, ...] = names
        self._position = {n: i for i, n in enumerate(names)}
        for i, n in enumerate(names):
            setattr(self, n, i)

    def __getattr__(self, name: str) -> int:
        # Only reached for names that are not entries (the entries are instance attributes).
        raise AttributeError(f"no parameter {name!r} (the entries are {', '.join(self.names)})")

    def __len__(self) -> int:
        return len(self.names)

    def __repr__(self) -> str:
        return f"ParamTable({self.names!r})"

    def index(self, name: str) -> int:
        """Position of ``name`` in the vector."""
        try:
            return self._position[name]
        except KeyError:
            raise KeyError(f"no parameter {name!r} (the entries are {', '.join(self.names)})") from None

    def span(self, first: str, last: str) -> slice:
        """The slice of the entries ``first`` to ``last`` (both included), which must be in that order."""
        start, stop = self.index(first), self.index(last)
        if stop < start:
            raise ValueError(f"{last!r} comes before {first!r}")
        return slice(start, stop + 1)

    def split(self, vector: Any) -> dict[str, Any]:
        """The entries of ``vector`` (a CasADi column or a numpy array, at least ``len(self)`` long) by name."""
        return {n: vector[i] for i, n in enumerate(self.names)}

    def pack(self, values: Mapping[str, float]) -> np.ndarray:
        """The vector (len(self),) of ``values``, which must name every entry and nothing else."""
        missing = [n for n in self.names if n not in values]
        extra = sorted(set(values) - set(self.names))
        if missing or extra:
            raise KeyError(f"parameter values: missing {missing}, unknown {extra}")
        return np.array([float(values[n]) for n in self.names])
