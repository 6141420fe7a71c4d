"""Exceptions for errors a user can cause.

Every error raised for bad input (a track file, a parameter file, a
configuration value, a missing compiler) derives from :class:`VpboError`.
The command line turns these into one line on stderr and a non-zero exit.

The errors of a bad value (:class:`TrackError`, :class:`ConfigError`,
:class:`ParamsError`, :class:`LogError`) are also :class:`ValueError`, so
``except ValueError`` catches them as it would the standard library's.
:class:`CompileError`, a failure of the machine rather than of a value, is not.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

MAX_MESSAGE = 600
"""Longest message of a :class:`VpboError` [characters]; a longer one is cut and ends in ``...``."""

MAX_QUOTE = 80
"""Longest quotation of a value in a message (:func:`show`) [characters]."""


def show(value: Any, limit: int = MAX_QUOTE) -> str:
    """The ``repr`` of a value for an error message, at most ``limit`` characters.

    Numpy scalars are shown as the Python numbers they hold (``-0.5``, not
    ``np.float64(-0.5)``). Large containers are not rendered in full: only
    enough of them to fill ``limit`` characters is formatted, so quoting a
    value costs O(``limit``) time and memory whatever its size.

    Parameters
    ----------
    value
        Any object.
    limit
        Longest result [characters], at least 8.
    """
    text = _bounded_repr(value, max(8, limit) + 1)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _bounded_repr(value: Any, budget: int, depth: int = 0) -> str:
    """``repr`` of ``value``, stopping once ``budget`` characters are produced."""
    item = getattr(value, "item", None)
    if callable(item) and type(value).__module__ == "numpy" and getattr(value, "ndim", 1) == 0:
        value = item()
    if isinstance(value, list | tuple | dict | set | frozenset):
        if depth > 20:
            return "..."
        if isinstance(value, dict):
            opening, closing = "{", "}"
            items: Iterator[str] = (f"{_bounded_repr(k, budget, depth + 1)}: {_bounded_repr(v, budget, depth + 1)}"
                          for k, v in value.items())
        else:
            opening, closing = ("[", "]") if isinstance(value, list) else ("(", ")")
            if isinstance(value, set | frozenset):
                opening, closing = "{", "}"
            items = (_bounded_repr(v, budget, depth + 1) for v in value)
        out = opening
        for i, text in enumerate(items):
            out += (", " if i else "") + text
            if len(out) > budget:
                return out[:budget]
        return out + closing
    text = repr(value) if not isinstance(value, str) or len(value) <= budget else repr(value[:budget])
    return text[:budget] if len(text) > budget else text


class VpboError(Exception):
    """Base class of all user-facing vpbo errors.

    A message longer than :data:`MAX_MESSAGE` characters is cut to that
    length, so no input can make an error message large.
    """

    def __init__(self, *args: object) -> None:
        if len(args) == 1 and isinstance(args[0], str) and len(args[0]) > MAX_MESSAGE:
            args = (args[0][: MAX_MESSAGE - 3] + "...",)
        super().__init__(*args)


class TrackError(VpboError, ValueError):
    """A track file or track geometry is invalid."""


class ConfigError(VpboError, ValueError):
    """A configuration or vehicle file, or a setting, is invalid."""


class ParamsError(VpboError, ValueError):
    """A planner parameter vector or params file is invalid."""


class CompileError(VpboError):
    """Generating or compiling a solver failed."""


class LogError(VpboError, ValueError):
    """A tuning log is corrupt or inconsistent."""


class InstalledHpipmWarning(UserWarning):
    """The HPIPM ``vpbo hpipm install`` put in the solver cache is unusable here: the planner uses CasADi's."""


class TrackWarning(UserWarning):
    """A track loads, but its geometry may not be what the file meant (a spline bowing between sparse points)."""
