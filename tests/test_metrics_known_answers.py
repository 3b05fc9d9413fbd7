"""Known answers of metrics.json beyond tracking: empty runs, constraints, warnings and stability.

Each test feeds MetricsAccumulator a handful of samples whose metrics follow by hand and reads
back what a user (or a sweep gate) would. Found missing by ``make mutate`` (README "Hardening").
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gpcbench.metrics import (
    DEFAULT_COUNT_SIZE,
    DISK_MARGIN_MIN,
    METRIC_KEYS,
    STABILITY_KEYS,
    MetricsAccumulator,
)
from gpcbench.simulate import StepRecord

DT = 0.02
Z3, Z4 = np.zeros(3), np.zeros(4)


def record(k: int, *, error=(0.0, 0.0, 0.0), commanded=Z4, saturated=False, estimate_error=0.0,
           active_set=None, qp_iterations=None) -> StepRecord:
    """A sample at a zero reference: the pose misses it by ``error``, the estimate the pose by ``estimate_error``."""
    y = -np.asarray(error, dtype=float)
    x_hat = np.concatenate([y + [estimate_error, 0.0, 0.0], np.zeros(6)])
    cmd = np.asarray(commanded, dtype=float)
    return StepRecord(k=k, t=k * DT, ref=Z3.copy(), ref_vel=Z3, ref_acc=Z3, y=y, ydot=Z3, q=Z4, dq=Z4, q_meas=Z4,
                      y_meas=y, fk_residual=0.0, consistency_residual=0.0, x_hat=x_hat, commanded=cmd, applied=cmd,
                      saturated=np.full(4, saturated), internal_force=0.0, cost=None, step_time=1e-4,
                      stage_times={}, observer_time=0.0, active_set=active_set, qp_iterations=qp_iterations)


def result(acc: MetricsAccumulator, wall_time_s: float = 1.0, stability=None) -> dict:
    return acc.result(status="completed", stop_reason=None, controller="psd", wall_time_s=wall_time_s,
                      stability=stability)


def flat(metrics: dict) -> dict:
    out = {}
    for key in METRIC_KEYS:
        node = metrics
        for part in key.split("."):
            node = node[part]
        out[key] = node
    return out


def test_a_run_stopped_before_its_first_sample_has_no_values_and_no_warnings() -> None:
    m = result(MetricsAccumulator(DT, steady_state_window=0.1), wall_time_s=0.0)
    values = flat(m)
    counts = {"steps": 0, "effort.saturated_steps": 0, "timing.deadline_misses": 0, "timing.wall_time_s": 0.0,
              "health.warning_count": 0}
    assert {k: v for k, v in values.items() if v is not None} == counts
    assert m["warnings"] == [] and m["status"] == "completed" and m["controller"] == "psd"
    assert m["stop_reason"] is None and m["sample_time_s"] == DT


def test_status_stop_reason_and_controller_are_passed_through() -> None:
    acc = MetricsAccumulator(DT, steady_state_window=DT)
    acc(record(0))
    m = acc.result(status="safety_stop", stop_reason="workspace limit", controller="gpc-incremental", wall_time_s=2.0)
    assert (m["status"], m["stop_reason"], m["controller"]) == ("safety_stop", "workspace limit", "gpc-incremental")
    assert m["timing"]["wall_time_s"] == 2.0 and m["timing"]["realtime_factor"] == pytest.approx(DT / 2.0)


def test_steady_state_rotation_averages_the_last_window() -> None:
    acc = MetricsAccumulator(DT, steady_state_window=2 * DT)
    for k, psi in enumerate([0.004, 0.001, 0.003]):
        acc(record(k, error=(0.0, 0.0, psi)))
    tracking = result(acc)["tracking"]
    assert tracking["steady_state_rotation_mrad"] == pytest.approx(2.0)
    assert tracking["rotation_max_mrad"] == pytest.approx(4.0)


def test_a_window_shorter_than_a_sample_still_holds_the_last_sample() -> None:
    acc = MetricsAccumulator(DT, steady_state_window=0.001)
    acc(record(0, error=(0.003, 0.0, 0.0)))
    acc(record(1, error=(0.001, 0.0, 0.0)))
    assert result(acc)["tracking"]["steady_state_position_mm"] == pytest.approx(1.0)


def test_constraint_metrics_of_known_commands() -> None:
    lower, upper, rate = np.full(4, -10.0), np.full(4, 10.0), np.full(4, 100.0)  # rate: 2 N per 20 ms sample
    acc = MetricsAccumulator(DT, steady_state_window=DT, constraints=(lower, upper, rate))
    acc(record(0, commanded=[0.0, 0.0, 0.0, 0.0], active_set=0, qp_iterations=3))
    acc(record(1, commanded=[10.5, 0.0, 0.0, -1.0], active_set=2, qp_iterations=7))  # 0.5 N over, step 10.5 N
    acc(record(2, commanded=[10.0, 0.0, 0.0, -12.0], active_set=1, qp_iterations=None))  # 2 N under -10
    c = result(acc)["constraints"]
    assert c["active_steps"] == 2  # samples with an active set, not the sum of their sizes
    assert c["max_violation_N"] == pytest.approx(2.0)
    assert c["max_rate_violation_N_per_s"] == pytest.approx(11.0 / DT - 100.0)  # drive 4: -1 N to -12 N
    assert c["solver_iterations_max"] == 7


def test_commands_inside_the_limits_violate_nothing_and_no_rate_limit_is_null() -> None:
    acc = MetricsAccumulator(DT, steady_state_window=DT, constraints=(np.full(4, -10.0), np.full(4, 10.0), None))
    acc(record(0, commanded=[9.0, -9.0, 0.0, 0.0]))
    acc(record(1, commanded=[-9.0, 9.0, 0.0, 0.0]))
    c = result(acc)["constraints"]
    assert c == {"active_steps": 0, "max_violation_N": 0.0, "max_rate_violation_N_per_s": None,
                 "solver_iterations_max": 0}


def test_unconstrained_runs_have_a_null_constraints_section() -> None:
    acc = MetricsAccumulator(DT, steady_state_window=DT)
    acc(record(0, commanded=[500.0, 0.0, 0.0, 0.0], active_set=3, qp_iterations=9))
    assert set(result(acc)["constraints"].values()) == {None}


def test_saturation_is_a_warning_with_its_count_and_fraction() -> None:
    acc = MetricsAccumulator(DT, steady_state_window=DT)
    for k in range(8):
        acc(record(k, saturated=k in (2, 5)))
    m = result(acc)
    assert m["effort"]["saturated_steps"] == 2 and m["health"]["saturated_fraction"] == pytest.approx(0.25)
    assert m["warnings"] == ["saturation: 2 of 8 samples (25.0 %) had a drive command clipped at the force limit"]
    assert m["health"]["warning_count"] == 1


def test_an_estimate_far_from_the_pose_is_a_warning_and_one_within_five_counts_is_not() -> None:
    far = 6 * DEFAULT_COUNT_SIZE
    acc = MetricsAccumulator(DT, steady_state_window=DT)
    for k in range(4):
        acc(record(k, estimate_error=far))
    m = result(acc)
    assert m["health"]["estimate_error_rms_mm"] == pytest.approx(1e3 * far)
    assert m["warnings"] == [f"estimate: the observer's pose estimate is {1e6 * far:.3g} µm RMS from the true pose "
                             f"(> 5 counts = {1e6 * 5 * DEFAULT_COUNT_SIZE:.3g} µm)"]
    near = MetricsAccumulator(DT, steady_state_window=DT)
    near(record(0, estimate_error=4.9 * DEFAULT_COUNT_SIZE))
    assert result(near)["warnings"] == []


def test_a_non_finite_estimate_is_a_warning_and_its_error_null() -> None:
    acc = MetricsAccumulator(DT, steady_state_window=DT)
    acc(record(0, estimate_error=math.inf))
    m = result(acc)
    assert m["health"]["estimate_error_rms_mm"] is None
    assert m["warnings"] == ["estimate: the observer's estimate is not finite"]


@pytest.mark.parametrize(("stability", "expected"), [
    ({"spectral_radius": 0.9, "disk_margin": 0.5, "delay_margin_ms": 5.0}, []),
    ({"spectral_radius": 1.0, "disk_margin": 0.01, "delay_margin_ms": 0.1},
     ["stability: the linearized loop is unstable (closed-loop spectral radius 1 >= 1)"]),
    ({"spectral_radius": 0.9, "disk_margin": 0.05, "delay_margin_ms": 5.0},
     [f"stability: disk margin 0.05 < {DISK_MARGIN_MIN:g} (fragile to simultaneous gain/phase changes at the "
      "drives)"]),
    ({"spectral_radius": 0.9, "disk_margin": DISK_MARGIN_MIN, "delay_margin_ms": 1.0}, []),
    ({"spectral_radius": None, "disk_margin": None, "delay_margin_ms": 0.5},
     ["stability: delay margin 0.5 ms < 1 ms (a drive's current-loop lag can destabilize it)"]),
])
def test_stability_warnings(stability: dict, expected: list[str]) -> None:
    acc = MetricsAccumulator(DT, steady_state_window=DT)
    acc(record(0))
    m = result(acc, stability=stability)
    assert m["warnings"] == expected and m["health"]["warning_count"] == len(expected)


def test_the_stability_section_has_every_key_and_non_finite_margins_are_null() -> None:
    acc = MetricsAccumulator(DT, steady_state_window=DT)
    acc(record(0))
    m = result(acc, stability={"spectral_radius": 0.5, "gain_margin_dB": math.inf, "phase_margin_deg": math.nan,
                               "delay_margin_ms": 12})
    assert m["stability"] == {"spectral_radius": 0.5, "gain_margin_dB": None, "phase_margin_deg": None,
                              "disk_margin": None, "delay_margin_ms": 12.0}
    assert tuple(m["stability"]) == STABILITY_KEYS
    assert set(result(acc)["stability"].values()) == {None}  # not analysed


def test_a_slow_drift_is_no_oscillation_but_a_fast_one_is() -> None:
    n, a = 50, 20 * DEFAULT_COUNT_SIZE  # amplitude well above 5 counts
    slow = MetricsAccumulator(DT, steady_state_window=n * DT)
    fast = MetricsAccumulator(DT, steady_state_window=n * DT)
    for k in range(n):
        slow(record(k, error=(0.0, a * math.sin(2 * math.pi * k / n), 0.0)))  # one period per window
        fast(record(k, error=(0.0, a * math.sin(2 * math.pi * 3 * k / n), 0.0)))  # three
    hs, hf = result(slow)["health"], result(fast)["health"]
    assert hs["oscillation_frequency_Hz"] is None and hs["limit_cycle_amplitude_mm"] == pytest.approx(1e3 * a,
                                                                                                    rel=0.02)
    assert hf["oscillation_frequency_Hz"] == pytest.approx(3 / (n * DT))
    assert result(fast)["warnings"][0].startswith("oscillation: sustained 3 Hz oscillation of ")


def test_an_oscillation_of_a_few_counts_is_quantization_not_a_warning() -> None:
    n, a = 50, 4 * DEFAULT_COUNT_SIZE
    acc = MetricsAccumulator(DT, steady_state_window=n * DT)
    for k in range(n):
        acc(record(k, error=(a * math.cos(2 * math.pi * 5 * k / n), 0.0, 0.0)))  # samples hit both peaks
    h = result(acc)["health"]
    assert h["limit_cycle_amplitude_mm"] == pytest.approx(1e3 * a)
    assert h["oscillation_frequency_Hz"] is None and result(acc)["warnings"] == []
