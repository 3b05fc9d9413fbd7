"""The one checker of array shapes, finiteness and scalar ranges used by every numeric module.

Messages follow python-control: the argument's name, what was expected and what was found
(``"A: expected (6, 6), got (6, 4)"``, ``"dt must be a finite number > 0 [s], got -1"``).
Shape errors raise :class:`~gpcbench.errors.DimensionError`, every other bad value a plain
``ValueError``; both are ``ValueError`` s. The config edge translates them into
``ConfigError`` where a field name is known.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gpcbench.errors import DimensionError

__all__ = ["check_array", "check_choice", "check_int", "check_real", "format_shape"]


def format_shape(shape: Sequence[int | None]) -> str:
    """Write a shape as numpy prints it, ``None`` as ``n``: ``(6,)``, ``(n, 4)``.

    Examples
    --------
    >>> format_shape((6,)), format_shape((None, 4))
    ('(6,)', '(n, 4)')
    """
    text = ", ".join("n" if s is None else str(s) for s in shape)
    return f"({text},)" if len(shape) == 1 else f"({text})"


def check_array(
    name: str,
    value: Any,
    shape: tuple[int | None, ...],
    *,
    finite: bool = True,
) -> NDArray[np.float64]:
    """Convert `value` to a float array and check its shape (and finiteness).

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : array_like
        The value to check.
    shape : tuple of int or None
        Expected shape; ``None`` matches any length along that axis.
    finite : bool, optional
        Also require every element to be finite (default True).

    Returns
    -------
    ndarray of float64
        `value` as a float array (no copy when it already is one).

    Raises
    ------
    DimensionError
        (a ``ValueError``) ``"<name>: expected (6,), got (5,)"``.
    ValueError
        ``"<name> must be finite (no NaN or inf)"``, or a value that is not numeric.

    Examples
    --------
    >>> check_array("x", [1.0, 2.0], (2,))
    array([1., 2.])
    >>> check_array("A", np.zeros((4, 6)), (6, 4))
    Traceback (most recent call last):
    ...
    gpcbench.errors.DimensionError: A: expected (6, 4), got (4, 6)
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a numeric array, got {type(value).__name__}") from exc
    found = arr.shape
    if found != shape:
        # A loop, not any(generator): this runs in every checked call of the control loop.
        ok = len(found) == len(shape)
        if ok:
            for s, a in zip(shape, found, strict=True):
                if s is not None and s != a:
                    ok = False
                    break
        if not ok:
            raise DimensionError(f"{name}: expected {format_shape(shape)}, got {format_shape(found)}")
    # Small arrays (states, references, previews): math.isfinite on a list beats the ufunc's
    # call overhead up to a few dozen entries.
    if finite and not (
        all(map(math.isfinite, arr.ravel().tolist())) if arr.size <= 64 else np.isfinite(arr).all()
    ):
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    return arr


def check_int(name: str, value: Any, lo: int, hi: int | None = None, rule: str = "") -> int:
    """Check an integer argument in ``lo..hi`` (booleans refused).

    Parameters
    ----------
    name : str
        Argument name for the message.
    value : int
        The value.
    lo, hi : int
        Inclusive bounds; ``hi=None`` for none.
    rule : str, optional
        The rule as the message should state it (default ``">= lo"`` or ``"in lo..hi"``).

    Returns
    -------
    int

    Raises
    ------
    ValueError
        ``"<name> must be an integer >= 1, got 0"``.

    Examples
    --------
    >>> check_int("N", 10, 1)
    10
    """
    ok = isinstance(value, int | np.integer) and not isinstance(value, bool)
    if ok and value >= lo and (hi is None or value <= hi):
        return int(value)
    if not rule:
        rule = f">= {lo}" if hi is None else f"in {lo}..{hi}"
    raise ValueError(f"{name} must be an integer {rule}, got {value!r}")


def check_real(
    name: str,
    value: Any,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    unit: str = "",
) -> float:
    """Check a finite real scalar (booleans refused) within optional bounds.

    Parameters
    ----------
    name : str
        Argument name for the message.
    value : float
        The value.
    lo, hi : float, optional
        Bounds; ``lo`` is exclusive when `lo_open` (``> lo``), else inclusive; ``hi`` inclusive.
    lo_open : bool, optional
        Make the lower bound strict (default False).
    unit : str, optional
        Unit shown in the message, e.g. ``"s"``.

    Returns
    -------
    float

    Raises
    ------
    ValueError
        ``"dt must be a finite number > 0 [s], got -1"``.

    Examples
    --------
    >>> check_real("dt", 0.02, lo=0.0, lo_open=True, unit="s")
    0.02
    """
    ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool | np.bool_)
    if ok:
        v = float(value)
        ok = math.isfinite(v) and (lo is None or (v > lo if lo_open else v >= lo)) and (hi is None or v <= hi)
    if ok:
        return v
    parts = []
    if lo is not None:
        parts.append(f"{'>' if lo_open else '>='} {lo:g}")
    if hi is not None:
        parts.append(f"<= {hi:g}")
    rule = " and ".join(parts)
    unit_text = f" [{unit}]" if unit else ""
    raise ValueError(f"{name} must be a finite number{' ' + rule if rule else ''}{unit_text}, got {value!r}")


def check_choice(name: str, value: Any, allowed: Sequence[str]) -> str:
    """Check that `value` is one of `allowed`; the message lists them.

    Examples
    --------
    >>> check_choice("method", "zoh", ("series", "zoh"))
    'zoh'
    """
    if value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, allowed))}, got {value!r}")
    return str(value)
