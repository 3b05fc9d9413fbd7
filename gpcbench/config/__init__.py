"""Experiment configuration: pydantic models, YAML loading and overrides, JSON Schema.

:mod:`gpcbench.config.models` holds the models only; :mod:`gpcbench.config.load` reads YAML,
applies ``--set`` overrides and formats errors.
"""

from gpcbench.config.load import (
    apply_overrides,
    config_from_dict,
    default_config,
    format_validation_error,
    json_schema,
    load_config,
    read_yaml_mapping,
    set_field,
)
from gpcbench.config.models import *  # noqa: F403
from gpcbench.config.models import ExperimentConfig

__all__ = [
    "ExperimentConfig", "apply_overrides", "config_from_dict", "default_config", "format_validation_error",
    "json_schema", "load_config", "read_yaml_mapping", "set_field",
]
