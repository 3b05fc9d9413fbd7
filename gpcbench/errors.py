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
    """Base class of every error raised on purpose by gpcbench.

    Examples
    --------
    >>> import gpcbench
    >>> try:
    ...     gpcbench.load_config({"controller": {"type": "mpc"}})
    ... except gpcbench.GpcbenchError as exc:
    ...     print(type(exc).__name__)
    ConfigError
    """


class ConfigError(GpcbenchError, ValueError):
    """A configuration file, override or argument is invalid (exit code 2).

    Examples
    --------
    >>> import gpcbench
    >>> cfg = gpcbench.default_config()
    >>> gpcbench.replace(cfg, **{"controller.control_horizon": 12})
    Traceback (most recent call last):
    ...
    gpcbench.errors.ConfigError: replace: controller: control_horizon (12) must not exceed prediction_horizon (10)
    """


class DimensionError(GpcbenchError, ValueError):
    """An array argument has the wrong shape (raised by the numerics, python-control style).

    The message names the argument, the expected and the found shape.

    Examples
    --------
    >>> import numpy as np
    >>> from gpcbench.control import discretize
    >>> discretize(np.zeros((6, 6)), np.zeros((5, 4)), 0.02)
    Traceback (most recent call last):
    ...
    gpcbench.errors.DimensionError: Bc: expected (6, n), got (5, 4)
    """


class SimulationError(GpcbenchError, RuntimeError):
    """A closed-loop simulation could not continue (exit code 1).

    Examples
    --------
    >>> import numpy as np
    >>> from gpcbench.plant import Plant
    >>> from gpcbench.robot import SlidingStar
    >>> plant = Plant(SlidingStar(), 0.02, drives=None)
    >>> plant.reset(np.zeros(3), [0.0, 0.0, 1e300])
    >>> plant.step(np.zeros(4))
    Traceback (most recent call last):
    ...
    gpcbench.errors.SimulationError: plant ...
    """


class RunLogError(GpcbenchError, ValueError):
    """A run directory or run.mcap is missing, truncated or unreadable (exit code 2).

    Examples
    --------
    >>> import gpcbench
    >>> gpcbench.read_run("no/such/run")
    Traceback (most recent call last):
    ...
    gpcbench.errors.RunLogError: no/such/run: no such file
    """
