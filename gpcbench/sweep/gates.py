"""Gate conditions: parsing ``<metric> <op> <number>`` and checking them over a sweep.

Conditions are parsed with a regular expression and compared with the
:mod:`operator` functions; nothing is ever ``eval``-ed. The metric must be one of
:data:`gpcbench.metrics.METRIC_KEYS`.
"""

from __future__ import annotations

import math
import operator
import re
from collections.abc import Callable
from typing import Any, NamedTuple

from gpcbench.metrics import METRIC_KEYS

OPERATORS: dict[str, Callable[[float, float], bool]] = {
    "<=": operator.le,
    ">=": operator.ge,
    "==": operator.eq,
    "!=": operator.ne,
    "<": operator.lt,
    ">": operator.gt,
}

_NUMBER = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_CONDITION = re.compile(
    rf"\s*(?P<metric>[A-Za-z_][A-Za-z0-9_.]*)\s*(?P<op><=|>=|==|!=|<|>)\s*(?P<number>{_NUMBER})\s*"
)


class Condition(NamedTuple):
    """A parsed gate check."""

    metric: str
    op: str
    threshold: float

    def holds(self, value: float) -> bool:
        """Return True if ``value <op> threshold``."""
        return OPERATORS[self.op](value, self.threshold)

    def badness(self, value: float) -> float:
        """Larger is worse: orders values so the worst one can be reported."""
        if self.op in ("<", "<="):
            return value
        if self.op in (">", ">="):
            return -value
        distance = abs(value - self.threshold)
        return distance if self.op == "==" else -distance


def parse_condition(text: str) -> Condition:
    """Parse ``"tracking.steady_state_position_mm < 0.01"``.

    Raises
    ------
    ValueError
        Malformed text or a metric not in :data:`~gpcbench.metrics.METRIC_KEYS`.
    """
    if not isinstance(text, str):
        raise ValueError(f"expected a string '<metric> <op> <number>', got {type(text).__name__}")
    m = _CONDITION.fullmatch(text)
    if not m:
        raise ValueError(
            f"{text!r}: expected '<metric> <op> <number>' with op one of <, <=, >, >=, ==, != "
            "(e.g. 'tracking.position_max_mm < 5')"
        )
    metric = m.group("metric")
    if metric not in METRIC_KEYS:
        raise ValueError(f"{text!r}: unknown metric {metric!r}; expected one of {', '.join(METRIC_KEYS)}")
    threshold = float(m.group("number"))
    if not math.isfinite(threshold):
        raise ValueError(f"{text!r}: the threshold must be a finite number")
    return Condition(metric, m.group("op"), threshold)


def evaluate_gates(gates: list[dict[str, Any]], rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Check every gate over the summary rows present.

    Parameters
    ----------
    gates : list of dict
        Gates as in ``sweep.json``: ``label``, ``check``, ``when`` and ``variants``
        (the indices of the variants the gate applies to).
    rows : list of dict
        Summary rows (``index`` and flattened metric keys).

    Returns
    -------
    list of dict
        Per gate: ``gate``, ``check``, ``when``, ``checked`` (applicable variants
        present), ``passed``, ``failed``, ``missing`` (no value: the run failed
        before the metric existed), ``worst_value``, ``worst_index``, ``worst_variant``,
        ``failed_variants`` (the names of every variant that failed or had no value) and
        ``status`` (``pass``, ``fail``, or ``n/a`` when no variant was checked,
        as in a shard holding none of the gate's variants). A missing value fails
        the gate.
    """
    by_index = {row["index"]: row for row in rows}
    results = []
    for gate in gates:
        cond = parse_condition(gate["check"])
        checked = passed = failed = missing = 0
        worst: tuple[float, float, int, str] | None = None
        bad: list[str] = []
        for index in gate["variants"]:
            row = by_index.get(index)
            if row is None:
                continue
            checked += 1
            value = row.get(cond.metric)
            if value is None:
                missing += 1
                bad.append(row["name"])
                continue
            if cond.holds(value):
                passed += 1
            else:
                failed += 1
                bad.append(row["name"])
            score = cond.badness(value)
            if worst is None or score > worst[0]:
                worst = (score, value, index, row["name"])
        status = "n/a" if checked == 0 else ("pass" if failed == 0 and missing == 0 else "fail")
        results.append(
            {
                "gate": gate["label"],
                "check": gate["check"],
                "when": gate["when"],
                "checked": checked,
                "passed": passed,
                "failed": failed,
                "missing": missing,
                "worst_value": worst[1] if worst else None,
                "worst_index": worst[2] if worst else None,
                "worst_variant": worst[3] if worst else None,
                "failed_variants": bad,
                "status": status,
            }
        )
    return results
