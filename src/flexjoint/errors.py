"""Exception hierarchy of flexjoint.

Every error that flexjoint raises on purpose derives from :class:`FlexjointError`.
The command-line interface turns any of them into one line on standard error and
exit status 2. Classes that describe bad input also derive from :class:`ValueError`
so that generic callers can catch them the usual way.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "ExecutionError",
    "FlexjointError",
    "ParameterError",
    "StudyError",
]


class FlexjointError(Exception):
    """Base class of every error raised deliberately by flexjoint."""


class ParameterError(FlexjointError, ValueError):
    """A physical or numerical parameter is invalid (NaN, negative inertia, ...)."""


class ConfigError(FlexjointError, ValueError):
    """A configuration (name, file, key, type) is invalid or cannot be read."""


class StudyError(FlexjointError):
    """A tuning study cannot be created, opened or resumed."""


class ExecutionError(FlexjointError):
    """Batch work could not be completed where it was sent (a task failed, workers were lost)."""
