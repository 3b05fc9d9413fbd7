"""gpcbench: experiment runner for predictive control of redundantly actuated parallel robots.

The scripting API (the same functions the ``gpcbench`` command calls)::

    import gpcbench
    cfg = gpcbench.load_config("configs/paper/incremental.yaml")          # or a dict
    cfg = gpcbench.replace(cfg, **{"controller.prediction_horizon": 20})  # re-validated at once
    sim = gpcbench.simulate_experiment(cfg)     # in memory: .time .outputs .inputs .metrics ...
    res = gpcbench.run_experiment(cfg, out="runs")   # .run_dir .status .metrics .simulation
    log = gpcbench.read_run(res.run_dir)             # the logged topics of run.mcap

Names are imported on first use, so ``import gpcbench`` (and ``gpcbench --help``) stays fast;
``dir(gpcbench)`` lists them all.

Examples
--------
Configs: :func:`load_config` takes a YAML file or a plain dict, :func:`replace` derives a new
validated config, and every bad value is a :class:`ConfigError` at once.

>>> import gpcbench
>>> import numpy as np
>>> cfg = gpcbench.load_config("configs/paper/incremental.yaml")
>>> type(cfg) is gpcbench.ExperimentConfig, cfg.controller.variant
(True, 'incremental')
>>> short = gpcbench.replace(cfg, trajectory={"type": "point", "duration": 0.4, "hold": 0.2},
...                          **{"simulation.steady_state_window": 0.1, "simulation.settle_time": 0.1})
>>> gpcbench.replace(cfg, **{"controller.prediction_horizon": -1})
Traceback (most recent call last):
...
gpcbench.errors.ConfigError: replace: controller.prediction_horizon: must be >= 1 (got -1)

In memory (:func:`simulate_experiment` returns a :class:`SimulationResult`), or to a run
directory (:func:`run_experiment` returns a :class:`RunResult`) that :func:`read_run` reads:

>>> sim = gpcbench.simulate_experiment(short)
>>> isinstance(sim, gpcbench.SimulationResult), sim.status, sim.outputs.shape
(True, 'completed', (30, 3))
>>> import tempfile
>>> res = gpcbench.run_experiment(short, out=tempfile.mkdtemp(), report=False)
>>> log = gpcbench.read_run(res.run_dir / "run.mcap")
>>> isinstance(res, gpcbench.RunResult), bool(np.array_equal(log.topics["/state"]["x"], res.simulation.outputs[:, 0]))
(True, True)

The controllers step by step, in a loop of one's own (:class:`GPCController`,
:class:`PSDController`): one call per sample, ``u = ctrl.step(x_hat, w_preview)``.

>>> from gpcbench.build import build_model, build_robot
>>> model = build_model(cfg, build_robot(cfg))
>>> ctrl = gpcbench.GPCController(model, 0.02, prediction_horizon=10, variant="incremental")
>>> x_hat = np.zeros(9)                      # [y, y', y''] of the platform
>>> w_preview = np.tile([0.001, 0.0, 0.0], (10, 1))   # w(k+1..k+N): 1 mm to the right
>>> out = ctrl.step(x_hat, w_preview)
>>> out.actuator.shape                       # the four drive forces [N]
(4,)
>>> psd = gpcbench.PSDController(0.02, gain=5e3, integral_time=0.16, derivative_time=0.064)
>>> psd.step(np.zeros(4), np.full(4, -1e-3)).unclamped.round(1).tolist()   # q_ref, q_meas [m]
[5.6, 5.6, 5.6, 5.6]

Errors share one base class; :class:`ConfigError` and :class:`DimensionError` are also
``ValueError``, :class:`SimulationError` a ``RuntimeError``:

>>> issubclass(gpcbench.ConfigError, gpcbench.GpcbenchError), issubclass(gpcbench.DimensionError, ValueError)
(True, True)
>>> issubclass(gpcbench.SimulationError, RuntimeError), issubclass(gpcbench.RunLogError, gpcbench.GpcbenchError)
(True, True)
>>> gpcbench.__version__
'0.1.0'
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "DimensionError",
    "ExperimentConfig",
    "GPCController",
    "GpcbenchError",
    "PSDController",
    "RunLogError",
    "RunResult",
    "SimulationError",
    "SimulationResult",
    "__version__",
    "default_config",
    "load_config",
    "read_run",
    "replace",
    "run_experiment",
    "simulate_experiment",
]

#: Public name -> module that defines it (imported on first use).
_LAZY = {
    "ConfigError": "gpcbench.errors",
    "DimensionError": "gpcbench.errors",
    "GpcbenchError": "gpcbench.errors",
    "RunLogError": "gpcbench.errors",
    "SimulationError": "gpcbench.errors",
    "ExperimentConfig": "gpcbench.config",
    "default_config": "gpcbench.config",
    "load_config": "gpcbench.config",
    "replace": "gpcbench.config",
    "GPCController": "gpcbench.control.gpc",
    "PSDController": "gpcbench.control.psd",
    "RunResult": "gpcbench.results",
    "SimulationResult": "gpcbench.results",
    "run_experiment": "gpcbench.experiment",
    "simulate_experiment": "gpcbench.experiment",
    "read_run": "gpcbench.log",
}

if TYPE_CHECKING:  # pragma: no cover
    from gpcbench.config import ExperimentConfig, default_config, load_config, replace
    from gpcbench.control.gpc import GPCController
    from gpcbench.control.psd import PSDController
    from gpcbench.errors import ConfigError, DimensionError, GpcbenchError, RunLogError, SimulationError
    from gpcbench.experiment import run_experiment, simulate_experiment
    from gpcbench.log import read_run
    from gpcbench.results import RunResult, SimulationResult


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'gpcbench' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
