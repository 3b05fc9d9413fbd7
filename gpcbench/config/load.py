"""Loading experiment configs: YAML files, dotted overrides, one-line errors, the JSON Schema.

The models live in :mod:`gpcbench.config.models`; this module turns files, plain dicts and
``--set`` overrides into them, and :func:`replace` derives a new validated config from one.
Every failure is a :class:`~gpcbench.errors.ConfigError` with one line naming the file, the
field and what was expected. Import the functions from :mod:`gpcbench.config` (they are
re-exported there) or from here.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import ValidationError

from gpcbench._files import MAX_YAML_BYTES, read_text_bounded
from gpcbench.config.messages import format_validation_error
from gpcbench.config.models import ExperimentConfig
from gpcbench.config.validate import check_experiment
from gpcbench.errors import ConfigError

__all__ = [
    "apply_overrides", "config_from_dict", "default_config", "format_validation_error", "json_schema",
    "load_config", "parse_yaml", "read_yaml_mapping", "replace", "set_field",
]

#: Deepest nesting of mappings and sequences accepted in a YAML file (a config needs 4).
MAX_YAML_DEPTH = 32
#: Most values (scalars, mappings, sequences) accepted in a YAML file: a config has about a hundred,
#: a sweep of the most variants (10 000, zipped over a few fields) some tens of thousands. The
#: pure-Python loader takes about 2 s of CPU for this many; a 1 MB file of 400 000 values took 15 s.
MAX_YAML_NODES = 50_000


class _DuplicateKey(yaml.YAMLError):
    """A key given twice in one mapping."""

    def __init__(self, key: Any, first: int, again: int) -> None:
        super().__init__(f"key {key!r} appears twice (line {first} and line {again}); give it once")


class _Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key given twice in one mapping (the last would silently win)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            line = key_node.start_mark.line + 1
            try:
                if key in seen:
                    raise _DuplicateKey(key, seen[key], line)
                seen[key] = line
            except TypeError:  # an unhashable key: the base class reports it
                continue
        return super().construct_mapping(node, deep=deep)


def _yaml_load(text: str, origin: str) -> Any:
    """Parse YAML with :class:`_Loader`; every failure is one line naming ``origin`` and the position."""
    _check_structure(text, origin)
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - _Loader is a SafeLoader
    except _DuplicateKey as exc:
        raise ConfigError(f"{origin}: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        if isinstance(exc, yaml.constructor.ConstructorError):
            # e.g. !!python/object tags: safe_load refuses to build them
            raise ConfigError(f"{origin}: unsupported YAML tag{where}: {problem}") from None
        raise ConfigError(f"{origin}: YAML syntax error{where}: {problem}") from None
    except (ValueError, OverflowError, TypeError) as exc:  # e.g. a timestamp out of range
        raise ConfigError(f"{origin}: YAML value out of range or malformed: {exc}") from None


def _check_structure(text: str, origin: str) -> None:
    """Refuse aliases, deep nesting and too many values before the document is built.

    Aliases ('billion laughs' expansion), nesting deeper than :data:`MAX_YAML_DEPTH` and more than
    :data:`MAX_YAML_NODES` values are refused. The event parser is iterative, so this walk cannot
    overflow the stack; the (recursive) composer then only sees documents of bounded depth and size.
    """
    depth = nodes = 0
    try:
        for event in yaml.parse(text, Loader=yaml.SafeLoader):
            if isinstance(event, yaml.NodeEvent):
                nodes += 1
                if nodes > MAX_YAML_NODES:
                    raise ConfigError(f"{origin}: YAML holds more than {MAX_YAML_NODES} values; a config needs a "
                                      "few hundred")
            if isinstance(event, yaml.AliasEvent):
                raise ConfigError(f"{origin}: YAML aliases (*name) are not allowed in configs")
            if isinstance(event, yaml.MappingStartEvent | yaml.SequenceStartEvent):
                depth += 1
                if depth > MAX_YAML_DEPTH:
                    line = event.start_mark.line + 1 if event.start_mark else "?"
                    raise ConfigError(f"{origin}: YAML nested deeper than {MAX_YAML_DEPTH} levels (line {line})")
            elif isinstance(event, yaml.MappingEndEvent | yaml.SequenceEndEvent):
                depth -= 1
    except yaml.YAMLError:
        # Syntax errors are reported by the loader with a position.
        return


def parse_yaml(text: str, origin: str) -> Any:
    r"""Parse YAML text the way every gpcbench input is parsed.

    Safe types only, no aliases, at most :data:`MAX_YAML_DEPTH` levels, no key twice in one
    mapping; errors are one :class:`~gpcbench.errors.ConfigError` line naming ``origin``.

    Examples
    --------
    >>> parse_yaml("a: 1\nb: [2, 3]", "x.yaml")
    {'a': 1, 'b': [2, 3]}
    >>> parse_yaml("a: 1\na: 2", "x.yaml")
    Traceback (most recent call last):
    ...
    gpcbench.errors.ConfigError: x.yaml: key 'a' appears twice (line 1 and line 2); give it once
    """
    return _yaml_load(text, origin)


def read_yaml_mapping(path: str | Path) -> dict[str, Any]:
    """Read a YAML file that must hold a mapping.

    Parameters
    ----------
    path : str or Path
        File to read: a regular file of at most 1 MB (:mod:`gpcbench._files`).

    Returns
    -------
    dict
        The parsed mapping.

    Raises
    ------
    ConfigError
        Missing file, not a regular file (directory, FIFO, device), not UTF-8, too large, YAML
        syntax error, aliases, too deep, a duplicate key, empty document or not a mapping; the
        message names the file.
    """
    origin = str(path)
    text = read_text_bounded(path, MAX_YAML_BYTES, "YAML", ConfigError)
    data = _yaml_load(text, origin)
    if data is None:
        raise ConfigError(f"{origin}: file is empty, expected a YAML mapping")
    if not isinstance(data, dict):
        raise ConfigError(f"{origin}: expected a YAML mapping at the top level, got {type(data).__name__}")
    return data


def apply_overrides(
    data: dict[str, Any], overrides: list[str] | tuple[str, ...], origin: str = "--set"
) -> dict[str, Any]:
    """Apply dotted ``key=value`` overrides to a raw config mapping.

    Values are parsed with ``yaml.safe_load`` (so ``20`` is an int, ``[1, 2]``
    a list, ``null`` None). The result must still be validated.

    Parameters
    ----------
    data : dict
        Raw mapping (not modified).
    overrides : list of str
        ``"controller.prediction_horizon=20"`` style assignments.
    origin : str
        Used in error messages.

    Returns
    -------
    dict
        A new mapping with the overrides applied.
    """
    out = copy.deepcopy(data)
    for item in overrides:
        key, sep, value_text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"{origin} {item!r}: expected KEY=VALUE, e.g. controller.prediction_horizon=20")
        parts = key.split(".")
        if any(not part for part in parts):
            raise ConfigError(f"{origin} {item!r}: malformed key {key!r}")
        value = _yaml_load(value_text, f"{origin} {key}") if value_text.strip() else None
        set_field(out, key, value, origin)
    return out


def set_field(data: dict[str, Any], key: str, value: Any, origin: str) -> None:
    """Set a dotted field in a raw config mapping, creating sections as needed.

    Raises
    ------
    ConfigError
        A part of the path exists and is not a section.
    """
    parts = key.split(".")
    node = data
    for depth, part in enumerate(parts[:-1]):
        nxt = node.get(part)
        if nxt is None:
            nxt = {}
            node[part] = nxt
        if not isinstance(nxt, dict):
            raise ConfigError(f"{origin}: {'.'.join(parts[: depth + 1])} is not a section (setting {key})")
        node = nxt
    node[parts[-1]] = copy.deepcopy(value)


def config_from_dict(
    data: dict[str, Any], origin: str = "<config>", base_dir: str | Path | None = None
) -> ExperimentConfig:
    """Validate a raw mapping into an :class:`ExperimentConfig`.

    Parameters
    ----------
    data : dict
        Raw mapping as read from YAML.
    origin : str
        File name (or other origin) used in error messages.
    base_dir : str or Path, optional
        Folder against which a relative ``trajectory.path`` is resolved.

    Raises
    ------
    ConfigError
        With one line naming the origin and the offending field.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{origin}: expected a mapping, got {type(data).__name__}")
    if "base" in data and "base" not in ExperimentConfig.model_fields:
        raise ConfigError(f"{origin}: this is a sweep file (it has base:), not an experiment config; "
                          f"run it with `gpcbench sweep {origin}` (--dry-run lists its variants)")
    data = _resolve_paths(data, base_dir)
    try:
        cfg = ExperimentConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, origin, ExperimentConfig)) from None
    _check_against_numerics(cfg, origin)
    return cfg


def _resolve_paths(data: dict[str, Any], base_dir: str | Path | None) -> dict[str, Any]:
    traj = data.get("trajectory")
    if base_dir is None or not isinstance(traj, dict) or traj.get("type") != "file":
        return data
    path = traj.get("path")
    if isinstance(path, str) and path and not Path(path).is_absolute():
        data = copy.deepcopy(data)
        data["trajectory"]["path"] = str((Path(base_dir) / path).resolve())
    return data


def _check_against_numerics(cfg: ExperimentConfig, origin: str) -> None:
    """Cross-field rules that need the robot or trajectory numerics (:mod:`gpcbench.config.validate`)."""
    try:
        with np.errstate(all="ignore"):  # a non-finite reference is reported as such, not warned about
            problem = check_experiment(cfg)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        problem = f"the robot model cannot be evaluated with these parameters ({type(exc).__name__}: {exc})"
    if problem:
        raise ConfigError(f"{origin}: {problem}")


def load_config(
    path_or_dict: str | Path | Mapping[str, Any], overrides: Sequence[str] | None = None
) -> ExperimentConfig:
    """Load, override and validate an experiment config.

    Parameters
    ----------
    path_or_dict : str, Path or dict
        A YAML file, or a plain mapping with the same structure (e.g. ``{"controller":
        {"type": "gpc", "prediction_horizon": 20}}``; missing sections and fields take their
        defaults). A relative
        ``trajectory.path`` is resolved against the file's folder (a mapping's: the working
        directory).
    overrides : list of str, optional
        Dotted ``key=value`` overrides, as ``--set`` takes them (the value is YAML), applied
        before validation.

    Returns
    -------
    ExperimentConfig
        The frozen, validated config.

    Raises
    ------
    ConfigError
        One line naming the file, the field and what was expected.

    Examples
    --------
    >>> cfg = load_config("configs/paper/incremental.yaml", ["controller.prediction_horizon=20"])
    >>> cfg.controller.prediction_horizon
    20
    >>> load_config({"trajectory": {"type": "point", "duration": 1.0}}).total_time
    3.0
    >>> load_config({"controller": {"type": "gpc", "prediction_horizon": 0}})  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    gpcbench.errors.ConfigError: <dict>: controller.prediction_horizon: must be >= 1 (got 0)
    """
    overrides = list(overrides or [])
    if isinstance(path_or_dict, Mapping):
        data = apply_overrides(dict(path_or_dict), overrides, origin="<dict>: --set")
        return config_from_dict(data, origin="<dict>", base_dir=Path.cwd())
    path = path_or_dict
    data = read_yaml_mapping(path)
    # A path written in the file is relative to the file; one given with --set, to the shell's cwd.
    data = _resolve_paths(data, Path(path).parent)
    data = apply_overrides(data, overrides, origin=f"{path}: --set")
    return config_from_dict(data, origin=str(path), base_dir=Path.cwd())


def replace(cfg: ExperimentConfig, **dotted_overrides: Any) -> ExperimentConfig:
    """Derive a new config with some fields changed, validated at once.

    Unlike ``cfg.model_copy(update=...)``, which skips validation, every rule is checked again
    (fields, cross-field rules, the numerics of :mod:`gpcbench.config.validate`), so a bad value
    fails here and not later in a run.

    Parameters
    ----------
    cfg : ExperimentConfig
        The config to start from (not modified: configs are frozen).
    **dotted_overrides
        Field paths and their new values (Python objects, not YAML text). Dotted paths need the
        ``**{...}`` form: ``replace(cfg, **{"controller.prediction_horizon": 20})``; a whole
        section may be given as a dict (``trajectory={"type": "line"}``), which replaces it.

    Returns
    -------
    ExperimentConfig
        The new, validated config.

    Raises
    ------
    ConfigError
        One line naming the field and what was expected.

    Examples
    --------
    >>> cfg = default_config()
    >>> cfg20 = replace(cfg, **{"controller.prediction_horizon": 20, "name": "n20"})
    >>> cfg20.controller.prediction_horizon, cfg.controller.prediction_horizon
    (20, 10)
    >>> replace(cfg, **{"controller.control_horizon": 12})
    Traceback (most recent call last):
    ...
    gpcbench.errors.ConfigError: replace: controller: control_horizon (12) must not exceed prediction_horizon (10)
    """
    data = cfg.model_dump(mode="json")
    for key, value in dotted_overrides.items():
        parts = key.split(".")
        if any(not part for part in parts):
            raise ConfigError(f"replace: malformed key {key!r}")
        set_field(data, key, value, origin="replace")
    return config_from_dict(data, origin="replace")


def default_config(overrides: Sequence[str] | None = None) -> ExperimentConfig:
    """Load the built-in default experiment: the paper's incremental GPC on the S trajectory.

    Parameters
    ----------
    overrides : list of str, optional
        Dotted ``key=value`` overrides (``--set``).

    Returns
    -------
    ExperimentConfig
        The frozen, validated config.

    Examples
    --------
    >>> default_config(["controller.variant=absolute"]).controller.variant
    'absolute'
    """
    text = resources.files("gpcbench").joinpath("data/paper-incremental.yaml").read_text("utf-8")
    data = _yaml_load(text, "<built-in default>")
    data = apply_overrides(data, list(overrides or []), origin="--set")
    return config_from_dict(data, origin="<built-in default>")


def json_schema() -> dict[str, Any]:
    """Return the JSON Schema of :class:`ExperimentConfig` (for editors).

    Returns
    -------
    dict
        A draft 2020-12 JSON Schema.

    Examples
    --------
    >>> json_schema()["title"]
    'gpcbench experiment'
    """
    schema = _standard_bounds(ExperimentConfig.model_json_schema())
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "gpcbench experiment"
    return schema


#: pydantic's names of numeric bounds and their JSON Schema keywords. pydantic (2.14) writes a
#: bound that follows a ``BeforeValidator`` in ``Annotated[...]`` (every float field here) under its
#: own name, which no JSON Schema validator knows; :func:`json_schema` renames them.
_BOUND_KEYWORDS = {"ge": "minimum", "le": "maximum", "gt": "exclusiveMinimum", "lt": "exclusiveMaximum"}
#: Keywords whose value maps names to subschemas (the names are data, never renamed).
_SCHEMA_MAPS = ("properties", "$defs", "patternProperties", "dependentSchemas")
#: Keywords whose value is data, not a subschema.
_DATA_KEYWORDS = ("default", "const", "enum", "examples", "discriminator", "required")


def _standard_bounds(node: Any) -> Any:
    """Return ``node`` (a JSON Schema) with pydantic's ``ge``/``le``/``gt``/``lt`` as JSON Schema keywords."""
    if isinstance(node, list):
        return [_standard_bounds(item) for item in node]
    if not isinstance(node, dict):
        return node
    out: dict[str, Any] = {}
    for key, value in node.items():
        if key in _SCHEMA_MAPS and isinstance(value, dict):
            out[key] = {name: _standard_bounds(sub) for name, sub in value.items()}
        elif key in _DATA_KEYWORDS:
            out[key] = value
        elif key in _BOUND_KEYWORDS and isinstance(value, int | float):
            out[_BOUND_KEYWORDS[key]] = value
        else:
            out[key] = _standard_bounds(value)
    return out
