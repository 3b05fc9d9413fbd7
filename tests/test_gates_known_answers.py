"""Known answers of sweep gates: parsing, the worst variant, missing values and the status.

A gate's row in gates.md (checked, passed, failed, missing, the worst value and its variant) is what
a user reads to see why a sweep failed; each test builds summary rows whose gate result follows by
hand. Found missing by ``make mutate`` (README "Hardening").
"""

from __future__ import annotations

import pytest

from gpcbench.sweep.gates import Condition, evaluate_gates, parse_condition

KEY = "tracking.position_max_mm"


def rows(*values) -> list[dict]:
    return [{"index": i, "name": f"v{i}", KEY: v} for i, v in enumerate(values)]


def gate(check: str, variants, label: str = "g", when: str = "always") -> dict:
    return {"label": label, "check": check, "when": when, "variants": list(variants)}


@pytest.mark.parametrize(("text", "expected"), [
    ("tracking.position_max_mm < 5", Condition(KEY, "<", 5.0)),
    ("  steps>=-2.5e1 ", Condition("steps", ">=", -25.0)),
    ("steps == .5", Condition("steps", "==", 0.5)),
    ("steps != +3.", Condition("steps", "!=", 3.0)),
])
def test_conditions_parse_with_any_spacing_and_number_spelling(text: str, expected: Condition) -> None:
    assert parse_condition(text) == expected


@pytest.mark.parametrize(("text", "message"), [
    (5, "expected a string '<metric> <op> <number>', got int"),
    ("steps <", "expected '<metric> <op> <number>' with op one of <, <=, >, >=, ==, !="),
    ("steps < 1 extra", "expected '<metric> <op> <number>'"),
    ("steps => 1", "expected '<metric> <op> <number>'"),
    ("nope.metric < 1", "unknown metric 'nope.metric'; expected one of steps, tracking.position_rms_mm"),
    ("steps < 1e999", "the threshold must be a finite number"),
])
def test_malformed_conditions_say_what_was_expected(text, message: str) -> None:
    with pytest.raises(ValueError) as info:
        parse_condition(text)
    assert message in str(info.value)


def test_a_passing_gate_reports_the_variant_closest_to_failing() -> None:
    [res] = evaluate_gates([gate(f"{KEY} < 5", [0, 1, 2])], rows(1.0, 4.5, 2.0))
    assert res == {"gate": "g", "check": f"{KEY} < 5", "when": "always", "checked": 3, "passed": 3, "failed": 0,
                   "missing": 0, "worst_value": 4.5, "worst_index": 1, "worst_variant": "v1", "failed_variants": [],
                   "status": "pass"}


def test_a_lower_bound_gate_reports_the_smallest_value() -> None:
    [res] = evaluate_gates([gate(f"{KEY} >= 2", [0, 1, 2])], rows(3.0, 1.0, 2.0))
    assert (res["worst_value"], res["worst_variant"], res["failed_variants"]) == (1.0, "v1", ["v1"])
    assert (res["passed"], res["failed"], res["status"]) == (2, 1, "fail")


@pytest.mark.parametrize(("op", "values", "worst"), [("==", (2.0, 2.5, 1.0), 1.0), ("!=", (2.0, 2.5, 5.0), 2.0)])
def test_equality_gates_report_the_value_farthest_from_or_nearest_to_the_threshold(op, values, worst) -> None:
    [res] = evaluate_gates([gate(f"{KEY} {op} 2", [0, 1, 2])], rows(*values))
    assert res["worst_value"] == worst


def test_the_first_of_equally_bad_variants_is_the_worst() -> None:
    [res] = evaluate_gates([gate(f"{KEY} < 1", [0, 1, 2])], rows(3.0, 3.0, 0.5))
    assert (res["worst_index"], res["failed_variants"]) == (0, ["v0", "v1"])


def test_a_missing_value_fails_the_gate_and_is_named() -> None:
    data = rows(1.0, None, 2.0)
    [res] = evaluate_gates([gate(f"{KEY} < 5", [0, 1, 2])], data)
    assert (res["checked"], res["passed"], res["failed"], res["missing"]) == (3, 2, 0, 1)
    assert res["failed_variants"] == ["v1"] and res["status"] == "fail"
    assert res["worst_value"] == 2.0  # among the values there are
    del data[1][KEY]  # a key absent from the row counts the same
    assert evaluate_gates([gate(f"{KEY} < 5", [1])], data)[0]["missing"] == 1


def test_a_gate_applies_only_to_its_variants_and_is_na_when_none_is_present() -> None:
    data = rows(9.0, 1.0)
    first, second = evaluate_gates([gate(f"{KEY} < 5", [1], label="one"), gate(f"{KEY} < 5", [7, 8], label="x")],
                                   data)
    assert (first["gate"], first["checked"], first["status"]) == ("one", 1, "pass")
    assert (second["checked"], second["status"], second["worst_value"], second["worst_index"],
            second["worst_variant"]) == (0, "n/a", None, None, None)


def test_a_gate_where_every_value_is_missing_has_no_worst_value() -> None:
    [res] = evaluate_gates([gate(f"{KEY} < 5", [0])], rows(None))
    assert (res["status"], res["worst_value"], res["worst_variant"]) == ("fail", None, None)
