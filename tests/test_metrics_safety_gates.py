"""Known-answer tests for the metrics, the safety limits and the gate operators.

They pin the behaviours four hand-made mutants survived before (issue 15): the workspace check on
the negative side of x, z and ψ, a gate ``<`` evaluated as ``<=``, deadline misses counted against
the sample time in the wrong unit, and MetricsAccumulator on data whose metrics are known by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gpcbench.metrics import MetricsAccumulator
from gpcbench.safety import SafetyLimits, SafetyMonitor
from gpcbench.simulate import StepRecord
from gpcbench.sweep.gates import parse_condition

DT = 0.02
Z3, Z4 = np.zeros(3), np.zeros(4)


def _record(k: int, error=(0.0, 0.0, 0.0), applied=Z4, internal=0.0, saturated=False, step_time=1e-4) -> StepRecord:
    """A sample whose true pose misses a zero reference by `error` [m, m, rad]."""
    y = -np.asarray(error, dtype=float)
    return StepRecord(
        k=k, t=k * DT, ref=Z3.copy(), ref_vel=Z3, ref_acc=Z3, y=y, ydot=Z3, q=Z4, dq=Z4, q_meas=Z4,
        y_meas=y, fk_residual=0.0, consistency_residual=0.0, x_hat=np.zeros(9), commanded=np.asarray(applied),
        applied=np.asarray(applied, dtype=float), saturated=np.full(4, saturated), internal_force=internal,
        cost=None, step_time=step_time, stage_times={}, observer_time=0.0,
    )


def test_metrics_of_known_data() -> None:
    acc = MetricsAccumulator(DT, steady_state_window=2 * DT)
    # position errors 3-4-5 and 0-0; rotation 0.001 rad then 0; one saturated sample
    acc(_record(0, (0.003, 0.004, 0.001), applied=[1.0, -2.0, 3.0, -4.0], internal=2.0, saturated=True,
                step_time=50e-6))
    acc(_record(1, (0.0, 0.0, 0.0), applied=[0.0, 0.0, 0.0, 0.0], internal=0.0, step_time=150e-6))
    acc(_record(2, (0.0, 0.0, 0.0), applied=[1.0, 1.0, 1.0, 1.0], internal=0.0, step_time=25e-3))
    m = acc.result(status="completed", stop_reason=None, controller="psd", wall_time_s=0.03)
    tr, ef, tm = m["tracking"], m["effort"], m["timing"]
    assert m["steps"] == 3 and m["sample_time_s"] == DT
    assert tr["position_max_mm"] == pytest.approx(5.0)
    assert tr["position_rms_mm"] == pytest.approx(5.0 / math.sqrt(3))
    assert tr["rotation_max_mrad"] == pytest.approx(1.0)
    assert tr["rotation_rms_mrad"] == pytest.approx(1.0 / math.sqrt(3))
    assert tr["steady_state_position_mm"] == pytest.approx(0.0)  # the last two samples
    assert ef["drive_force_max_N"] == pytest.approx(4.0)
    assert ef["drive_force_rms_N"] == pytest.approx(math.sqrt((1 + 4 + 9 + 16 + 4) / 12))
    assert ef["internal_force_rms_N"] == pytest.approx(2.0 / math.sqrt(3))
    assert ef["saturated_steps"] == 1
    assert tm["controller_step_median_us"] == pytest.approx(150.0)
    assert tm["controller_step_max_us"] == pytest.approx(25_000.0)
    assert tm["controller_step_p95_us"] == pytest.approx(np.percentile([50.0, 150.0, 25_000.0], 95))
    # one step (25 ms) is over the 20 ms sample time; 150 us is not (a unit slip would count it)
    assert tm["deadline_misses"] == 1
    assert tm["realtime_factor"] == pytest.approx(3 * DT / 0.03)


def test_steady_state_window_is_the_last_samples() -> None:
    acc = MetricsAccumulator(DT, steady_state_window=DT)  # one sample
    acc(_record(0, (0.010, 0.0, 0.0)))
    acc(_record(1, (0.002, 0.0, 0.0)))
    m = acc.result(status="completed", stop_reason=None, controller="psd", wall_time_s=1.0)
    assert m["tracking"]["steady_state_position_mm"] == pytest.approx(2.0)


@pytest.mark.parametrize(("index", "sign"), [(0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1)])
def test_the_workspace_limit_holds_on_both_sides_of_every_axis(index: int, sign: int) -> None:
    limits = SafetyLimits()
    monitor = SafetyMonitor(limits)
    bound = (*limits.position_limit, limits.rotation_limit)[index]
    y = np.zeros(3)
    y[index] = sign * 0.99 * bound
    assert monitor.check_state(y, np.zeros(4), 2.0, 0.0) is None
    y[index] = sign * 1.01 * bound
    reason = monitor.check_state(y, np.zeros(4), 2.0, 0.0)
    assert reason is not None and reason.startswith("workspace limit") and ("x", "z", "psi")[index] in reason


@pytest.mark.parametrize(("text", "at", "below", "above"), [
    ("steps < 1", False, True, False), ("steps <= 1", True, True, False), ("steps > 1", False, False, True),
    ("steps >= 1", True, False, True), ("steps == 1", True, False, False), ("steps != 1", False, True, True),
])
def test_gate_operators_are_strict_where_they_say_so(text: str, at: bool, below: bool, above: bool) -> None:
    cond = parse_condition(text)
    assert (cond.holds(1.0), cond.holds(0.999), cond.holds(1.001)) == (at, below, above)
