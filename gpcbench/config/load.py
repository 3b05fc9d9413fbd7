"""Loading experiment configs: YAML files, dotted overrides, one-line errors, the JSON Schema.

The models live in :mod:`gpcbench.config`; this module turns files and ``--set`` overrides into
them. Every failure is a :class:`~gpcbench.errors.ConfigError` with one line naming the file,
the field and what was expected. Import the functions from :mod:`gpcbench.config` (they are
re-exported there) or from here.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import ValidationError

from gpcbench.config.models import ExperimentConfig
from gpcbench.errors import ConfigError

_MAX_CONFIG_BYTES = 1_000_000


def _yaml_load(text: str, origin: str) -> Any:
    """``yaml.safe_load`` with a one-line error naming the file and the position."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        if isinstance(exc, yaml.constructor.ConstructorError):
            # e.g. !!python/object tags: safe_load refuses to build them
            raise ConfigError(f"{origin}: unsupported YAML tag{where}: {problem}") from None
        raise ConfigError(f"{origin}: YAML syntax error{where}: {problem}") from None


def _check_no_aliases(text: str, origin: str) -> None:
    """Refuse YAML aliases: they allow exponential 'billion laughs' expansion."""
    try:
        for event in yaml.parse(text, Loader=yaml.SafeLoader):
            if isinstance(event, yaml.AliasEvent):
                raise ConfigError(f"{origin}: YAML aliases (*name) are not allowed in configs")
    except yaml.YAMLError:
        # Syntax errors are reported by the loader with a position.
        return


def read_yaml_mapping(path: str | Path) -> dict[str, Any]:
    """Read a YAML file that must hold a mapping.

    Parameters
    ----------
    path : str or Path
        File to read.

    Returns
    -------
    dict
        The parsed mapping.

    Raises
    ------
    ConfigError
        Missing file, a directory, not UTF-8, too large, YAML syntax error,
        aliases, empty document or not a mapping; the message names the file.
    """
    p = Path(path)
    origin = str(p)
    if not p.exists():
        raise ConfigError(f"{origin}: no such file")
    if p.is_dir():
        raise ConfigError(f"{origin}: is a directory, expected a YAML file")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{origin}: cannot read: {exc.strerror}") from None
    if len(raw) > _MAX_CONFIG_BYTES:
        raise ConfigError(f"{origin}: file is {len(raw)} bytes; configs are limited to 1 MB")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{origin}: not UTF-8 text (byte {exc.start})") from None
    _check_no_aliases(text, origin)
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
        _check_no_aliases(value_text, f"{origin} {key}")
        try:
            value = yaml.safe_load(value_text) if value_text.strip() else None
        except yaml.YAMLError:
            raise ConfigError(f"{origin} {key}: cannot parse value {value_text!r}") from None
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


def format_validation_error(exc: ValidationError, origin: str) -> str:
    """One line naming the file, the field and what was expected."""
    parts = []
    for err in exc.errors(include_url=False):
        loc = ".".join(_loc_part(x) for x in err["loc"] if not _is_union_tag(x))
        msg = err["msg"]
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, ") :]
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        elif err["type"] == "missing":
            msg = "required field missing"
        value = err.get("input")
        quiet = err["type"] in ("missing", "extra_forbidden") or isinstance(value, dict)
        shown = "" if quiet else f" (got {_short(value)})"
        parts.append(f"{loc}: {msg}{shown}" if loc else f"{msg}{shown}")
    text = "; ".join(parts[:3])
    if len(parts) > 3:
        text += f"; and {len(parts) - 3} more"
    # user-typed keys and values may hold control characters: the error stays one line
    text = "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text)
    return f"{origin}: {text}"


def _loc_part(x: Any) -> str:
    text = str(x)
    # keys typed by a user can hold anything; keep the message on one readable line
    return text if text.isidentifier() or text.isdigit() else repr(text)


def _is_union_tag(x: Any) -> bool:
    return isinstance(x, str) and x in {"gpc", "psd", "s-curve", "line", "point", "circle", "file", "planned"}


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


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
    data = _resolve_paths(data, base_dir)
    try:
        cfg = ExperimentConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, origin)) from None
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
    """Cross-field rules that need the robot or trajectory numerics."""
    from gpcbench.build import check_experiment  # local: keeps config import light

    try:
        problem = check_experiment(cfg)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        problem = f"the robot model cannot be evaluated with these parameters ({type(exc).__name__}: {exc})"
    if problem:
        raise ConfigError(f"{origin}: {problem}")


def load_config(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> ExperimentConfig:
    """Load, override and validate an experiment config.

    Parameters
    ----------
    path : str or Path
        YAML file.
    overrides : list of str, optional
        Dotted ``key=value`` overrides (``--set``), applied before validation.

    Returns
    -------
    ExperimentConfig
        The frozen, validated config.

    Raises
    ------
    ConfigError
        One line naming the file and the field.
    """
    data = read_yaml_mapping(path)
    # A path written in the file is relative to the file; one given with --set, to the shell's cwd.
    data = _resolve_paths(data, Path(path).parent)
    data = apply_overrides(data, list(overrides), origin=f"{path}: --set")
    return config_from_dict(data, origin=str(path), base_dir=Path.cwd())


def default_config(overrides: list[str] | tuple[str, ...] = ()) -> ExperimentConfig:
    """The built-in default experiment: the paper's incremental GPC on the S trajectory."""
    from importlib import resources

    text = resources.files("gpcbench").joinpath("data/paper-incremental.yaml").read_text("utf-8")
    data = yaml.safe_load(text)
    data = apply_overrides(data, list(overrides), origin="--set")
    return config_from_dict(data, origin="<built-in default>")


def json_schema() -> dict[str, Any]:
    """JSON Schema of :class:`ExperimentConfig` (for editors)."""
    schema = ExperimentConfig.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "gpcbench experiment"
    return schema
