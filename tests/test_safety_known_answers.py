"""Known answers of the safety logic: every stop reason, its boundary and its text, and force clipping.

A stop reason is what a user reads in meta.json and on the terminal, so its wording and numbers are
behaviour: each test builds the one state that must trip one check (and the state just inside the
limit, which must not), and reads the reason back. Found missing by ``make mutate`` (README
"Hardening").
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gpcbench.safety import SafetyLimits, SafetyMonitor

LIMITS = SafetyLimits(max_drive_force=100.0, position_limit=(0.15, 0.10), rotation_limit=0.2, stroke=0.20,
                      max_condition_number=50.0, max_tracking_error=0.05, max_saturated_steps=3)
Y0, Q0 = np.zeros(3), np.zeros(4)


def check(y=Y0, q=Q0, cond_j=2.0, error=0.0, limits=LIMITS):
    return SafetyMonitor(limits).check_state(np.asarray(y, dtype=float), np.asarray(q, dtype=float), cond_j, error)


def test_a_safe_state_has_no_reason_and_the_limits_themselves_are_safe() -> None:
    assert check() is None
    # every limit is inclusive: a value exactly at it is still safe
    assert check(y=[0.15, -0.10, 0.2], q=[0.2, -0.2, 0.2, -0.2], cond_j=50.0, error=0.05) is None


@pytest.mark.parametrize("where", ["y", "q"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_plant_state_is_named(where: str, bad: float) -> None:
    y, q = Y0.copy(), Q0.copy()
    (y if where == "y" else q)[1] = bad
    assert check(y=y, q=q) == "non-finite plant state (the simulation diverged)"


@pytest.mark.parametrize(("y", "expected"), [
    ([0.1515, 0.0, 0.0], "workspace limit: |x| = 151.5 mm > 150.0 mm"),
    ([-0.1515, 0.0, 0.0], "workspace limit: |x| = 151.5 mm > 150.0 mm"),
    ([0.0, 0.1012, 0.0], "workspace limit: |z| = 101.2 mm > 100.0 mm"),
    ([0.0, -0.1012, 0.0], "workspace limit: |z| = 101.2 mm > 100.0 mm"),
    ([0.0, 0.0, math.radians(12.0)], "workspace limit: |psi| = 12.00 deg > 11.46 deg"),
    ([0.0, 0.0, -math.radians(12.0)], "workspace limit: |psi| = 12.00 deg > 11.46 deg"),
    # x is checked before z, z before psi
    ([0.2, 0.2, 0.3], "workspace limit: |x| = 200.0 mm > 150.0 mm"),
    ([0.0, 0.2, 0.3], "workspace limit: |z| = 200.0 mm > 100.0 mm"),
])
def test_workspace_reasons_give_the_axis_and_both_values(y, expected: str) -> None:
    assert check(y=y) == expected


@pytest.mark.parametrize("drive", range(4))
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_stroke_reason_names_the_worst_drive(drive: int, sign: float) -> None:
    q = np.array([0.05, -0.06, 0.07, -0.08])
    q[drive] = sign * 0.2034
    assert check(q=q) == f"drive stroke limit: |q{drive + 1}| = 203.4 mm > 200.0 mm"


def test_the_stroke_reason_names_the_larger_of_two_drives_over() -> None:
    assert check(q=[0.21, -0.25, 0.0, 0.0]) == "drive stroke limit: |q2| = 250.0 mm > 200.0 mm"


@pytest.mark.parametrize(("cond_j", "expected"), [
    (50.5, "singular pose: cond(J) = 50.5 > 50"), (math.inf, "singular pose: cond(J) = inf > 50"),
    (math.nan, "singular pose: cond(J) = nan > 50"),
])
def test_a_singular_pose_is_a_stop(cond_j: float, expected: str) -> None:
    assert check(cond_j=cond_j) == expected


@pytest.mark.parametrize(("error", "expected"), [
    (0.0512, "diverging: position error 51.2 mm > 50.0 mm"), (math.nan, "diverging: position error nan mm > 50.0 mm"),
    (math.inf, "diverging: position error inf mm > 50.0 mm"),
])
def test_a_diverging_tracking_error_is_a_stop(error: float, expected: str) -> None:
    assert check(error=error) == expected


def test_the_checks_come_in_order_state_workspace_stroke_singularity_divergence() -> None:
    assert check(y=[math.nan, 1.0, 1.0], q=[1.0] * 4, cond_j=math.inf, error=1.0).startswith("non-finite")
    assert check(y=[0.2, 0.0, 0.0], q=[1.0] * 4, cond_j=math.inf, error=1.0).startswith("workspace")
    assert check(q=[1.0] * 4, cond_j=math.inf, error=1.0).startswith("drive stroke")
    assert check(cond_j=math.inf, error=1.0).startswith("singular")


def test_commands_are_clipped_to_the_force_limit_and_saturation_flagged() -> None:
    monitor = SafetyMonitor(LIMITS)
    applied, saturated, reason = monitor.limit_command(np.array([150.0, -150.0, 100.0, -20.0]))
    np.testing.assert_array_equal(applied, [100.0, -100.0, 100.0, -20.0])
    np.testing.assert_array_equal(saturated, [True, True, False, False])  # at the limit is not saturated
    assert reason is None and monitor.saturated_steps == 1


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_command_applies_zero_force_and_stops(bad: float) -> None:
    monitor = SafetyMonitor(LIMITS)
    applied, saturated, reason = monitor.limit_command(np.array([1.0, bad, 2.0, 3.0]))
    np.testing.assert_array_equal(applied, np.zeros(4))
    assert applied.shape == (4,) and saturated.dtype == bool and not saturated.any()
    assert reason == "non-finite drive-force command from the controller"
    assert monitor.saturated_steps == 0


def test_consecutive_saturation_stops_at_the_cap_and_a_free_sample_resets_the_run() -> None:
    monitor = SafetyMonitor(LIMITS)  # cap 3
    over, free = np.full(4, 500.0), np.zeros(4)
    reasons = [monitor.limit_command(c)[2] for c in (over, over, free, over, over)]
    assert reasons == [None] * 5 and monitor.saturated_steps == 4
    assert monitor.limit_command(over)[2] == "drive forces saturated for 3 consecutive samples"
    assert monitor.limit_command(over)[2] == "drive forces saturated for 4 consecutive samples"
    assert monitor.saturated_steps == 6
    monitor.reset()
    assert monitor.saturated_steps == 0
    assert [monitor.limit_command(over)[2] for _ in range(3)] == [None, None,
                                                                  "drive forces saturated for 3 consecutive samples"]


def test_without_a_cap_saturation_is_counted_but_never_stops() -> None:
    monitor = SafetyMonitor(SafetyLimits(max_drive_force=10.0))
    assert monitor.saturated_steps == 0
    for _ in range(50):
        assert monitor.limit_command(np.full(4, -11.0))[2] is None
    assert monitor.saturated_steps == 50


def test_a_cap_of_one_stops_at_the_first_saturated_sample() -> None:
    monitor = SafetyMonitor(SafetyLimits(max_drive_force=10.0, max_saturated_steps=1))
    reason = monitor.limit_command(np.array([0.0, 0.0, 0.0, 10.5]))[2]
    assert reason == "drive forces saturated for 1 consecutive samples"
