"""The paper's claims on the simulated plant, over the paper's case and variations of it.

Each case runs the three paper controllers (absolute GPC, incremental GPC, PSD) with the same
robot, mismatch and trajectory through :func:`gpcbench.simulate_experiment` (no files) and checks the relations
DESIGN.md lists:

* absolute GPC keeps a visible steady-state offset under a static mismatch;
* incremental GPC removes it (at least 10x smaller and below 0.01 mm);
* incremental GPC tracks with a much smaller peak error than per-drive PSD;
* GPC produces no internal (fighting) force, PSD does once the drive measurements disagree.

Thresholds: the encoder resolution is 1.67 um, so a steady-state error below 0.01 mm is six
counts; "clearly above zero" for the absolute offset is 0.05 mm (30 counts); "much smaller" is a
factor 2 on the peak error (the measured factor is 3-4 on every case below).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from gpcbench import load_config, simulate_experiment

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper"


def run_metrics(name: str, overrides: list[str]) -> dict:
    """Metrics of one paper config with overrides, through the library loop."""
    return simulate_experiment(load_config(PAPER / f"{name}.yaml", overrides)).metrics


CASES = {
    "paper": [],
    "horizontal-external-force": ["robot.configuration=horizontal", "plant.gravity_model_error=0",
                                  "plant.external_force=[5, -5, 0.2]"],
    "circle": ["trajectory.type=circle"],
    "line": ["trajectory={type: line}"],
    "payload-instead-of-gravity-error": ["plant.gravity_model_error=0", "plant.payload_mass=0.5"],
    "constant-external-force": ["plant.external_force=[3, -4, 0.2]"],
    "horizon-20": ["controller.prediction_horizon=20", "controller.control_horizon=19"],
    "fast-s": ["trajectory.duration=1.5"],
}


def _case_overrides(controller: str, case: str) -> list[str]:
    overrides = CASES[case]
    if controller == "psd":
        return [o for o in overrides if not o.startswith("controller.")]
    if controller == "absolute" and case == "horizon-20":
        return ["controller.prediction_horizon=20", "controller.control_horizon=20"]
    return overrides


@pytest.fixture(scope="module")
def results() -> dict:
    return {}


def _get(results: dict, controller: str, case: str) -> dict:
    key = (controller, case)
    if key not in results:
        results[key] = run_metrics(controller, _case_overrides(controller, case))
    return results[key]


@pytest.mark.parametrize("case", sorted(CASES))
def test_paper_relations_hold(results: dict, case: str) -> None:
    absolute = _get(results, "absolute", case)
    incremental = _get(results, "incremental", case)
    psd = _get(results, "psd", case)
    for m in (absolute, incremental, psd):
        assert m["status"] == "completed", m["stop_reason"]
    ss_abs = absolute["tracking"]["steady_state_position_mm"]
    ss_inc = incremental["tracking"]["steady_state_position_mm"]
    assert ss_abs > 0.05, f"absolute GPC should keep an offset, got {ss_abs:.4f} mm"
    assert ss_inc < 0.01, f"incremental GPC should be offset-free, got {ss_inc:.4f} mm"
    assert ss_inc * 10 <= ss_abs
    assert incremental["tracking"]["position_max_mm"] < 0.5 * psd["tracking"]["position_max_mm"]
    for m in (absolute, incremental):
        assert m["effort"]["internal_force_rms_N"] < 0.05
        assert m["effort"]["saturated_steps"] == 0


def test_absolute_gpc_beats_psd_when_the_motion_is_fast(results: dict) -> None:
    """On the slow S the absolute GPC's peak is its static offset; on a fast S dynamics dominate."""
    absolute = _get(results, "absolute", "fast-s")
    psd = _get(results, "psd", "fast-s")
    assert absolute["tracking"]["position_max_mm"] < 0.6 * psd["tracking"]["position_max_mm"]


def test_psd_drives_fight_under_encoder_offset_gpc_does_not() -> None:
    offset = ["plant.encoders.zero_offsets=[5e-4, 0, 0, 0]"]
    psd_clean = run_metrics("psd", [])
    psd_offset = run_metrics("psd", offset)
    gpc_offset = run_metrics("incremental", offset)
    assert psd_clean["effort"]["internal_force_rms_N"] < 0.1
    # The inconsistent measurement cannot be met by all four loops: their integrators ramp.
    assert psd_offset["effort"]["internal_force_rms_N"] > 10.0
    assert gpc_offset["effort"]["internal_force_rms_N"] < 0.05
    # Both see the same (unobservable) pose bias from the mis-calibrated encoder.
    assert gpc_offset["tracking"]["steady_state_position_mm"] == pytest.approx(
        psd_offset["tracking"]["steady_state_position_mm"], rel=0.2)


def test_absolute_offset_shrinks_with_the_input_weight() -> None:
    offsets = [run_metrics("absolute", [f"controller.input_weight={w}"])["tracking"]["steady_state_position_mm"]
               for w in (1e-4, 5e-5, 3e-5)]
    assert offsets[0] > offsets[1] > offsets[2] > 0.05
