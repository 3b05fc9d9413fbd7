"""JSON encoding of run.mcap messages: compact, strict, non-finite floats as ``null``.

``NaN`` and ``±Infinity`` are not JSON, and JavaScript readers such as Foxglove reject them,
so every non-finite float is written as ``null`` (:func:`gpcbench.log.read_run` maps it back
to NaN). Every message has one byte form, written by orjson (a C encoder: shortest
round-trip floats, ``null`` for a non-finite one): :func:`encode_message` for a message given
as a dict, and :class:`MessageTemplates` for the per-sample messages, whose numbers are
encoded in one orjson call and spliced into templates made from the same dict builders.

Examples
--------
>>> encode_message({"t": 0.5, "x": float("nan"), "q": [1.0, float("inf")]})
b'{"t":0.5,"x":null,"q":[1.0,null]}'
>>> shape = lambda t, x: {"t": t, "pose": {"x": x, "frame": "world"}}
>>> templates = MessageTemplates([(shape, 2), (shape, 2)])
>>> templates.format([0.5, 1e-05, 1.0, float("nan")])
[b'{"t":0.5,"pose":{"x":0.00001,"frame":"world"}}', b'{"t":1.0,"pose":{"x":null,"frame":"world"}}']
"""

from __future__ import annotations

import operator
import re
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import orjson

__all__ = ["MessageTemplates", "encode_message"]



def _to_builtin(obj: Any) -> Any:
    # orjson's own numpy support writes a float32 with float32's shortest digits, which read
    # back as a different float64; tolist()/item() give the float64 value, as stdlib json did.
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"Type is not JSON serializable: {type(obj).__name__}")

#: Between two messages in a joined template: a newline never occurs in compact JSON.
_SEPARATOR = b"\n"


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

    Raises
    ------
    TypeError
        A value JSON cannot hold (a set, an object, an integer beyond 64 bits).
    """
    try:
        return orjson.dumps(message, default=_to_builtin)
    except orjson.JSONEncodeError as exc:
        raise TypeError(str(exc)) from None


class MessageTemplates:
    """Several messages of fixed shape encoded at once: their numbers in one orjson call.

    Each message is given by a shape function ``shape(*numbers) -> dict`` and its count of
    numbers. The shape is encoded once by :func:`encode_message` with placeholders where its
    numbers go, so the template is made by the builder itself and cannot drift from it;
    :meth:`format` then writes all the numbers of all the messages in one orjson call and
    splices them in, which gives the bytes of ``encode_message(shape(*numbers))`` for each
    message (tests/test_fast_path.py checks it).

    Parameters
    ----------
    shapes : sequence of (callable, int)
        Per message, its shape function and how many numbers it takes.
    """

    def __init__(self, shapes: Sequence[tuple[Callable[..., Any], int]]) -> None:
        texts, order, offset = [], [], 0
        for shape, n in shapes:
            text = encode_message(shape(*(f"@{i}@" for i in range(n))))
            used = [int(i) for i in re.findall(rb'"@(\d+)@"', text)]
            if sorted(set(used)) != list(range(n)):
                raise AssertionError(f"{getattr(shape, '__name__', shape)}: placeholders "
                                     f"{sorted(set(used))}, expected 0..{n - 1}")
            texts.append(text)
            order += [offset + i for i in used]
            offset += n
        self.count = offset
        """Numbers :meth:`format` takes."""
        self.messages = len(texts)
        """Messages :meth:`format` returns."""
        # The fixed text between the numbers, with a slot after each piece for the next number:
        # format() fills the slots in one slice assignment and joins (both in C).
        pieces = re.split(rb'"@\d+@"', _SEPARATOR.join(texts))
        self._buffer: list[bytes] = [b""] * (2 * len(pieces) - 1)
        self._buffer[::2] = pieces
        # The number of each slot in order of appearance (a number may appear twice).
        pick = operator.itemgetter(*order) if order else (lambda _: ())
        self._pick: Callable[[list[bytes]], tuple] = (
            (lambda numbers: (pick(numbers),)) if len(order) == 1 else pick)

    def format(self, numbers: Sequence[Any]) -> list[bytes]:
        """Return the encoded messages with `numbers` (floats, ints, bools, None) in their fields.

        Parameters
        ----------
        numbers : sequence
            :attr:`count` scalars, the first message's numbers first.

        Returns
        -------
        list of bytes
            One encoded message per shape.

        Raises
        ------
        ValueError
            `numbers` is not :attr:`count` scalars.
        """
        body = orjson.dumps(numbers, default=_to_builtin)[1:-1]
        parts = body.split(b",") if body else []
        if len(parts) != self.count or b"[" in body or b"{" in body or b'"' in body:
            raise ValueError(f"expected {self.count} numbers (no lists or strings), got {body[:80]!r}")
        buffer = self._buffer
        buffer[1::2] = self._pick(parts)
        return b"".join(buffer).split(_SEPARATOR)
