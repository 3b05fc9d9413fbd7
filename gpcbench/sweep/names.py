"""Variant directory names: index and short labels of the swept fields (:func:`variant_name`).

The name is for people and paths; sweep.json and summary.csv keep the full field names and values.
"""

from __future__ import annotations

import functools
import hashlib
import json
import re
from typing import Any

__all__ = ["FIELD_SYMBOLS", "MAX_NAME_LENGTH", "SEED_FIELD", "VARIANT_NAME", "field_labels", "format_overrides",
           "format_value", "variant_name"]

#: Longest variant directory name; longer names are cut and end in a hash.
MAX_NAME_LENGTH = 64

_UNSAFE = re.compile(r"[^A-Za-z0-9._=+-]+")
#: A variant directory name as :func:`variant_name` makes it, or an earlier version did (up to 120
#: characters; merge checks names read from files).
VARIANT_NAME = re.compile(r"[0-9][A-Za-z0-9._=+-]{0,119}")
#: Variant-name labels of the fields the paper writes as a symbol (N, Nu, No, lambda_u).
FIELD_SYMBOLS = {
    "controller.prediction_horizon": "N",
    "controller.control_horizon": "Nu",
    "controller.insensitivity_horizon": "No",
    "controller.input_weight": "lambda_u",
}
SEED_FIELD = "simulation.seed"


def format_value(value: Any) -> str:
    """Compact text of an override value (YAML spelling for null and booleans)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float | int):
        return repr(value)
    if isinstance(value, str):
        return value
    return json.dumps(value, separators=(",", ":"), sort_keys=True)


def _short_key(key: str) -> str:
    return "seed" if key == SEED_FIELD else key


def format_overrides(overrides: dict[str, Any]) -> str:
    """``field=value`` pairs separated by spaces (``seed`` for simulation.seed)."""
    return " ".join(f"{_short_key(k)}={format_value(v)}" for k, v in overrides.items()) or "(base)"


def field_labels(fields: list[str]) -> dict[str, str]:
    """Short labels of swept fields for variant names, distinct within the sweep.

    The paper's symbol where it has one (:data:`FIELD_SYMBOLS`), ``seed`` for simulation.seed,
    else the shortest dotted suffix of the field that no other field of the sweep ends with.

    Examples
    --------
    >>> field_labels(["controller.variant", "controller.prediction_horizon", "simulation.seed"])
    {'controller.variant': 'variant', 'controller.prediction_horizon': 'N', 'simulation.seed': 'seed'}
    >>> field_labels(["plant.friction.viscous", "observer.friction.viscous"])["plant.friction.viscous"]
    'plant.friction.viscous'
    >>> field_labels(["plant.friction.viscous", "trajectory.duration"])
    {'plant.friction.viscous': 'viscous', 'trajectory.duration': 'duration'}
    """
    return dict(_labels(tuple(fields)))


@functools.lru_cache(maxsize=64)
def _labels(fields: tuple[str, ...]) -> tuple[tuple[str, str], ...]:
    labels: dict[str, str] = {}
    for f in fields:
        parts = f.split(".")
        label = f
        for k in range(1, len(parts) + 1):
            label = ".".join(parts[-k:])
            if not any(o != f and (o == label or o.endswith("." + label)) for o in fields):
                break
        labels[f] = label
    for f, symbol in {**FIELD_SYMBOLS, SEED_FIELD: "seed"}.items():
        if f in labels and symbol not in (labels[o] for o in fields if o != f):
            labels[f] = symbol
    return tuple(labels.items())


def _name_value(value: Any) -> str:
    text = format_value(value)
    return text[:-2] if isinstance(value, float) and text.endswith(".0") else text


def variant_name(index: int, overrides: dict[str, Any]) -> str:
    """Directory name of a variant: ``003_variant=absolute_N=20_seed=1``.

    The index makes it unique; each swept field appears by its label (:func:`field_labels`) with
    its value (``5000.0`` as ``5000``); sweep.json and summary.csv keep the full field names and
    values. Only letters, digits and ``. _ = + -`` are kept (others become ``-``); names longer
    than :data:`MAX_NAME_LENGTH` are cut and end in 8 hex digits of a hash of the overrides.

    Examples
    --------
    >>> variant_name(3, {"controller.variant": "absolute", "controller.input_weight": 3e-05, "simulation.seed": 1})
    '003_variant=absolute_lambda_u=3e-05_seed=1'
    """
    labels = field_labels(list(overrides))
    parts = [f"{labels[k]}={_name_value(v)}" for k, v in overrides.items()] or ["base"]
    name = _UNSAFE.sub("-", f"{index:03d}_" + "_".join(parts)).replace("..", ".")
    if len(name) > MAX_NAME_LENGTH:
        digest = hashlib.sha256(json.dumps(overrides, sort_keys=True).encode()).hexdigest()[:8]
        name = name[: MAX_NAME_LENGTH - 10].rstrip("._=+-") + "_h" + digest
    return name
