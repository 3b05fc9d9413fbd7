"""One-line messages for config validation errors: field, what was expected, what to do.

pydantic's errors name union members by their validators (``function-after[...]``), repeat
a value's error once per member of a union and speak of "Input should be"; this module turns
them into the user's terms: the dotted field, the expected value, a "did you mean" for a
misspelt key (:mod:`difflib` over the keys allowed at that level), and, where the keys belong
to another ``type`` of the same section, the advice to replace the whole section.
"""

from __future__ import annotations

import difflib
import math
import re
import types
import typing
from typing import Any

from pydantic import BaseModel, ValidationError

__all__ = ["format_validation_error"]

#: How pydantic names the members of a union in an error's location (``float``,
#: ``list[function-after[...]]``, ``tuple[float, float, float]``): not a field, never shown.
_UNION_MEMBER = re.compile(r"(?:bool|int|float|str|none|list|tuple|dict|function-\w+|[a-z-]+)\[.*|"
                           r"bool|int|float|str|none|list|tuple|dict|.*\b0x[0-9a-f]+.*", re.DOTALL)

#: Error types saying "not of this type": in a union, the members the value was not meant for.
_TYPE_ERRORS = {"list_type", "tuple_type", "float_type", "int_type", "dict_type", "string_type",
                "bool_type", "none_required", "float_parsing", "int_parsing", "model_attributes_type",
                "model_type", "is_instance_of"}

_EXPECTED = {
    "finite_number": "must be a finite number",
    "int_type": "expected an integer", "int_parsing": "expected an integer",
    "int_from_float": "expected an integer", "float_type": "expected a number",
    "float_parsing": "expected a number", "bool_type": "expected true or false",
    "bool_parsing": "expected true or false", "string_type": "expected a string",
    "list_type": "expected a list", "tuple_type": "expected a list",
    "dict_type": "expected a mapping", "model_type": "expected a mapping",
    "model_attributes_type": "expected a mapping", "missing": "required field missing",
}
_BOUNDS = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}


def format_validation_error(exc: ValidationError, origin: str, model: type[BaseModel] | None = None) -> str:
    """Return one line naming the file, the field and what was expected.

    Parameters
    ----------
    exc : pydantic.ValidationError
        The error of ``model.model_validate(data)``.
    origin : str
        File name (or other origin) the line starts with.
    model : type of pydantic.BaseModel, optional
        The validated model; with it, a misspelt key gets a "did you mean" suggestion and keys of
        another ``type`` of a section are named as such.

    Returns
    -------
    str
        ``"<origin>: <field>: <problem>[; ...]"``, at most three problems, control characters escaped.

    Examples
    --------
    >>> from gpcbench.config.models import ExperimentConfig
    >>> data = {"controller": {"type": "gpc", "prediction_horizn": 20}}
    >>> try:
    ...     ExperimentConfig.model_validate(data)
    ... except ValidationError as exc:
    ...     print(format_validation_error(exc, "x.yaml", ExperimentConfig))
    x.yaml: controller.prediction_horizn: unknown key; did you mean 'prediction_horizon'?
    """
    entries: list[tuple[str, str, str]] = []  # (location, type, message)
    switched: dict[str, tuple[str, str, list[str]]] = {}  # section -> (new type, old type, keys)
    for err in exc.errors(include_url=False):
        raw = err["loc"]
        loc = ".".join(_loc_part(x) for x in raw if not _is_union_tag(x))
        kind = err["type"]
        if kind == "extra_forbidden" and model is not None:
            section, allowed, other = _allowed_keys(model, raw[:-1])
            key = str(raw[-1])
            if other is not None and key in other[1]:
                switched.setdefault(section, (other[0], other[2], []))[2].append(key)
                continue
            msg = "unknown key" + _suggestion(key, allowed)
        else:
            msg = _message(err)
        value = err.get("input")
        quiet = kind in ("missing", "extra_forbidden") or isinstance(value, dict)
        shown = "" if quiet else f" (got {_short(value)})"
        entries.append((loc, kind, f"{loc}: {msg}{shown}" if loc else f"{msg}{shown}"))
    parts = [_switched(section, *info) for section, info in switched.items()] + _drop_union_noise(entries)
    text = "; ".join(parts[:3])
    if len(parts) > 3:
        text += f"; and {len(parts) - 3} more"
    # user-typed keys and values may hold control characters: the error stays one line
    text = "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text)
    return f"{origin}: {text}"


def _message(err: Any) -> str:
    """Say what was expected, in the user's terms (no pydantic wording)."""
    kind, msg, ctx = err["type"], err["msg"], err.get("ctx") or {}
    value = err.get("input")
    if kind == "finite_number" or (kind in _BOUNDS and isinstance(value, float) and not math.isfinite(value)):
        return "must be a finite number"
    if kind in _BOUNDS:
        bound = next(iter(ctx.values())) if ctx else "?"
        return f"must be {_BOUNDS[kind]} {bound:g}" if isinstance(bound, float) else f"must be {_BOUNDS[kind]} {bound}"
    if kind in _EXPECTED:
        return _EXPECTED[kind]
    if kind == "literal_error":
        return f"expected {ctx.get('expected', '')}".rstrip()
    if kind == "union_tag_invalid":
        return f"unknown type {ctx.get('tag')!r}; expected {_or(ctx.get('expected_tags', ''))}"
    if kind == "union_tag_not_found":
        return "needs a type (the section's `type:` key)"
    if kind == "string_pattern_mismatch":
        return f"must match {ctx.get('pattern')}"
    if msg.startswith("Value error, "):
        return msg[len("Value error, "):]
    return re.sub(r"^Input should be ", "expected ", msg)


def _or(tags: str) -> str:
    items = [t.strip() for t in tags.split(",") if t.strip()]
    return " or ".join(items) if len(items) <= 2 else ", ".join(items[:-1]) + " or " + items[-1]


def _drop_union_noise(entries: list[tuple[str, str, str]]) -> list[str]:
    """Keep, per field, the errors of the union member the value was meant for."""
    out: list[str] = []
    for loc, kind, text in entries:
        same = [k for other_loc, k, _ in entries if other_loc == loc]
        if kind in _TYPE_ERRORS and loc and any(k not in _TYPE_ERRORS for k in same):
            continue  # e.g. "expected a list" next to "must be >= 0" for `float | list[float]`
        if text not in out:
            out.append(text)
    return out


def _switched(section: str, new: str, old: str, keys: list[str]) -> str:
    """Keys of the section's previous type: say to replace the section, not that each key is unknown."""
    shown = ", ".join(keys[:3]) + (f" and {len(keys) - 3} more" if len(keys) > 3 else "")
    if len(keys) == 1:
        return f"{section}.{keys[0]}: unknown key for type {new} (it is a {old} setting)"
    return (f"{section}: type {new} does not take the {old} settings {shown}; to change the type, replace "
            f"the whole {section} mapping, e.g. --set '{section}={{type: {new}}}'")


def _suggestion(key: str, allowed: list[str]) -> str:
    close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _allowed_keys(model: type[BaseModel], path: tuple[Any, ...]
                  ) -> tuple[str, list[str], tuple[str, set[str], str] | None]:
    """Walk ``path`` (an error location) from ``model``: the section, its keys, and another type's keys.

    The third item, for a section that is a union on ``type`` (``controller``), is (the section's
    ``type``, the keys only the other members have, the other members' tags).
    """
    current: type[BaseModel] | None = model
    members: list[type[BaseModel]] = []
    names: list[str] = []
    for part in path:
        if current is not None and isinstance(part, str) and part in current.model_fields:
            names.append(part)
            members = _models_in(current.model_fields[part].annotation)
            current = members[0] if len(members) == 1 else None
        elif current is None and members and isinstance(part, str):
            tagged = [m for m in members if _tag(m) == part or part in _tags(m)]
            current = tagged[0] if tagged else None
    if current is None:
        return ".".join(names), [], None
    other = None
    others = [m for m in members if m is not current and _tag(m)]
    if len(members) > 1 and others:
        keys = set().union(*(set(m.model_fields) for m in others)) - set(current.model_fields)
        other = (str(_tag(current)), keys, " or ".join(str(_tag(m)) for m in others))
    return ".".join(names), list(current.model_fields), other


def _tags(model: type[BaseModel]) -> tuple[Any, ...]:
    """Every value the ``type`` of a union member accepts (``triple_integrator`` and ``kalman``)."""
    field = model.model_fields.get("type")
    return typing.get_args(field.annotation) if field is not None else ()


def _tag(model: type[BaseModel]) -> Any:
    field = model.model_fields.get("type")
    return field.default if field is not None else None


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    """Return the models an annotation may hold (through Annotated, unions, Optional)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _models_in(typing.get_args(annotation)[0])
    if origin is typing.Union or origin is types.UnionType:
        return [m for arg in typing.get_args(annotation) for m in _models_in(arg)]
    return []


def _loc_part(x: Any) -> str:
    text = str(x)
    # keys typed by a user can hold anything; keep the message on one readable line
    return text if text.isidentifier() or text.isdigit() else repr(text)


def _is_union_tag(x: Any) -> bool:
    """Tell whether a location part is a union member's label rather than a field or an index."""
    if not isinstance(x, str):
        return False
    return x in {"gpc", "psd", "s-curve", "line", "point", "circle", "file", "planned",
                 "triple_integrator", "kalman", "model", "true_state"} or bool(
        _UNION_MEMBER.fullmatch(x))


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."
