"""The benchmark suite runs (tiny sample counts; no timing is asserted, see benchmarks/run.py)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("gpcbench_bench_run", ROOT / "benchmarks" / "run.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop(spec.name, None)


@pytest.mark.parametrize("variant", ["absolute", "incremental"])
def test_controller_benchmark_reports_every_stage(bench, variant):
    res = bench.bench_controller(variant, 10, steps=6, warmup=2)
    assert set(res["stages"]) == set(bench.STAGES)
    assert res["step"]["samples"] == 6 and res["step"]["median_us"] > 0
    assert res["fallbacks"] == 0


def test_peer_benchmarks_solve_the_same_problem(bench):
    osqp = bench.bench_osqp("absolute", 10, steps=4, tight=True)
    assert osqp["first_move_rel_error_median"] < 1e-3  # scaled OSQP converges to our solution
    ocp = bench.bench_solve_ocp("incremental", 10, steps=2)
    assert ocp["peer"]["samples"] == 2 and ocp["ratio_median"] > 0


def test_targets_and_table(bench, capsys):
    res = {"meta": {"loadavg": {"before": [0, 0, 0], "after": [0, 0, 0]}, "cpus": 2},
           "controller": [bench.bench_controller("incremental", 10, steps=4, warmup=1)]}
    res["targets"] = bench.targets(res)
    assert "GPC step N=10 incremental: median (best round)" in {t["target"] for t in res["targets"]}
    bench.print_table(res)
    assert "targets" in capsys.readouterr().out


def test_constrained_benchmark_reports_ratios_and_iterations(bench):
    res = bench.bench_constrained(10, steps=40, warmup=5, rounds=2)
    assert [c["variant"] for c in res] == ["absolute", "incremental"]
    for c in res:
        assert c["ratio_inactive"] > 0 and c["iterations_max"] >= 0
        assert 0.0 <= c["active_fraction"] <= 1.0
    targets = bench.targets({"controller": [], "constrained": res})
    assert any("none active" in t["target"] for t in targets)


def test_history_appends_rows_and_grows_its_header(bench, tmp_path):
    meta = {"date_utc": "2026-12-15T00:00:00Z", "git": {"commit": "abc123", "dirty": False},
            "loadavg": {"before": [1.0], "after": [1.2]}}
    path = tmp_path / "history.csv"
    bench.scaling.append_history(path, meta, [{"target": "a", "value": 1.0}])
    bench.scaling.append_history(path, meta, [{"target": "a", "value": 2.0}, {"target": "b", "value": None}])
    lines = path.read_text().splitlines()
    assert lines[0].endswith(",a,b") and len(lines) == 3 and lines[1].endswith(",1,") and lines[2].endswith(",2,")


def test_scaling_curve_and_plot(bench, tmp_path):
    res = bench.scaling.bench_scaling(bench.make_controller, bench.trajectory_states, bench.DT, 8, (10, 20),
                                      rounds=2)
    assert len(res["ours_us"]) == len(res["dense_qr_us"]) == 2
    assert bench.scaling.plot_scaling(res, tmp_path / "s.png").stat().st_size > 0
