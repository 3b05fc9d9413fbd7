"""gpcbench: experiment runner for predictive control of redundantly actuated parallel robots.

Public API (see DESIGN.md)::

    import gpcbench
    cfg = gpcbench.load_config("configs/paper/incremental.yaml")
    res = gpcbench.run_experiment(cfg, out="runs")     # .run_dir, .metrics, .status

The heavy modules are imported on first use so that ``gpcbench --help`` stays fast.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "GpcbenchError",
    "RunLogError",
    "SimulationError",
    "ExperimentConfig",
    "default_config",
    "load_config",
    "run_experiment",
    "__version__",
]

_LAZY = {
    "ExperimentConfig": "gpcbench.config",
    "load_config": "gpcbench.config",
    "default_config": "gpcbench.config",
    "run_experiment": "gpcbench.experiment",
    "ConfigError": "gpcbench.errors",
    "GpcbenchError": "gpcbench.errors",
    "RunLogError": "gpcbench.errors",
    "SimulationError": "gpcbench.errors",
}

if TYPE_CHECKING:  # pragma: no cover
    from gpcbench.config import ExperimentConfig, default_config, load_config
    from gpcbench.errors import ConfigError, GpcbenchError, RunLogError, SimulationError
    from gpcbench.experiment import run_experiment


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'gpcbench' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value
