"""Exception hierarchy of gpcbench.

One base class, :class:`GpcbenchError`; each subclass also inherits the matching
built-in so that callers who do not know gpcbench can still catch it. The CLI
catches :class:`GpcbenchError` once: :class:`ConfigError` (and other bad-input
errors) exit 2, everything else exits 1.

:class:`ConfigError` belongs to the config and CLI edge. The numerics (``robot``,
``control``, ``plant``, ...) raise :class:`DimensionError` for wrongly shaped arrays and a
plain ``ValueError`` for other bad arguments, so a notebook user is never told that their
config is bad when they passed a wrong array.
"""

from __future__ import annotations


class GpcbenchError(Exception):
    """Base class of every error raised on purpose by gpcbench."""


class ConfigError(GpcbenchError, ValueError):
    """A configuration file, override or argument is invalid (exit code 2)."""


class DimensionError(GpcbenchError, ValueError):
    """An array argument has the wrong shape (raised by the numerics, python-control style).

    The message names the argument, the expected and the found shape:
    ``"A: expected (6, 6), got (6, 4)"``.
    """


class SimulationError(GpcbenchError, RuntimeError):
    """A closed-loop simulation could not continue (exit code 1)."""


class RunLogError(GpcbenchError, ValueError):
    """A run directory or run.mcap is missing, truncated or unreadable (exit code 2)."""
