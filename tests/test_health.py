"""Runs that say when they are unhealthy: the health and stability metrics and their warnings.

Known answers on hand-made samples (a sinusoid of known amplitude and frequency, a drift, an
offset estimate), then real runs: the paper incremental config has no warning, the absolute one
with a 2 ms current lag and the model-free observer (it oscillates into saturation: README
"Stability margins") carries the saturation, oscillation and stability warnings in metrics.json and on the terminal, and
``--strict`` makes them exit 1.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import gpcbench
from gpcbench.build import build_experiment
from gpcbench.cli.app import app
from gpcbench.metrics import (
    DEFAULT_COUNT_SIZE,
    DELAY_MARGIN_MIN_S,
    DISK_MARGIN_MIN,
    ESTIMATE_ERROR_COUNTS,
    LIMIT_CYCLE_COUNTS,
    METRIC_KEYS,
    WARNING_CODES,
    MetricsAccumulator,
)
from gpcbench.simulate import StepRecord
from gpcbench.sweep import run_sweep, sweep_from_dict
from gpcbench.sweep.gates import parse_condition

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "configs" / "paper"
DT = 0.01
Z3, Z4 = np.zeros(3), np.zeros(4)
runner = CliRunner()


def _record(k: int, error_xz=(0.0, 0.0), estimate_offset=(0.0, 0.0), saturated=False) -> StepRecord:
    """A sample whose true pose misses a zero reference by `error_xz` [m]; x_hat is off by `estimate_offset`."""
    y = np.array([-error_xz[0], -error_xz[1], 0.0])
    x_hat = np.concatenate([y + np.array([*estimate_offset, 0.0]), np.zeros(6)])
    return StepRecord(
        k=k, t=k * DT, ref=Z3.copy(), ref_vel=Z3, ref_acc=Z3, y=y, ydot=Z3, q=Z4, dq=Z4, q_meas=Z4,
        y_meas=y, fk_residual=0.0, consistency_residual=0.0, x_hat=x_hat, commanded=Z4, applied=Z4,
        saturated=np.full(4, saturated), internal_force=0.0, cost=None, step_time=1e-4, stage_times={},
        observer_time=0.0,
    )


def _metrics(errors, window_s: float, count_size: float = DEFAULT_COUNT_SIZE, stability=None, **kw) -> dict:
    acc = MetricsAccumulator(DT, steady_state_window=window_s, count_size=count_size)
    for k, e in enumerate(errors):
        acc(_record(k, e, **kw))
    return acc.result(status="completed", stop_reason=None, controller="gpc-absolute", wall_time_s=1.0,
                      stability=stability)


@pytest.mark.parametrize(("amplitude", "frequency", "axis"), [(50e-6, 5.0, 0), (1e-3, 10.0, 1), (20e-6, 25.0, 0)])
def test_a_sinusoid_gives_its_amplitude_and_frequency(amplitude: float, frequency: float, axis: int) -> None:
    # 1 s window of 100 samples, a whole number of periods, peaks on samples (cos at phase 0) and an offset
    t = np.arange(200) * DT
    wave = 3e-4 + amplitude * np.cos(2 * np.pi * frequency * t)
    errors = [(w, 1e-6 * math.sin(k)) if axis == 0 else (1e-6 * math.sin(k), w) for k, w in enumerate(wave)]
    m = _metrics(errors, window_s=1.0)
    h = m["health"]
    assert h["limit_cycle_amplitude_mm"] == pytest.approx(1e3 * amplitude, rel=1e-9)
    assert h["oscillation_frequency_Hz"] == pytest.approx(frequency, rel=1e-12)
    assert [w.split(":")[0] for w in m["warnings"]] == ["oscillation"]
    assert h["warning_count"] == 1 and h["saturated_fraction"] == 0.0


def test_a_frequency_between_bins_is_found_to_one_bin() -> None:
    # 12.3 Hz in a 1 s window: the FFT resolves 1 Hz; the peak samples miss the crest by < 1 %
    m = _metrics([(2e-4 * math.sin(2 * np.pi * 12.3 * k * DT), 0.0) for k in range(100)], window_s=1.0)
    assert abs(m["health"]["oscillation_frequency_Hz"] - 12.3) <= 1.0
    assert m["health"]["limit_cycle_amplitude_mm"] == pytest.approx(0.2, rel=0.01)


def test_the_only_window_is_the_steady_state_window() -> None:
    # a large oscillation before the window does not count; the window itself is quiet
    errors = [(1e-3 * math.sin(2 * np.pi * 5 * k * DT), 0.0) for k in range(100)] + [(1e-4, 0.0)] * 100
    h = _metrics(errors, window_s=1.0)["health"]
    assert h["limit_cycle_amplitude_mm"] == 0.0 and h["oscillation_frequency_Hz"] is None


@pytest.mark.parametrize(("counts", "count_size", "warned"), [(4.0, DEFAULT_COUNT_SIZE, False),
                                                              (6.0, DEFAULT_COUNT_SIZE, True),
                                                              (6.0, 2 * DEFAULT_COUNT_SIZE, False),
                                                              (4.0, 0.5 * DEFAULT_COUNT_SIZE, True)])
def test_the_oscillation_threshold_is_in_encoder_counts(counts: float, count_size: float, warned: bool) -> None:
    amplitude = counts * DEFAULT_COUNT_SIZE
    errors = [(amplitude * math.cos(2 * np.pi * 10 * k * DT), 0.0) for k in range(100)]
    m = _metrics(errors, window_s=1.0, count_size=count_size)
    assert (m["health"]["oscillation_frequency_Hz"] is not None) == warned
    assert any(w.startswith("oscillation:") for w in m["warnings"]) == warned
    assert LIMIT_CYCLE_COUNTS == 5.0


def test_a_drift_is_not_an_oscillation() -> None:
    # 0.5 mm/s of drift over the 1 s window: a large amplitude, but the dominant bin is one period
    m = _metrics([(5e-4 * k / 100, 0.0) for k in range(100)], window_s=1.0)
    assert m["health"]["limit_cycle_amplitude_mm"] == pytest.approx(0.5 * 0.5 * 99 / 100, rel=1e-12)
    assert m["health"]["oscillation_frequency_Hz"] is None and m["warnings"] == []


@pytest.mark.parametrize(("counts", "warned"), [(4.0, False), (6.0, True)])
def test_estimate_error_rms_and_its_warning(counts: float, warned: bool) -> None:
    # the estimate is off by a (3, 4) multiple: Euclidean distance 5 units on every sample
    unit = counts * DEFAULT_COUNT_SIZE / 5.0
    m = _metrics([(0.0, 0.0)] * 10, window_s=0.05, estimate_offset=(3 * unit, 4 * unit))
    assert m["health"]["estimate_error_rms_mm"] == pytest.approx(1e3 * 5 * unit, rel=1e-12)
    assert any(w.startswith("estimate:") for w in m["warnings"]) == warned
    assert ESTIMATE_ERROR_COUNTS == 5.0


def test_saturated_fraction_and_its_warning() -> None:
    acc = MetricsAccumulator(DT, steady_state_window=0.02)
    for k in range(8):
        acc(_record(k, saturated=k in (2, 3)))
    m = acc.result(status="completed", stop_reason=None, controller="psd", wall_time_s=1.0)
    assert m["health"]["saturated_fraction"] == pytest.approx(0.25)
    assert m["warnings"] == ["saturation: 2 of 8 samples (25.0 %) had a drive command clipped at the force limit"]


GOOD = {"spectral_radius": 0.85, "gain_margin_dB": 3.4, "phase_margin_deg": 16.7, "disk_margin": 0.16,
        "delay_margin_ms": 3.65}


@pytest.mark.parametrize(("change", "expected"), [
    ({}, []),
    ({"disk_margin": 0.99 * DISK_MARGIN_MIN}, ["disk margin"]),
    ({"delay_margin_ms": 0.99e3 * DELAY_MARGIN_MIN_S}, ["delay margin"]),
    ({"disk_margin": 0.02, "delay_margin_ms": 0.5}, ["disk margin", "delay margin"]),
    ({"spectral_radius": 1.07, "delay_margin_ms": 0.0}, ["unstable"]),
])
def test_margin_warnings(change: dict, expected: list[str]) -> None:
    m = _metrics([(0.0, 0.0)] * 4, window_s=0.02, stability={**GOOD, **change})
    assert m["stability"] == {**GOOD, **change}
    assert len(m["warnings"]) == len(expected)
    for line, word in zip(m["warnings"], expected, strict=True):
        assert line.startswith("stability:") and word in line


def test_the_stability_section_is_null_when_not_analysed_or_infinite() -> None:
    assert set(_metrics([(0.0, 0.0)], 0.01)["stability"].values()) == {None}
    m = _metrics([(0.0, 0.0)], 0.01, stability={**GOOD, "gain_margin_dB": math.inf})
    assert m["stability"]["gain_margin_dB"] is None and m["warnings"] == []


def _flatten(d: dict, prefix: str = "") -> dict:
    out: dict = {}
    for key, value in d.items():
        out.update(_flatten(value, f"{prefix}{key}.") if isinstance(value, dict) else {prefix + key: value})
    return out


def test_every_metric_key_is_in_the_result_and_gates_accept_the_new_ones() -> None:
    flat = _flatten(_metrics([(0.0, 0.0)] * 3, 0.01))
    assert set(METRIC_KEYS) <= set(flat)
    for key in ("stability.delay_margin_ms", "health.limit_cycle_amplitude_mm", "health.warning_count"):
        assert parse_condition(f"{key} < 1").metric == key
    assert {w.split(":")[0] for w in WARNING_CODES} == {"saturation", "oscillation", "estimate", "stability"}


def test_the_default_count_size_is_the_default_plants_resolution() -> None:
    assert build_experiment(gpcbench.load_config(PAPER / "incremental.yaml")).plant.resolution == pytest.approx(
        DEFAULT_COUNT_SIZE, rel=1e-15)


def test_the_controller_step_time_covers_forward_kinematics() -> None:
    records: list[StepRecord] = []
    cfg = gpcbench.load_config({"trajectory": {"type": "point", "duration": 0.2, "hold": 0.2},
                                "simulation": {"steady_state_window": 0.1, "settle_time": 0.0}})
    gpcbench.simulate_experiment(cfg, callbacks=[records.append])
    assert records and all(r.forward_kinematics_time > 0 for r in records)
    assert all(r.step_time >= r.forward_kinematics_time + r.observer_time + sum(r.stage_times.values())
               for r in records)


# --- real runs ----------------------------------------------------------------------------------

def _run(tmp_path: Path, *args: str) -> tuple[int, str, dict]:
    res = runner.invoke(app, ["run", *args, "--out", str(tmp_path), "--no-report", "-q"])
    (run_dir,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    return res.exit_code, res.output, json.loads((run_dir / "metrics.json").read_text())


def test_the_lag_case_warns_in_metrics_json_and_on_the_terminal_and_strict_exits_1(tmp_path: Path) -> None:
    lag = ["--set", "plant.current_lag=0.002", "--set", "controller.observer.type=triple_integrator", "--analyze"]
    code, out, m = _run(tmp_path / "a", str(PAPER / "absolute.yaml"), *lag)
    assert code == 0 and m["status"] == "completed"
    codes = [w.split(":")[0] for w in m["warnings"]]
    assert {"saturation", "oscillation", "stability"} <= set(codes)
    assert m["health"]["saturated_fraction"] > 0.1 and m["health"]["limit_cycle_amplitude_mm"] > 0.1
    assert m["stability"]["spectral_radius"] > 1
    lines = out.splitlines()
    after = lines[next(i for i, line in enumerate(lines) if line.startswith("status:")) + 1:]
    assert [line for line in after if line.startswith("gpcbench: warning: ")] == [
        f"gpcbench: warning: {w}" for w in m["warnings"]]
    code, out, m2 = _run(tmp_path / "b", str(PAPER / "absolute.yaml"), *lag, "--strict")
    assert code == 1 and m2["warnings"] == m["warnings"] and "--strict" in out


def test_the_paper_incremental_run_is_healthy_and_passes_strict(tmp_path: Path) -> None:
    code, out, m = _run(tmp_path / "a", str(PAPER / "incremental.yaml"), "--strict", "--analyze")
    assert code == 0, out
    assert m["warnings"] == [] and "warning" not in out
    assert m["stability"]["spectral_radius"] == pytest.approx(0.848, abs=1e-3)
    assert m["health"]["limit_cycle_amplitude_mm"] < 1e3 * LIMIT_CYCLE_COUNTS * DEFAULT_COUNT_SIZE
    # without --analyze (the default: it would cost a cold run ~1 s) the margins are not computed
    code, _, plain = _run(tmp_path / "b", str(PAPER / "incremental.yaml"))
    assert code == 0 and plain["stability"]["spectral_radius"] is None and plain["health"] == m["health"]


@pytest.mark.parametrize(("gate", "analysed"), [("tracking.position_max_mm < 50", False),
                                                 ("stability.delay_margin_ms > 1", True)])
def test_sweeps_analyse_the_loop_only_for_a_gate_that_reads_it(tmp_path: Path, gate: str, analysed: bool) -> None:
    spec = {"name": "health", "base": str(PAPER / "incremental.yaml"),
            "set": {"trajectory": {"type": "point", "duration": 0.2, "hold": 0.2},
                    "simulation.steady_state_window": 0.1, "simulation.settle_time": 0.0},
            "grid": {"controller.input_weight": [3e-5]}, "gates": [gate]}
    res = run_sweep(sweep_from_dict(spec, origin="test"), tmp_path / "sweep", workers=1)
    (row,) = res.rows
    assert (row["stability.delay_margin_ms"] is not None) == analysed
    assert row["health.warning_count"] == 0
