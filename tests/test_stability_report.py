"""Issue 14.3 on the surface: the Bode/Nyquist figure of the broken loop; the delay margin against the simulation."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from support.figures import text_outside
from typer.testing import CliRunner

import gpcbench
from gpcbench.analysis import analyze_loop
from gpcbench.cli import app
from gpcbench.control.margins import loop_response
from gpcbench.errors import RunLogError
from gpcbench.report import build_figures, load_run, write_report
from gpcbench.report.stability import LoopCurve, stability_figure

PAPER = "configs/paper/{}.yaml"
GOLDEN = Path(__file__).parent / "data" / "golden-run"


@pytest.fixture(scope="module")
def incremental():
    return analyze_loop(gpcbench.load_config(PAPER.format("incremental")))


def test_the_record_round_trips_through_json_and_gives_the_same_response(incremental) -> None:
    record = json.loads(json.dumps(incremental.record(), allow_nan=False))
    curve = LoopCurve("inc", record)
    direct = loop_response(incremental.plant, incremental.controller, incremental.dt, lowest=1e-2)
    np.testing.assert_allclose(curve.response.eigenvalues, direct.eigenvalues, rtol=1e-12, atol=1e-14)
    assert curve.stability["delay_margin_ms"] == pytest.approx(incremental.metrics()["delay_margin_ms"])


def test_the_response_agrees_with_the_margins(incremental) -> None:
    # where each loop-at-a-time transfer crosses 0 dB, its phase distance to -180 deg is at
    # least the reported (smallest) phase margin, and one of them attains it
    r = loop_response(incremental.plant, incremental.controller, incremental.dt, n=20000)
    pms = []
    for values in r.loop_at_a_time:
        i = np.flatnonzero(np.diff(np.sign(np.abs(values) - 1.0)) != 0)
        pms += [180.0 - abs(np.degrees(np.angle(values[j]))) for j in i]
    assert min(pms) == pytest.approx(incremental.margins.phase_margin_deg, abs=0.1)
    # the characteristic loci at the Nyquist end are inside the unit circle (the loop rolls off)
    assert np.all(np.abs(r.eigenvalues[-1]) < 1.0)


def test_the_stability_figure_draws_every_drive_and_locus(incremental) -> None:
    fig = stability_figure([LoopCurve("inc", incremental.record())], "inc")
    axes = {ax.get_label(): ax for ax in fig.axes}
    assert {"bode_magnitude", "bode_phase", "nyquist"} <= set(axes)
    curves = [ln for ln in axes["bode_magnitude"].get_lines() if len(ln.get_xdata()) > 2]
    assert len(curves) == 4
    loci = [ln for ln in axes["nyquist"].get_lines() if len(ln.get_xdata()) > 50 and ln.get_label().startswith("λ")]
    assert len(loci) == 4
    assert "delay margin 3." in fig.get_suptitle() or "delay margin" in fig.get_suptitle()
    assert "[dB]" in axes["bode_magnitude"].get_ylabel() and "[deg]" in axes["bode_phase"].get_ylabel()


def test_an_analysed_run_gets_the_stability_figure_in_its_report(incremental, tmp_path) -> None:
    run_dir = tmp_path / "run"
    shutil.copytree(GOLDEN, run_dir)
    (run_dir / "loop.json").write_text(json.dumps(incremental.record()), encoding="utf-8")
    report = write_report([run_dir], out=tmp_path / "fig")
    assert [p.name for p in report.figures["stability"]] == ["stability.png"]
    assert "stability.png" in report.index.read_text(encoding="utf-8")
    runs = [load_run(run_dir), load_run(GOLDEN)]
    figs = build_figures(runs)
    assert "stability" in figs and not text_outside(figs["stability"])
    assert "stability" not in build_figures([load_run(GOLDEN)])
    (run_dir / "loop.json").write_text('{"dt": 0.02}', encoding="utf-8")
    with pytest.raises(RunLogError, match="loop.json is not a loop record"):
        build_figures([load_run(run_dir)])


def test_cli_analyze_draws_the_figure(tmp_path) -> None:
    runner = CliRunner()
    out = tmp_path / "loop.svg"
    res = runner.invoke(app, ["analyze", PAPER.format("incremental"), "--figure", str(out)])
    assert res.exit_code == 0, res.output
    assert out.is_file() and out.read_text(encoding="utf-8").lstrip().startswith("<?xml")
    res = runner.invoke(app, ["analyze", PAPER.format("incremental"), "--figure", str(tmp_path / "x.txt")])
    assert res.exit_code == 2 and "--figure" in res.stderr and not (tmp_path / "x.txt").exists()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["absolute", "incremental"])
def test_the_delay_margin_predicts_the_simulation(name) -> None:
    # Issue 14 acceptance: a drive lag of 0.8x the delay margin runs without warnings, 1.3x shows
    # the oscillation warning. The simulation has no pure transport delay; the drives' current lag
    # (a first-order lag of time constant plant.current_lag) is the delay a real drive adds.
    cfg = gpcbench.load_config(PAPER.format(name))
    margin_s = analyze_loop(cfg).margins.delay_margin_s
    assert 0 < margin_s < cfg.simulation.sample_time
    quiet, loud = (gpcbench.simulate_experiment(gpcbench.replace(cfg, **{"plant.current_lag": f * margin_s}))
                   for f in (0.8, 1.3))
    assert quiet.status == "completed" and quiet.metrics["warnings"] == []
    assert any(w.startswith("oscillation:") for w in loud.metrics["warnings"]), loud.metrics["warnings"]
