"""Sweeps: expansion, sharding, merge, resume, failures, executors, gates, bad input, figures."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from gpcbench.cli import app
from gpcbench.errors import ConfigError
from gpcbench.metrics import METRIC_KEYS
from gpcbench.sweep import (
    comparable,
    load_sweep,
    merge_sweeps,
    parse_condition,
    parse_shard,
    run_sweep,
    select_shard,
    sweep_from_dict,
    variant_name,
)
from gpcbench.sweep.gates import evaluate_gates

ROOT = Path(__file__).resolve().parents[1]
INCREMENTAL = str(ROOT / "configs/paper/incremental.yaml")
runner = CliRunner()

#: 0.4 s simulated runs (20 samples): a variant takes ~0.1 s.
SHORT = {
    "trajectory": {"type": "point", "duration": 0.2, "hold": 0.2},
    "simulation.steady_state_window": 0.1,
    "controller.control_horizon": None,
    "controller.insensitivity_horizon": 0,
}


def sweep_dict(**extra) -> dict:
    data = {"name": "t", "base": INCREMENTAL, "set": dict(SHORT),
            "grid": {"controller.variant": ["absolute", "incremental"],
                     "controller.prediction_horizon": [8, 12]},
            "seeds": [0, 1],
            "gates": ["tracking.position_max_mm < 100",
                      {"when": {"controller.variant": "incremental"}, "check": "tracking.position_max_mm < 50"}]}
    data.update(extra)
    return data


def write_sweep(tmp_path: Path, data: dict | str, name: str = "sweep.yaml") -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False), "utf-8")
    return path


def one_line_error(res) -> str:
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, res.stderr
    assert "Traceback" not in res.output
    return lines[0]


# ------------------------------------------------------------------ expansion
def test_grid_zip_and_seed_expansion() -> None:
    plan = sweep_from_dict(sweep_dict(
        grid={"controller.variant": ["absolute", "incremental"]},
        zip={"controller.prediction_horizon": [8, 12, 16], "controller.input_weight": [1e-5, 2e-5, 3e-5]},
        seeds=[3, 4]))
    assert len(plan.variants) == 2 * 3 * 2
    assert plan.fields == ("controller.variant", "controller.prediction_horizon",
                           "controller.input_weight", "simulation.seed")
    v = plan.variants[5]  # absolute, third zip entry, second seed: seeds innermost, grid outermost
    assert v.overrides == {"controller.variant": "absolute", "controller.prediction_horizon": 16,
                           "controller.input_weight": 3e-5, "simulation.seed": 4}
    assert v.name == "005_variant=absolute_N=16_lambda_u=3e-05_seed=4"
    c = v.config
    assert (c.controller.variant, c.controller.prediction_horizon, c.controller.input_weight) == (
        "absolute", 16, 3e-5)
    assert c.simulation.seed == 4 and c.trajectory.type == "point" and c.controller.nu == 16
    assert plan.variants[6].overrides["controller.variant"] == "incremental"
    assert [x.index for x in plan.variants] == list(range(12))
    # the gate's `when` is matched against each variant's resolved config
    assert plan.gate_variants[0] == tuple(range(12))
    assert plan.gate_variants[1] == tuple(range(6, 12))


def test_inline_base_and_no_sweep_fields() -> None:
    plan = sweep_from_dict({"base": {"name": "inline", **{"trajectory": SHORT["trajectory"]}},
                            "set": {"simulation.steady_state_window": 0.1}}, default_name="single")
    assert plan.name == "single" and len(plan.variants) == 1
    assert plan.variants[0].name == "000_base" and plan.varied_fields == ()


def test_variant_names_are_safe_unique_and_bounded() -> None:
    long = {"plant.external_force": [1.0, 2.0, 3.0], "name": "a/b c*" + "x" * 200}
    name = variant_name(7, long)
    assert re.fullmatch(r"[A-Za-z0-9._=+-]+", name) and len(name) <= 64 and name.startswith("007_")
    assert variant_name(7, {**long, "name": "a/b c*" + "x" * 199}) != name
    assert variant_name(1, {"controller.prediction_horizon": 20, "simulation.seed": 1}) == "001_N=20_seed=1"
    # the shipped sweep: short, readable, unique; sweep.json keeps the full fields and values
    plan = load_sweep(ROOT / "configs/sweeps/paper-horizons.yaml")
    names = [v.name for v in plan.variants]
    assert names[1] == "001_variant=absolute_N=10_lambda_u=0.0001" and max(map(len, names)) <= 44  # was 93
    assert len(set(names)) == len(names)
    assert plan.manifest()["variants"][1]["overrides"] == {
        "controller.variant": "absolute", "controller.prediction_horizon": 10, "controller.input_weight": 1e-4}


@pytest.mark.parametrize("n", [1, 2, 3, 4, 7])
def test_shards_partition_the_variants(n: int) -> None:
    plan = sweep_from_dict(sweep_dict(seeds=[0, 1, 2]))
    shards = [select_shard(plan.variants, (i, n)) for i in range(1, n + 1)]
    indices = [v.index for shard in shards for v in shard]
    assert sorted(indices) == list(range(len(plan.variants)))
    assert len(indices) == len(set(indices))
    assert all(v.index % n == i for i, shard in enumerate(shards) for v in shard)


# ------------------------------------------------------------------ gate conditions
@pytest.mark.parametrize("text, metric, op, threshold", [
    ("tracking.steady_state_position_mm < 0.01", "tracking.steady_state_position_mm", "<", 0.01),
    ("effort.saturated_steps==0", "effort.saturated_steps", "==", 0.0),
    ("  timing.realtime_factor >= 1e-2 ", "timing.realtime_factor", ">=", 0.01),
    ("steps != -3", "steps", "!=", -3.0),
    ("tracking.position_max_mm <= .5", "tracking.position_max_mm", "<=", 0.5),
    ("effort.drive_force_max_N > 1.5E+2", "effort.drive_force_max_N", ">", 150.0),
])
def test_conditions_parse(text: str, metric: str, op: str, threshold: float) -> None:
    assert parse_condition(text) == (metric, op, threshold)


@pytest.mark.parametrize("text", [
    "tracking.position_max_mm < ", "tracking.position_max_mm 5", "tracking.position_max_mm =< 5",
    "__import__('os').system('true') < 1", "tracking.position_max_mm < 5 or 1", "5 > steps",
    "tracking.position_max_mm < inf",
])
def test_malformed_conditions_are_refused(text: str) -> None:
    with pytest.raises(ValueError):
        parse_condition(text)


def test_gate_evaluation_counts_worst_and_missing() -> None:
    rows = [{"index": i, "name": f"v{i}", "tracking.position_max_mm": v} for i, v in enumerate([1.0, 3.0, None])]
    gates = [{"label": "g", "check": "tracking.position_max_mm < 2", "when": {}, "variants": [0, 1, 2]},
             {"label": "h", "check": "tracking.position_max_mm > 0.5", "when": {}, "variants": [0]},
             {"label": "k", "check": "tracking.position_max_mm > 0.5", "when": {}, "variants": [7]}]
    g, h, k = evaluate_gates(gates, rows)
    assert (g["checked"], g["passed"], g["failed"], g["missing"], g["status"]) == (3, 1, 1, 1, "fail")
    assert (g["worst_value"], g["worst_variant"], g["worst_index"]) == (3.0, "v1", 1)
    assert g["failed_variants"] == ["v1", "v2"] and h["failed_variants"] == []
    from gpcbench.sweep.summary import gates_markdown

    text = gates_markdown("s", [g, h, k], [{**r, "status": "completed", "stop_reason": ""} for r in rows])
    assert "g failed in 2: `v1`, `v2`" in text and "h failed in" not in text
    assert h["status"] == "pass" and h["worst_value"] == 1.0
    assert k["status"] == "n/a" and k["checked"] == 0


# ------------------------------------------------------------------ bad input: exit 2, one line
BAD_SWEEPS = {
    "unknown-grid-field": (sweep_dict(grid={"controller.prediction_horizonn": [5]}),
                           "controller.prediction_horizonn: unknown key"),
    "invalid-grid-value": (sweep_dict(grid={"controller.prediction_horizon": [10, 0]}),
                           "controller.prediction_horizon=0"),
    "empty-list": (sweep_dict(grid={"controller.prediction_horizon": []}),
                   "controller.prediction_horizon': empty list; give at least one value"),
    "unknown-metric": (sweep_dict(gates=["tracking.nope_mm < 1"]), "unknown metric 'tracking.nope_mm'"),
    "malformed-condition": (sweep_dict(gates=[{"check": "tracking.position_max_mm << 1"}]),
                            "expected '<metric> <op> <number>'"),
    "unequal-zip": (sweep_dict(zip={"controller.prediction_horizon": [8, 9],
                                    "controller.input_weight": [1e-5]}), "same length"),
    "unknown-top-key": ({**sweep_dict(), "grids": {}}, "grids: unknown key"),
    "unknown-gate-key": (sweep_dict(gates=[{"check": "steps > 1", "if": {}}]), "gates.0.if: unknown key"),
    "when-unknown-field": (sweep_dict(gates=[{"when": {"controller.nope": 1}, "check": "steps > 1"}]),
                           "gates.0.when: controller.nope is not a config field"),
    "when-matches-nothing": (sweep_dict(gates=[{"when": {"controller.variant": "psd"}, "check": "steps > 1"}]),
                             "matches no variant"),
    "overlapping-fields": (sweep_dict(zip={"controller.variant": ["absolute"]}), "set the same field"),
    "seed-twice": (sweep_dict(grid={"simulation.seed": [1, 2]}), "set the same field"),
    "missing-base": ({"grid": {"controller.prediction_horizon": [5]}}, "base: required field missing"),
    "base-not-found": (sweep_dict(base="nope.yaml"), "nope.yaml: no such file"),
    "not-a-section": (sweep_dict(grid={"name.sub": [1]}), "name is not a section"),
}


@pytest.mark.parametrize("case", sorted(BAD_SWEEPS))
def test_bad_sweep_file_exits_2_naming_the_problem(tmp_path: Path, case: str) -> None:
    data, expected = BAD_SWEEPS[case]
    path = write_sweep(tmp_path, data)
    res = runner.invoke(app, ["sweep", str(path), "--out", str(tmp_path / "out")])
    assert res.exit_code == 2, res.output
    line = one_line_error(res)
    assert str(path) in line or "nope.yaml" in line
    assert expected in line
    assert not (tmp_path / "out").exists()


def test_invalid_variant_error_names_the_overrides(tmp_path: Path) -> None:
    path = write_sweep(tmp_path, sweep_dict(grid={"controller.prediction_horizon": [10, 4]},
                                            set={**SHORT, "controller.control_horizon": 6}))
    res = runner.invoke(app, ["sweep", str(path), "--dry-run"])
    line = one_line_error(res)
    assert f"{path}: variant 2 (controller.prediction_horizon=4 seed=0)" in line
    assert "control_horizon (6) must not exceed prediction_horizon (4)" in line


@pytest.mark.parametrize("args, expected", [
    (["--shard", "3/2"], "--shard 3/2: expected 1 <= i <= n"),
    (["--shard", "0/2"], "--shard 0/2"),
    (["--shard", "two"], "expected i/n"),
    (["--workers", "0"], "--workers 0"),
    (["--executor", "ray"], "--executor 'ray'"),
    (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler is only used with --executor dask"),
])
def test_bad_options_exit_2(tmp_path: Path, args: list[str], expected: str) -> None:
    path = write_sweep(tmp_path, sweep_dict())
    res = runner.invoke(app, ["sweep", str(path), "--out", str(tmp_path / "out"), *args])
    assert res.exit_code == 2
    assert expected in one_line_error(res)


def test_unparseable_and_missing_sweep_files(tmp_path: Path) -> None:
    res = runner.invoke(app, ["sweep", str(tmp_path / "none.yaml")])
    assert res.exit_code == 2 and "no such file" in one_line_error(res)
    path = write_sweep(tmp_path, "grid: [\n")
    res = runner.invoke(app, ["sweep", "run", str(path)])
    assert res.exit_code == 2 and "YAML syntax error" in one_line_error(res)


def test_dry_run_lists_variants_and_runs_nothing(tmp_path: Path) -> None:
    path = write_sweep(tmp_path, sweep_dict())
    res = runner.invoke(app, ["sweep", str(path), "--dry-run", "--shard", "2/3", "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    assert "sweep t: 8 variants (shard 2/3: 3)" in res.stdout
    lines = [line.split() for line in res.stdout.splitlines() if re.match(r"^\s+\d+ ", line)]
    assert [int(parts[0]) for parts in lines] == [1, 4, 7]
    assert lines[0][1] == "001_variant=absolute_N=8_seed=1"
    assert lines[0][2:] == ["controller.variant=absolute", "controller.prediction_horizon=8", "seed=1"]
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------ running
def test_sweep_cli_writes_summary_gates_and_figures(tmp_path: Path) -> None:
    path = write_sweep(tmp_path, sweep_dict())
    out = tmp_path / "out"
    res = runner.invoke(app, ["sweep", str(path), "--out", str(out), "--workers", "2"])
    assert res.exit_code == 0, res.output
    assert "gates passed" in res.stdout and "PASS" in res.stdout
    summary = json.loads((out / "summary.json").read_text())
    rows = summary["rows"]
    assert summary["passed"] and len(rows) == 8
    assert [r["index"] for r in rows] == list(range(8))
    for r in rows:
        assert r["status"] == "completed" and r["steps"] == 20
        assert set(METRIC_KEYS) <= set(r)
        run_dir = out / r["run_dir"]
        assert run_dir.name == r["name"] and (run_dir / "run.mcap").is_file()
        assert json.loads((run_dir / "metrics.json").read_text())["status"] == "completed"
    header = (out / "summary.csv").read_text().splitlines()[0].split(",")
    assert header[:6] == ["index", "name", "overrides", "controller.variant",
                          "controller.prediction_horizon", "simulation.seed"]
    assert header[-len(METRIC_KEYS):] == list(METRIC_KEYS)
    gates = json.loads((out / "gates.json").read_text())
    assert gates["passed"] and [g["checked"] for g in gates["gates"]] == [8, 4]
    gates_md = (out / "gates.md").read_text()
    condition = "tracking.position_max_mm < 50 when controller.variant=incremental"
    assert f"| {condition} | `{condition}` | 4 | PASS |" in gates_md
    figures = sorted(p.name for p in (out / "figures").iterdir())
    # one gated metric against each swept field (seeds change nothing here, but they are swept)
    assert len(figures) == 3 and "tracking.position_max_mm-vs-controller.prediction_horizon.png" in figures
    # an existing sweep directory is not overwritten without --resume
    res = runner.invoke(app, ["sweep", str(path), "--out", str(out)])
    assert res.exit_code == 2 and "pass --resume" in one_line_error(res)


def test_failing_gate_exits_1(tmp_path: Path) -> None:
    path = write_sweep(tmp_path, sweep_dict(seeds=None, gates=[
        {"name": "impossible", "when": {"controller.variant": "incremental"},
         "check": "tracking.steady_state_position_mm < 1e-9"}]))
    res = runner.invoke(app, ["sweep", str(path), "--out", str(tmp_path / "o"), "--workers", "2", "-q"])
    assert res.exit_code == 1, res.output
    assert "FAIL (2 failed)" in res.stdout and "gates FAILED" in res.stdout
    gate = json.loads((tmp_path / "o/gates.json").read_text())["gates"][0]
    assert gate["status"] == "fail" and gate["worst_index"] in (2, 3)


def test_non_completed_variant_is_recorded_and_the_rest_complete(tmp_path: Path) -> None:
    # A tracking-error limit of 1 um stops the run at once (safety_stop), in a worker process.
    path = write_sweep(tmp_path, sweep_dict(seeds=None, gates=[],
                                            grid={"simulation.safety.max_tracking_error": [0.05, 1e-6, 0.05]}))
    out = tmp_path / "o"
    res = runner.invoke(app, ["sweep", str(path), "--out", str(out), "--workers", "2"])
    assert res.exit_code == 1, res.output
    rows = json.loads((out / "summary.json").read_text())["rows"]
    assert [r["status"] for r in rows] == ["completed", "safety_stop", "completed"]
    assert rows[1]["stop_reason"] and "variant 001_max_tracking_error=1e-06" in res.stdout


def test_variant_that_raises_is_failed_and_never_stops_the_others(tmp_path: Path, monkeypatch) -> None:
    import gpcbench.sweep.variant as variant

    real = variant.run_experiment

    def flaky(cfg, out, **kw):
        if cfg.controller.prediction_horizon == 12 and cfg.controller.variant == "absolute":
            raise RuntimeError("injected failure")
        return real(cfg, out, **kw)

    monkeypatch.setattr(variant, "run_experiment", flaky)
    res = run_sweep(sweep_from_dict(sweep_dict(seeds=None)), tmp_path / "o", executor="serial")
    status = {r["index"]: (r["status"], r["stop_reason"]) for r in res.rows}
    assert status[1] == ("failed", "RuntimeError: injected failure")
    assert all(s == "completed" for i, (s, _) in status.items() if i != 1)
    assert res.exit_code == 1 and res.rows[1]["run_dir"] is None
    assert [r["index"] for r in res.failed_rows] == [1]
    # the gate on every variant cannot pass with a variant whose metrics are missing
    assert res.gates[0]["missing"] == 1 and res.gates[0]["status"] == "fail"


def test_shards_merge_to_the_unsharded_summary(tmp_path: Path) -> None:
    plan = sweep_from_dict(sweep_dict())
    full = run_sweep(plan, tmp_path / "full", workers=2)
    assert full.exit_code == 0 and len(full.rows) == 8
    shard_dirs = []
    for i in (1, 2, 3):
        part = run_sweep(plan, tmp_path / f"shard{i}", shard=f"{i}/3", executor="serial")
        assert [r["index"] for r in part.rows] == list(range(i - 1, 8, 3))
        shard_dirs.append(str(tmp_path / f"shard{i}"))
    res = runner.invoke(app, ["sweep", "merge", *shard_dirs, "--out", str(tmp_path / "merged")])
    assert res.exit_code == 0, res.output
    merged = json.loads((tmp_path / "merged/summary.json").read_text())["rows"]
    assert [comparable(r) for r in merged] == [comparable(r) for r in full.rows]
    assert all((tmp_path / "merged" / r["run_dir"] / "metrics.json").is_file() for r in merged)
    # a missing shard leaves its variants 'missing' and the merge fails
    partial = merge_sweeps(shard_dirs[:2], tmp_path / "partial")
    assert [r["index"] for r in partial.rows if r["status"] == "missing"] == [2, 5]
    assert partial.exit_code == 1


def test_merge_refuses_other_sweeps_and_non_sweep_dirs(tmp_path: Path) -> None:
    a = run_sweep(sweep_from_dict(sweep_dict(seeds=None, name="a")), tmp_path / "a", executor="serial")
    b = run_sweep(sweep_from_dict(sweep_dict(seeds=[5], name="a")), tmp_path / "b", executor="serial")
    res = runner.invoke(app, ["sweep", "merge", str(a.out), str(b.out), "--out", str(tmp_path / "m")])
    assert res.exit_code == 2 and "a different sweep" in one_line_error(res)
    res = runner.invoke(app, ["sweep", "merge", str(tmp_path), "--out", str(tmp_path / "m")])
    assert res.exit_code == 2 and "not a sweep directory" in one_line_error(res)


def test_resume_runs_only_the_missing_variants(tmp_path: Path) -> None:
    path = write_sweep(tmp_path, sweep_dict())
    out = tmp_path / "o"
    first = run_sweep(load_sweep(path), out, executor="serial")
    assert first.exit_code == 0
    runs = out / "runs"
    def started(row: dict) -> str:  # microsecond start time: tells a re-run from a kept run
        return json.loads((out / row["run_dir"] / "meta.json").read_text())["started_utc"]

    starts = {r["index"]: started(r) for r in first.rows}
    # Simulate a kill: two variants never finished, one ended interrupted, and a half-written run.
    shutil.rmtree(runs / first.rows[2]["name"])
    shutil.rmtree(runs / first.rows[6]["name"])
    metrics_path = runs / first.rows[5]["name"] / "metrics.json"
    metrics = json.loads(metrics_path.read_text())
    metrics_path.write_text(json.dumps({**metrics, "status": "interrupted"}))
    (runs / ".staging" / ".incomplete-abc").mkdir(parents=True)
    # a whole run a worker staged for a client that was killed before it renamed it into place
    shutil.copytree(runs / first.rows[0]["name"], runs / ".staging" / "20261215-000000_t-000_0123abcd")
    (out / "summary.json").unlink()

    res = runner.invoke(app, ["sweep", str(path), "--out", str(out), "--resume", "--workers", "2"])
    assert res.exit_code == 0, res.output
    assert "3 ran, 5 resumed" in res.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert [r["status"] for r in summary["rows"]] == ["completed"] * 8
    for r in summary["rows"]:
        assert (started(r) == starts[r["index"]]) == (r["index"] not in (2, 5, 6))
    assert not list((runs / ".staging").iterdir())
    # a changed sweep is not resumed into the same directory
    other = write_sweep(tmp_path, sweep_dict(seeds=[0, 1, 2]), "other.yaml")
    res = runner.invoke(app, ["sweep", str(other), "--out", str(out), "--resume"])
    assert res.exit_code == 2 and "holds a different sweep" in one_line_error(res)


def test_resume_after_the_sweep_process_is_killed(tmp_path: Path) -> None:
    import os
    import signal
    import subprocess
    import sys
    import time

    data = sweep_dict(seeds=None, gates=[], grid={"controller.prediction_horizon": [8, 9, 10, 11, 12, 13]})
    data["set"] = {**SHORT, "trajectory": {"type": "point", "duration": 0.5, "hold": 6.0}}
    path = write_sweep(tmp_path, data)
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "gpcbench.cli", "sweep", str(path), "--out", str(out), "--workers", "1", "-q"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            runs = out / "runs"
            if runs.is_dir() and sum(not p.name.startswith(".") for p in runs.iterdir()) >= 2:
                break
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep, its worker server and workers
        proc.wait()
    done = sorted(p.name for p in (out / "runs").iterdir() if not p.name.startswith("."))
    assert 2 <= len(done) < 6 and (out / ".sweep.lock").exists()

    res = run_sweep(load_sweep(path), out, workers=2, resume=True)
    assert sorted(res.skipped) == [int(name[:3]) for name in done]
    assert sorted(res.ran + res.skipped) == list(range(6))
    assert res.exit_code == 0 and not (out / ".sweep.lock").exists()


def test_dask_local_cluster_matches_the_process_pool(tmp_path: Path) -> None:
    plan = sweep_from_dict(sweep_dict(seeds=None))
    local = run_sweep(plan, tmp_path / "local", workers=2, executor="local")
    dask = run_sweep(plan, tmp_path / "dask", workers=2, executor="dask")
    assert dask.exit_code == 0 and local.exit_code == 0
    assert [comparable(r) for r in dask.rows] == [comparable(r) for r in local.rows]


def test_dask_sweep_runs_while_the_default_dashboard_port_is_taken(tmp_path: Path) -> None:
    # Two sweeps (or two test runs) side by side: the second LocalCluster must not need :8787.
    import socket

    holder = socket.socket()
    try:
        holder.bind(("0.0.0.0", 8787))
    except OSError:
        pass  # already taken by something else: the condition under test holds anyway
    holder.listen()
    try:
        res = run_sweep(sweep_from_dict(sweep_dict(seeds=None)), tmp_path / "dask", workers=1, executor="dask")
    finally:
        holder.close()
    assert res.exit_code == 0


def test_dask_scheduler_that_cannot_be_reached_is_bad_input(tmp_path: Path, monkeypatch) -> None:
    import gpcbench.sweep.execute as execute

    monkeypatch.setattr(execute, "CONNECT_TIMEOUT_S", 1.0)
    plan = sweep_from_dict(sweep_dict(seeds=None))
    with pytest.raises(ConfigError, match="--scheduler tcp://127.0.0.1:9: cannot connect"):
        run_sweep(plan, tmp_path / "o", executor="dask", scheduler="tcp://127.0.0.1:9")


def test_parse_shard() -> None:
    assert parse_shard("2/4") == (2, 4) and parse_shard(" 1 / 1 ") == (1, 1)
    for bad in ("3/2", "0/1", "1/0", "1-2", ""):
        with pytest.raises(ConfigError, match="--shard"):
            parse_shard(bad)


# ------------------------------------------------------------------ shipped sweep
def test_shipped_sweep_passes_its_gates(tmp_path: Path) -> None:
    plan = load_sweep(ROOT / "configs/sweeps/paper-horizons.yaml")
    assert len(plan.variants) == 12
    assert set(plan.varied_fields) == {"controller.variant", "controller.prediction_horizon",
                                       "controller.input_weight"}
    res = run_sweep(plan, tmp_path / "ph", workers=2)
    assert res.exit_code == 0, (res.gates, res.failed_rows)
    assert all(g["status"] == "pass" for g in res.gates)


# ------------------------------------------------------------------ figures
def test_sweep_figure_structure() -> None:
    from gpcbench.sweep.figures import metric_label, metric_unit, sweep_figure

    rows = [{"index": i, "name": f"v{i}", "controller.variant": var, "controller.prediction_horizon": n,
             "tracking.steady_state_position_mm": (1e-4 if var == "incremental" else 0.5) * n}
            for i, (var, n) in enumerate((v, n) for v in ("absolute", "incremental") for n in (10, 20, 30))]
    gates = [{"label": "g", "check": "tracking.steady_state_position_mm < 0.01",
              "when": {"controller.variant": "incremental"}}]
    fig = sweep_figure(rows, "tracking.steady_state_position_mm", "controller.prediction_horizon",
                       ["controller.variant", "controller.prediction_horizon"], gates, title="t")
    ax = fig.axes[0]
    assert ax.get_xlabel() == "controller.prediction_horizon"
    assert ax.get_ylabel() == "steady state position error [mm]"
    assert ax.get_yscale() == "log"  # values span 1e-3 .. 15 mm
    assert len(ax.get_lines()) == 3  # two series and the gate threshold
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [
        "absolute", "incremental", "gate < 0.01 (variant=incremental)"]
    fig = sweep_figure(rows, "tracking.steady_state_position_mm", "controller.variant",
                       ["controller.variant", "controller.prediction_horizon"])
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["absolute", "incremental"]
    assert (metric_unit("timing.controller_step_p95_us"), metric_unit("effort.drive_force_rms_N"),
            metric_unit("timing.wall_time_s"), metric_unit("tracking.rotation_max_mrad"),
            metric_unit("effort.saturated_steps")) == ("µs", "N", "s", "mrad", "samples")
    assert metric_label("effort.drive_force_max_N") == "drive force max [N]"


def test_sweep_figures_skip_flat_metrics_and_cross_out_stopped_variants(tmp_path: Path) -> None:
    from gpcbench.sweep.figures import sweep_figure, write_sweep_figures

    rows = [{"index": i, "name": f"v{i}", "status": "completed" if i != 2 else "safety_stop",
             "controller.prediction_horizon": n, "tracking.position_max_mm": 0.1 * (i + 1),
             "steps": 350, "effort.saturated_steps": 0}
            for i, n in enumerate((10, 20, 30))]
    manifest = {"varied_fields": ["controller.prediction_horizon"], "sweep": "s",
                "gates": [{"label": g, "check": f"{g} < 1e9", "when": {}}
                          for g in ("tracking.position_max_mm", "steps", "effort.saturated_steps")]}
    paths = write_sweep_figures(rows, manifest, tmp_path)
    assert [p.name for p in paths] == ["tracking.position_max_mm-vs-controller.prediction_horizon.png"]
    fig = sweep_figure(rows, "tracking.position_max_mm", "controller.prediction_horizon",
                       ["controller.prediction_horizon"])
    crosses = [ln for ln in fig.axes[0].get_lines() if ln.get_marker() == "x"]
    assert len(crosses) == 1 and list(crosses[0].get_xdata()) == [30.0]
    assert "safety_stop (1)" in [t.get_text() for t in fig.axes[0].get_legend().get_texts()]


def test_seeded_variants_equal_a_full_validation_and_bad_seeds_are_refused() -> None:
    # Seeds reuse their config's validation: the result must be what validating each one gives.
    from gpcbench.config.load import config_from_dict, set_field

    data = sweep_dict(seeds=[0, 5, 2**40])
    plan = sweep_from_dict(data)
    base = yaml.safe_load(Path(INCREMENTAL).read_text())
    for key, value in SHORT.items():
        set_field(base, key, value, "t")
    for v in plan.variants:
        raw = json.loads(json.dumps(base))
        for key, value in v.overrides.items():
            set_field(raw, key, value, "t")
        full = config_from_dict(raw, base_dir=ROOT / "configs/paper")
        assert v.config == full and v.config.sha256() == full.sha256()
    assert plan.gate_variants[1] == tuple(v.index for v in plan.variants
                                          if v.overrides["controller.variant"] == "incremental")
    for bad in (-1, 2**64):  # refused by the sweep file's seeds, or by the config's seed field
        with pytest.raises(ConfigError, match="seed"):
            sweep_from_dict(sweep_dict(seeds=[0, bad]))
