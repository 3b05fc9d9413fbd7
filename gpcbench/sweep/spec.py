"""Sweep files: schema, expansion into variants, validation before anything runs.

A sweep file names a base experiment and the fields to vary::

    name: paper-horizons                 # default: the file name without .yaml
    base: ../paper/incremental.yaml      # a config path (relative to this file) or a mapping
    set:                                 # fixed overrides applied to every variant
      controller.control_horizon: null
    grid:                                # cartesian product, the last field varies fastest
      controller.variant: [absolute, incremental]
      controller.prediction_horizon: [10, 20]
    zip:                                 # varied together (equal lengths), inside the grid
      controller.input_weight: [1.0e-5, 3.0e-5]
      simulation.steady_state_window: [1.0, 0.5]
    seeds: [0, 1]                        # simulation.seed, innermost
    gates:                               # conditions over metrics.json
      - tracking.position_max_mm < 5.0   # shorthand: every variant
      - name: offset-free
        when: {controller.variant: incremental}
        check: tracking.steady_state_position_mm < 0.01

The variant order is grid (in key order, last key fastest) x zip x seeds, and
a variant's index is its position in that order. Every variant is validated
with :func:`gpcbench.config.config_from_dict` before anything runs; the first
invalid one raises :class:`~gpcbench.errors.ConfigError` naming the sweep
file, the variant's overrides and the field.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import itertools
import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from gpcbench.config import ExperimentConfig
from gpcbench.config.load import config_from_dict, format_validation_error, read_yaml_mapping, set_field
from gpcbench.errors import ConfigError
from gpcbench.log.rundir import check_run_name
from gpcbench.sweep.gates import Condition, parse_condition
from gpcbench.sweep.names import SEED_FIELD, format_overrides, format_value, variant_name

#: Most variants one sweep may expand to.
MAX_VARIANTS = 10_000
_FIELD = r"[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*"
_FIELD_RE = re.compile(_FIELD)
_RUN_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


Scalar = str | int | float | bool | None


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", use_attribute_docstrings=True)


def _check_fields(mapping: dict[str, Any]) -> None:
    for key in mapping:
        if not isinstance(key, str) or not _FIELD_RE.fullmatch(key):
            raise ValueError(f"{key!r} is not a dotted config field such as controller.prediction_horizon")


class Gate(_Model):
    """One pass/fail condition over a metric, optionally limited to some variants."""

    check: str
    """``<metric> <op> <number>``: a dotted metrics.json key, one of < <= > >= == !=, a number."""
    when: dict[str, Scalar | list[Scalar]] = {}
    """Only variants whose resolved config has these values (a value or a list of allowed ones)."""
    name: str | None = None
    """Label in the gate report (default: the check and the when clause)."""

    @model_validator(mode="before")
    @classmethod
    def _shorthand(cls, data: Any) -> Any:
        # A bare string is the check of a gate that applies to every variant.
        return {"check": data} if isinstance(data, str) else data

    @field_validator("check")
    @classmethod
    def _parse(cls, value: str) -> str:
        parse_condition(value)
        return value

    @field_validator("when")
    @classmethod
    def _when_fields(cls, value: dict[str, Any]) -> dict[str, Any]:
        _check_fields(value)
        for key, allowed in value.items():
            if isinstance(allowed, list) and not allowed:
                raise ValueError(f"{key}: empty list; give at least one value")
        return value

    @property
    def condition(self) -> Condition:
        """The parsed check."""
        return parse_condition(self.check)

    @property
    def label(self) -> str:
        """Name shown in reports."""
        if self.name:
            return self.name
        if not self.when:
            return self.check
        where = ", ".join(f"{k}={format_value(v)}" for k, v in self.when.items())
        return f"{self.check} when {where}"

    def matches(self, config: dict[str, Any]) -> bool:
        """Return True if a resolved config (``model_dump(mode="json")``) satisfies ``when``."""
        for key, allowed in self.when.items():
            found, value = lookup(config, key)
            if not found:
                return False
            options = allowed if isinstance(allowed, list) else [allowed]
            if not any(_same(value, option) for option in options):
                return False
        return True


def _non_empty(values: list[Any]) -> list[Any]:
    if not values:
        raise ValueError("empty list; give at least one value")
    return values


#: A list of values for one field; the error on an empty one names the field.
Values = Annotated[list[Any], AfterValidator(_non_empty)]


class SweepFile(_Model):
    """The schema of a sweep YAML file."""

    name: Annotated[str, Field(min_length=1, max_length=60, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$")] | None = None
    """Sweep name (default: the file name); names the default output folder runs/sweeps/<name>."""
    description: str = ""
    """Free text: what the sweep checks."""
    base: str | dict[str, Any]
    """Base experiment: a config path relative to the sweep file, or an inline config mapping."""
    set: dict[str, Any] = {}
    """Fixed overrides (dotted field -> value) for every variant; not part of variant names."""
    grid: dict[str, Values] = {}
    """Dotted field -> list of values; every combination is a variant."""
    zip: dict[str, Values] = {}
    """Dotted field -> list of values, all of one length; the i-th values go together."""
    seeds: list[Annotated[int, Field(ge=0)]] | None = None
    """Values of simulation.seed; each variant of grid x zip runs once per seed."""
    gates: list[Gate] = []
    """Pass/fail conditions over the metrics; the sweep exits 1 when one fails."""

    @field_validator("set", "grid", "zip")
    @classmethod
    def _fields(cls, value: dict[str, Any]) -> dict[str, Any]:
        _check_fields(value)
        return value

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, value: list[int] | None) -> list[int] | None:
        if value is not None:
            if not value:
                raise ValueError("empty list; give at least one seed or leave seeds out")
            if len(set(value)) != len(value):
                raise ValueError(f"repeated seeds in {value}")
        return value

    @model_validator(mode="after")
    def _consistent(self) -> SweepFile:
        lengths = {key: len(values) for key, values in self.zip.items()}
        if len(set(lengths.values())) > 1:
            shown = ", ".join(f"{k} has {n}" for k, n in lengths.items())
            raise ValueError(f"zip: every list must have the same length ({shown})")
        owners: list[tuple[str, str]] = [(k, "set") for k in self.set]
        owners += [(k, "grid") for k in self.grid] + [(k, "zip") for k in self.zip]
        if self.seeds is not None:
            owners.append((SEED_FIELD, "seeds"))
        for (a, where_a), (b, where_b) in itertools.combinations(owners, 2):
            if a == b or a.startswith(b + ".") or b.startswith(a + "."):
                raise ValueError(f"{a} ({where_a}) and {b} ({where_b}) set the same field")
        return self


@dataclass(frozen=True)
class Variant:
    """One point of the sweep: its index, directory name, overrides and validated config."""

    index: int
    name: str
    overrides: dict[str, Any]
    config: ExperimentConfig

    @property
    def overrides_text(self) -> str:
        """``field=value`` pairs separated by spaces."""
        return format_overrides(self.overrides)


@dataclass(frozen=True)
class SweepPlan:
    """A validated, expanded sweep."""

    name: str
    source: str
    description: str
    fields: tuple[str, ...]
    variants: tuple[Variant, ...]
    gates: tuple[Gate, ...]
    #: For each gate, the indices of the variants it checks.
    gate_variants: tuple[tuple[int, ...], ...]

    @property
    def varied_fields(self) -> tuple[str, ...]:
        """Swept fields that take more than one value."""
        out = []
        for field in self.fields:
            values = {json.dumps(v.overrides.get(field), sort_keys=True) for v in self.variants}
            if len(values) > 1:
                out.append(field)
        return tuple(out)

    def manifest(self) -> dict[str, Any]:
        """Describe the sweep as the JSON written to ``sweep.json`` (merge reads it back)."""
        body = {
            "sweep": self.name,
            "description": self.description,
            "fields": list(self.fields),
            "varied_fields": list(self.varied_fields),
            "gates": [
                {"label": g.label, "check": g.check, "when": g.when, "variants": list(ix)}
                for g, ix in zip(self.gates, self.gate_variants, strict=True)
            ],
            "variants": [
                {
                    "index": v.index,
                    "name": v.name,
                    "overrides": v.overrides,
                    "config_sha256": v.config.sha256(),
                }
                for v in self.variants
            ],
        }
        canonical = json.dumps(body, sort_keys=True, separators=(",", ":"))
        return {
            "spec_sha256": hashlib.sha256(canonical.encode()).hexdigest(),
            "source": self.source,
            **body,
        }


# --------------------------------------------------------------------------- helpers
def lookup(config: dict[str, Any], key: str) -> tuple[bool, Any]:
    """``(found, value)`` of a dotted field in a nested mapping."""
    node: Any = config
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return False, None
        node = node[part]
    return True, node


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    return a == b


# --------------------------------------------------------------------------- loading
def load_sweep(path: str | Path) -> SweepPlan:
    """Read, expand and validate a sweep file.

    Parameters
    ----------
    path : str or Path
        Sweep YAML file.

    Returns
    -------
    SweepPlan
        Every variant with its validated config, and the gates.

    Raises
    ------
    ConfigError
        One line naming the sweep file (and the variant and field where one is at fault).
    """
    p = Path(path)
    data = read_yaml_mapping(p)
    return sweep_from_dict(data, origin=str(p), base_dir=p.parent, default_name=p.stem)


def sweep_from_dict(
    data: dict[str, Any],
    origin: str = "<sweep>",
    base_dir: str | Path = ".",
    default_name: str = "sweep",
) -> SweepPlan:
    """Validate and expand a raw sweep mapping (see :func:`load_sweep`).

    Parameters
    ----------
    data : dict
        Parsed sweep YAML.
    origin : str
        Name used in error messages.
    base_dir : str or Path
        Folder against which a relative ``base`` path is resolved.
    default_name : str
        Sweep name when the mapping has none.
    """
    config_keys = set(ExperimentConfig.model_fields) - set(SweepFile.model_fields)
    if "base" not in data and config_keys & set(data):
        raise ConfigError(f"{origin}: this is an experiment config (it has {', '.join(sorted(config_keys & set(data)))}"
                          f" and no base:), not a sweep file; run it with `gpcbench run {origin}`")
    try:
        spec = SweepFile.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, origin, SweepFile)) from None
    name = spec.name or _RUN_UNSAFE.sub("-", default_name).replace("..", ".").strip("._-")[:60] or "sweep"

    if isinstance(spec.base, str):
        base_path = Path(spec.base)
        if not base_path.is_absolute():
            base_path = Path(base_dir) / base_path
        try:
            base = read_yaml_mapping(base_path)
        except ConfigError as exc:  # name the sweep file too: its 'base' is what is wrong
            raise ConfigError(f"{origin}: base: {exc}") from None
        config_dir = base_path.parent
    else:
        base, config_dir = spec.base, Path(base_dir)
    base = copy.deepcopy(base)
    for key, value in spec.set.items():
        set_field(base, key, value, f"{origin}: set")

    count = variant_count(spec)
    if count > MAX_VARIANTS:
        raise ConfigError(f"{origin}: the sweep expands to {count} variants; at most {MAX_VARIANTS}")
    # every variant's run is named <sweep>-<index>: refuse a sweep name that makes those invalid now
    try:
        check_run_name(f"{name}-{max(count - 1, 0):03d}")
    except ConfigError:
        raise ConfigError(
            f"{origin}: the sweep name {name!r} does not make valid run names ({name}-000): use 1-75 letters, "
            "digits, '.', '_' or '-', not starting with '.' and without '..' (set 'name:' in the file)"
        ) from None
    combos = _expand(spec)
    variants, dumped = [], []
    # A variant that differs from one already validated only in its seed is that config with the
    # seed replaced (the seed field validated): the seed drives the noise and nothing the numerics
    # checks read, and 10,000 seeded variants validate in the time of their distinct configs.
    validated: dict[str, tuple[ExperimentConfig, dict[str, Any]]] = {}
    for index, overrides in enumerate(combos):
        rest = {k: v for k, v in overrides.items() if k != SEED_FIELD or spec.seeds is None}
        key = json.dumps(rest, sort_keys=True, default=repr)
        if key in validated and key == json.dumps(overrides, sort_keys=True, default=repr):
            cfg, dump = validated[key]  # the same overrides twice (a repeated grid value): the same config
        elif key in validated:
            where_later = functools.partial(_where, origin, index, overrides)
            cfg, dump = _reseeded(*validated[key], overrides[SEED_FIELD], where_later)
        else:
            where = _where(origin, index, overrides)
            raw = copy.deepcopy(base)
            for field_key, value in overrides.items():
                set_field(raw, field_key, value, where)
            cfg = config_from_dict(raw, origin=where, base_dir=config_dir)
            dump = cfg.model_dump(mode="json")
            validated[key] = (cfg, dump)
        variants.append(Variant(index, variant_name(index, overrides), overrides, cfg))
        dumped.append(dump)

    gate_variants = []
    for i, gate in enumerate(spec.gates):
        for key in gate.when:
            if not any(lookup(d, key)[0] for d in dumped):
                raise ConfigError(f"{origin}: gates.{i}.when: {key} is not a config field")
        matched = tuple(v.index for v, d in zip(variants, dumped, strict=True) if gate.matches(d))
        if not matched:
            raise ConfigError(f"{origin}: gates.{i} ({gate.label}): 'when' matches no variant")
        gate_variants.append(matched)

    fields = tuple(spec.grid) + tuple(spec.zip) + ((SEED_FIELD,) if spec.seeds is not None else ())
    return SweepPlan(
        name=name,
        source=origin,
        description=spec.description,
        fields=fields,
        variants=tuple(variants),
        gates=tuple(spec.gates),
        gate_variants=tuple(gate_variants),
    )


def _where(origin: str, index: int, overrides: dict[str, Any]) -> str:
    return f"{origin}: variant {index} ({format_overrides(overrides)})"


def _reseeded(cfg: ExperimentConfig, dump: dict[str, Any], seed: Any,
              where: Callable[[], str]) -> tuple[ExperimentConfig, dict[str, Any]]:
    """``cfg`` (and its JSON dump) with ``simulation.seed`` replaced, the new seed validated."""
    try:
        sim = type(cfg.simulation).model_validate({**cfg.simulation.model_dump(), "seed": seed})
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, f"{where()}: simulation", type(cfg.simulation))) from None
    return (cfg.model_copy(update={"simulation": sim}),
            {**dump, "simulation": {**dump["simulation"], "seed": sim.seed}})


def variant_count(spec: SweepFile) -> int:
    """Count the variants ``spec`` expands to without expanding it (grid x zip x seeds)."""
    n_zip = len(next(iter(spec.zip.values()))) if spec.zip else 1
    n_seeds = len(spec.seeds) if spec.seeds is not None else 1
    return math.prod(len(values) for values in spec.grid.values()) * n_zip * n_seeds


def _expand(spec: SweepFile) -> list[dict[str, Any]]:
    """Override dicts in sweep order: grid (last key fastest) x zip x seeds."""
    grid_keys = list(spec.grid)
    grid = [dict(zip(grid_keys, values, strict=True)) for values in itertools.product(*spec.grid.values())]
    zip_keys = list(spec.zip)
    n_zip = len(next(iter(spec.zip.values()))) if spec.zip else 0
    zipped = [{k: spec.zip[k][i] for k in zip_keys} for i in range(n_zip)] or [{}]
    seeds: list[dict[str, Any]] = [{SEED_FIELD: s} for s in spec.seeds] if spec.seeds is not None else [{}]
    return [{**g, **z, **s} for g in grid for z in zipped for s in seeds]


def parse_shard(text: str) -> tuple[int, int]:
    """Parse ``--shard i/n`` (1 <= i <= n).

    Shard i of n holds the variants whose index satisfies ``index % n == i - 1``
    (round robin), so every shard gets a similar mix of the grid.
    """
    m = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", text)
    if not m:
        raise ConfigError(f"--shard {text!r}: expected i/n, e.g. --shard 1/4")
    i, n = int(m.group(1)), int(m.group(2))
    if n < 1 or not 1 <= i <= n:
        raise ConfigError(f"--shard {text}: expected 1 <= i <= n (shards are numbered 1..n)")
    return i, n


def select_shard(variants: tuple[Variant, ...] | list[Variant], shard: tuple[int, int] | None) -> list[Variant]:
    """Select the variants of shard ``(i, n)``: those with ``index % n == i - 1``; all when None."""
    if shard is None:
        return list(variants)
    i, n = shard
    return [v for v in variants if v.index % n == i - 1]
