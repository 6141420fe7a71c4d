"""Exceptions for errors a user can cause.

Every error raised for bad input (a track file, a parameter file, a
configuration value, a missing compiler) derives from :class:`VpboError`.
The command line turns these into one line on stderr and a non-zero exit.
"""

from __future__ import annotations


class VpboError(Exception):
    """Base class of all user-facing vpbo errors."""


class TrackError(VpboError):
    """A track file or track geometry is invalid."""


class ConfigError(VpboError):
    """A configuration or vehicle file, or a setting, is invalid."""


class ParamsError(VpboError):
    """A planner parameter vector or params file is invalid."""


class CompileError(VpboError):
    """Generating or compiling a solver failed."""


class LogError(VpboError):
    """A tuning log is corrupt or inconsistent."""


class TrackWarning(UserWarning):
    """A track loads, but its geometry may not be what the file meant (a spline bowing between sparse points)."""
