"""JSON encoding of run.mcap messages: compact, strict, non-finite floats as ``null``.

``NaN`` and ``±Infinity`` are not JSON, and JavaScript readers such as Foxglove reject them,
so every non-finite float is written as ``null`` (:func:`gpcbench.log.read_run` maps it back
to NaN). The writer (:mod:`gpcbench.log.writer`) and the message templates of
:mod:`gpcbench.log.scene` both encode through this module, so a message has one byte form.

Examples
--------
>>> encode_message({"t": 0.5, "x": float("nan"), "q": [1.0, float("inf")]})
b'{"t":0.5,"x":null,"q":[1.0,null]}'
>>> json_number(0.25), json_number(float("-inf")), json_number(3)
('0.25', 'null', '3')
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

__all__ = ["encode_message", "json_number"]


def _to_builtin(obj: Any) -> Any:
    # Only called for what json cannot encode itself (np.float64 is a float and never gets here).
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"Object of type {type(obj).__name__} is not JSON serializable")


def _finite(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _finite(obj.tolist())
    if isinstance(obj, np.generic):
        return _finite(obj.item())
    return obj


_ENCODER = json.JSONEncoder(allow_nan=False, separators=(",", ":"), default=_to_builtin)


def encode_message(message: Any) -> bytes:
    """Return the compact JSON bytes of a message; NaN and ±inf become ``null``.

    Parameters
    ----------
    message : dict
        Python and numpy scalars, lists, tuples, ndarrays and nested dicts.

    Returns
    -------
    bytes
        UTF-8 JSON that strict parsers (JavaScript ``JSON.parse``) accept.

    Notes
    -----
    The common all-finite message is encoded in one pass by the C encoder
    (``allow_nan=False``); only a message holding a non-finite float is walked in Python, to
    replace those values, and encoded again.
    """
    try:
        return _ENCODER.encode(message).encode()
    except ValueError:
        return _ENCODER.encode(_finite(message)).encode()


def json_number(value: float) -> str:
    """Return what :func:`encode_message` writes for one number (``null`` if not finite).

    Parameters
    ----------
    value : float or int
        The number.

    Returns
    -------
    str
        ``repr`` of the number (as the JSON encoder writes it), or ``null``.
    """
    return repr(value) if math.isfinite(value) else "null"
