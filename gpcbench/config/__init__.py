"""Experiment configuration: pydantic models, YAML loading and overrides, cross-field checks.

:mod:`gpcbench.config.models` holds the models (sections in :mod:`~gpcbench.config.robot`,
:mod:`~gpcbench.config.controller` and :mod:`~gpcbench.config.trajectory`);
:mod:`gpcbench.config.load` reads YAML, applies ``--set`` overrides, formats errors and gives the
JSON Schema; :mod:`gpcbench.config.validate` holds the cross-field checks that need the numerics.
"""

from gpcbench.config.load import (
    apply_overrides,
    config_from_dict,
    default_config,
    format_validation_error,
    json_schema,
    load_config,
    read_yaml_mapping,
    replace,
    set_field,
)
from gpcbench.config.models import *  # noqa: F403
from gpcbench.config.models import __all__ as _model_names
from gpcbench.config.validate import check_experiment

__all__ = [
    *_model_names,
    "apply_overrides", "check_experiment", "config_from_dict", "default_config", "format_validation_error",
    "json_schema", "load_config", "read_yaml_mapping", "replace", "set_field",
]
