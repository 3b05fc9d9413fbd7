"""Reproducibility: the paper's three experiments equal their stored golden results.

Regenerate with `make golden` (it prints what changed) when a change of behaviour is intended.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from support.golden import PAPER_CONFIGS, compare, golden_run

GOLDEN = Path(__file__).parent / "data" / "golden"


@pytest.mark.parametrize("name", PAPER_CONFIGS)
def test_paper_config_matches_golden(name: str) -> None:
    metrics, trace = golden_run(name)
    assert compare(name, GOLDEN, metrics, trace) == []


def test_compare_reports_a_change(tmp_path: Path) -> None:
    metrics, trace = golden_run("absolute")
    metrics["tracking"]["position_max_mm"] *= 1.01
    trace["pose"] = trace["pose"] + 1e-6
    problems = compare("absolute", GOLDEN, metrics, trace)
    assert any("position_max_mm" in p for p in problems)
    assert any("trace pose" in p for p in problems)
