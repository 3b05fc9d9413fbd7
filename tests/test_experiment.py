"""`gpcbench run` end to end: run directory, metrics.json, meta.json, run.mcap contents, determinism."""

from __future__ import annotations

import json
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from support.runlog import messages_without_timing
from typer.testing import CliRunner

from gpcbench.cli import app
from gpcbench.config import default_config, load_config
from gpcbench.experiment import run_experiment
from gpcbench.log import read_run
from gpcbench.tools.check_mcap import check_mcap

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "configs" / "paper"
JS = ROOT / "tests" / "js"
runner = CliRunner()

METRICS_SCHEMA = {
    "status", "stop_reason", "controller", "steps", "sample_time_s", "tracking", "effort", "constraints",
    "timing", "stability", "health", "warnings", "observer",
}
GROUPS = {
    "tracking": {"position_rms_mm", "position_max_mm", "rotation_rms_mrad", "rotation_max_mrad",
                 "steady_state_position_mm", "steady_state_rotation_mrad"},
    "effort": {"drive_force_rms_N", "drive_force_max_N", "internal_force_rms_N", "saturated_steps"},
    "constraints": {"active_steps", "max_violation_N", "max_rate_violation_N_per_s", "solver_iterations_max"},
    "timing": {"controller_step_median_us", "controller_step_p95_us", "controller_step_max_us",
               "deadline_misses", "wall_time_s", "realtime_factor"},
    "stability": {"spectral_radius", "gain_margin_dB", "phase_margin_deg", "disk_margin", "delay_margin_ms"},
    "health": {"saturated_fraction", "limit_cycle_amplitude_mm", "oscillation_frequency_Hz",
               "estimate_error_rms_mm", "warning_count"},
    "observer": {"type", "poles_abs_max", "step_settling_ms", "step_overshoot_pct"},
}
TOPICS = ["/reference", "/state", "/measurement", "/estimate", "/control/drive_force", "/tracking/error",
          "/controller/stats", "/log", "/tf", "/robot/scene"]
SHORT = ["trajectory={type: point, duration: 0.6, hold: 0.6}", "simulation.steady_state_window=0.2",
         "simulation.settle_time=0.2"]


@pytest.fixture(scope="module")
def default_run(tmp_path_factory) -> Path:
    """The built-in default experiment run through the CLI, as a user types it."""
    out = tmp_path_factory.mktemp("runs")
    res = runner.invoke(app, ["run", "--out", str(out), "--no-report"])
    assert res.exit_code == 0, res.output
    dirs = [p for p in out.iterdir()]
    assert len(dirs) == 1, dirs
    assert "run directory:" in res.stdout and str(dirs[0]) in res.stdout
    return dirs[0]


def test_run_directory_layout(default_run: Path) -> None:
    assert default_run.name.split("_")[1] == "paper-incremental"
    stamp, _, hash8 = default_run.name.split("_")
    assert len(stamp) == 15 and len(hash8) == 8
    for name in ("config.yaml", "meta.json", "run.mcap", "metrics.json"):
        assert (default_run / name).is_file(), name
    assert not any(p.name.startswith(".incomplete") for p in default_run.parent.iterdir())
    # the resolved config reproduces the run's config
    assert load_config(default_run / "config.yaml") == default_config()


def test_metrics_json_has_exactly_the_design_schema(default_run: Path) -> None:
    m = json.loads((default_run / "metrics.json").read_text())
    assert set(m) == METRICS_SCHEMA
    for group, keys in GROUPS.items():
        assert set(m[group]) == keys
    assert m["status"] == "completed" and m["stop_reason"] is None
    assert m["controller"] == "gpc-incremental"
    assert m["steps"] == 300 and m["sample_time_s"] == 0.02
    assert m["tracking"]["steady_state_position_mm"] < 0.01
    # a plain gpcbench run does not analyse the loop (--analyze does): no margins, and no warning
    assert set(m["stability"].values()) == {None}
    assert m["warnings"] == [] and m["health"]["warning_count"] == 0


def test_meta_json_records_provenance(default_run: Path) -> None:
    meta = json.loads((default_run / "meta.json").read_text())
    for key in ("gpcbench_version", "git", "seed", "argv", "python", "packages", "started_utc",
                "finished_utc", "status", "config_sha256"):
        assert key in meta, key
    assert set(meta["git"]) == {"commit", "dirty"}
    assert meta["status"] == "completed"
    assert meta["packages"]["numpy"]
    assert meta["config_sha256"].startswith(default_run.name.split("_")[2])


def test_run_mcap_passes_the_python_checker_and_has_every_topic(default_run: Path) -> None:
    path = default_run / "run.mcap"
    assert check_mcap(path, expect_topics=TOPICS) == []
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        topics = {ch.topic: ch for ch in summary.channels.values()}
        assert set(TOPICS) <= set(topics)
        schemas = {summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
        assert {"foxglove.FrameTransform", "foxglove.SceneUpdate", "foxglove.Log"} <= schemas
        assert all(ch.message_encoding == "json" for ch in summary.channels.values())
        counts = summary.statistics.channel_message_counts
        for topic in ("/state", "/reference", "/tf"):
            assert counts[topics[topic].id] == 300
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["gpcbench.run"]["controller"] == "gpc-incremental"
        attachments = {a.name: a.data for a in reader.iter_attachments()}
        assert b"prediction_horizon: 10" in attachments["config.yaml"]
        # log_time comes from the integer step: exactly the wall-clock start + k * 20 ms
        start = json.loads((default_run / "meta.json").read_text())["log_time_start_ns"]
        assert meta["gpcbench.run"]["log_time_start_ns"] == str(start)
        assert abs(start * 1e-9 - time.time()) < 3600  # this run's start, not 1970
        times = [m.log_time for _, ch, m in reader.iter_messages(topics=["/state"])]
        assert times == [start + k * 20_000_000 for k in range(300)]


@pytest.mark.node
def test_run_mcap_passes_the_typescript_reader(default_run: Path) -> None:
    if shutil.which("node") is None or not (JS / "node_modules").is_dir():
        pytest.skip("node or tests/js/node_modules missing (run `make js`)")
    res = subprocess.run(["node", str(JS / "validate.mjs"), str(default_run / "run.mcap"), "--json"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    summary = json.loads(res.stdout)
    assert summary["ok"] and summary["errors"] == []
    assert summary["channels"]["/state"] == 300


def test_round_trip_matches_the_simulated_arrays(tmp_path: Path) -> None:
    records = []
    cfg = load_config(PAPER / "absolute.yaml", SHORT)
    res = run_experiment(cfg, tmp_path, progress=records.append, report=False)
    assert res.status == "completed"
    data = read_run(res.run_dir / "run.mcap")
    state = data.topics["/state"]
    np.testing.assert_array_equal(state["x"], [r.y[0] for r in records])
    np.testing.assert_array_equal(state["psi"], [r.y[2] for r in records])
    np.testing.assert_array_equal(state["q"], np.array([r.q for r in records]))
    force = data.topics["/control/drive_force"]
    np.testing.assert_array_equal(force["applied"], np.array([r.applied for r in records]))
    np.testing.assert_array_equal(force["commanded"], np.array([r.commanded for r in records]))
    est = data.topics["/estimate"]
    np.testing.assert_array_equal(est["alpha"], [r.x_hat[8] for r in records])
    stats = data.topics["/controller/stats"]
    np.testing.assert_array_equal(stats["cost"], [r.cost for r in records])
    err = data.topics["/tracking/error"]
    expected = np.array([np.hypot(*(r.ref - r.y)[:2]) for r in records])
    np.testing.assert_allclose(err["position"], expected, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(data.topics["/reference"]["t"], [r.t for r in records])


def test_same_config_and_seed_give_identical_results(tmp_path: Path) -> None:
    overrides = SHORT + ["plant.encoders.noise=0.5"]
    cfg = load_config(PAPER / "incremental.yaml", overrides)
    # --log-time sim: the files of two runs differ only in what the controller's clock measured
    a = run_experiment(cfg, tmp_path / "a", report=False, log_time="sim")
    b = run_experiment(cfg, tmp_path / "b", report=False, log_time="sim")
    ma, mb = (json.loads((r.run_dir / "metrics.json").read_text()) for r in (a, b))
    ma.pop("timing"), mb.pop("timing")
    assert ma == mb
    assert messages_without_timing(a.run_dir / "run.mcap") == messages_without_timing(b.run_dir / "run.mcap")
    c = run_experiment(load_config(PAPER / "incremental.yaml", overrides + ["simulation.seed=7"]), tmp_path / "c",
                       report=False)
    mc = json.loads((c.run_dir / "metrics.json").read_text())
    mc.pop("timing")
    assert mc != ma  # the noise depends on the seed


def test_safety_stop_exits_1_and_keeps_the_artefacts(tmp_path: Path) -> None:
    res = runner.invoke(app, ["run", str(PAPER / "psd.yaml"), "--out", str(tmp_path), "--no-report", "-q",
                              "--set", "simulation.safety.max_tracking_error=1e-5",
                              "--set", "simulation.settle_time=0"])
    assert res.exit_code == 1, res.output
    assert "safety_stop" in res.stdout and "diverging" in res.stdout
    run_dir = next(tmp_path.iterdir())
    m = json.loads((run_dir / "metrics.json").read_text())
    assert m["status"] == "safety_stop" and "position error" in m["stop_reason"]
    assert 0 < m["steps"] < 300
    assert check_mcap(run_dir / "run.mcap") == []
    events = read_run(run_dir / "run.mcap").events
    assert any("safety_stop" in e["message"] for e in events)


def test_two_runs_into_the_same_out_never_clobber(tmp_path: Path) -> None:
    cfg = load_config(PAPER / "absolute.yaml", SHORT)
    a = run_experiment(cfg, tmp_path, report=False)
    b = run_experiment(cfg, tmp_path, report=False)
    assert a.run_dir != b.run_dir and a.run_dir.exists() and b.run_dir.exists()


def test_set_and_name_on_the_command_line(tmp_path: Path) -> None:
    args = ["run", str(PAPER / "absolute.yaml"), "--out", str(tmp_path), "--no-report", "-q", "--name", "my-run"]
    for item in SHORT + ["controller.prediction_horizon=15"]:
        args += ["--set", item]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    run_dir = next(tmp_path.iterdir())
    assert "_my-run_" in run_dir.name
    assert "prediction_horizon: 15" in (run_dir / "config.yaml").read_text()


def test_the_report_drawn_at_the_end_of_a_run_knows_how_the_run_ended(tmp_path: Path) -> None:
    # The figures are drawn from the run directory before it is renamed; they must see its
    # metrics.json (a report drawn without it titles the run "UNKNOWN").
    import gpcbench

    cfg = gpcbench.load_config({"trajectory": {"type": "point", "duration": 0.4, "hold": 0.2},
                                "simulation": {"steady_state_window": 0.1, "settle_time": 0.1}})
    res = run_experiment(cfg, tmp_path, report=True)
    report_md = (res.run_dir / "figures" / "report.md").read_text(encoding="utf-8")
    assert res.status == "completed"
    assert "status **completed**" in report_md and "unknown" not in report_md.lower()
    assert (res.run_dir / "figures" / "overview.png").stat().st_size > 10_000
