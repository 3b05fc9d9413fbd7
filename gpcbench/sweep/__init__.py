"""Parameter sweeps: expand a sweep file, run the variants, summarise and gate them.

::

    from gpcbench.sweep import load_sweep, run_sweep, merge_sweeps
    plan = load_sweep("configs/sweeps/paper-horizons.yaml")   # every variant validated
    result = run_sweep(plan, "runs/sweeps/paper-horizons", workers=2)   # or "s3://bucket/prefix"
    result.rows, result.gates, result.exit_code, result.wall_time_s

Modules: :mod:`~gpcbench.sweep.spec` (schema, expansion, sharding), :mod:`~gpcbench.sweep.names`
(variant directory names),
:mod:`~gpcbench.sweep.gates` (conditions), :mod:`~gpcbench.sweep.execute`
(executors, resume), :mod:`~gpcbench.sweep.summary` (summary files, merge);
figures are in :mod:`gpcbench.sweep.figures`.
"""

from __future__ import annotations

from gpcbench.sweep.execute import EXECUTORS, default_out, run_sweep
from gpcbench.sweep.gates import Condition, evaluate_gates, parse_condition
from gpcbench.sweep.names import format_overrides, variant_name
from gpcbench.sweep.spec import (
    Gate,
    SweepFile,
    SweepPlan,
    Variant,
    load_sweep,
    parse_shard,
    select_shard,
    sweep_from_dict,
)
from gpcbench.sweep.summary import SweepResult, comparable, merge_sweeps

__all__ = [
    "EXECUTORS",
    "Condition",
    "Gate",
    "SweepFile",
    "SweepPlan",
    "SweepResult",
    "Variant",
    "comparable",
    "default_out",
    "evaluate_gates",
    "format_overrides",
    "load_sweep",
    "merge_sweeps",
    "parse_condition",
    "parse_shard",
    "run_sweep",
    "select_shard",
    "sweep_from_dict",
    "variant_name",
]
