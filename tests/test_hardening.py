"""Regression tests of issue 15: hostile files, special files, names, merge confinement, caps, escapes.

Every case ends as exit 2 with one line naming the file (bad input), or as a valid run; none
hangs, reads without bound, writes outside --out or prints a traceback.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from gpcbench import load_config, run_experiment
from gpcbench.build import build_experiment
from gpcbench.cli import app
from gpcbench.errors import ConfigError
from gpcbench.simulate import simulate
from gpcbench.sweep import load_sweep, merge_sweeps, run_sweep

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "configs" / "paper"
SHORT = {"trajectory": {"type": "point", "duration": 0.2, "hold": 0.2}, "simulation.steady_state_window": 0.1}
runner = CliRunner()


def one_line(res) -> str:
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, res.stderr
    assert "Traceback" not in res.output
    return lines[0]


# ------------------------------------------------------------------ special files
def _special(tmp_path: Path, kind: str) -> Path:
    path = tmp_path / f"{kind}.yaml"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "directory":
        path.mkdir()
    elif kind == "dev-zero-link":
        path.symlink_to("/dev/zero")
    elif kind == "huge":
        with open(path, "wb") as fh:  # sparse: 2 GB that take no disk
            fh.truncate(2_000_000_000)
    return path


SPECIAL_KINDS = {"fifo": "FIFO", "directory": "directory", "dev-zero-link": "character device",
                 "huge": "limited to"}


@pytest.mark.parametrize("kind", sorted(SPECIAL_KINDS))
def test_special_file_as_config_is_one_line(tmp_path: Path, kind: str) -> None:
    path = _special(tmp_path, kind)
    res = runner.invoke(app, ["validate", str(path)])
    assert res.exit_code == 2
    line = one_line(res)
    assert str(path) in line and SPECIAL_KINDS[kind] in line


@pytest.mark.parametrize("target", ["/dev/zero", "fifo", "directory"])
def test_special_file_as_trajectory_csv_or_run_log(tmp_path: Path, target: str) -> None:
    path = Path(target) if target.startswith("/") else _special(tmp_path, target)
    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"trajectory: {{type: file, path: {path}}}\n")
    res = runner.invoke(app, ["validate", str(cfg)])
    assert res.exit_code == 2 and "trajectory.path" in one_line(res)
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "run.mcap").symlink_to(path)
    res = runner.invoke(app, ["report", str(run_dir)])
    assert res.exit_code == 2 and "run.mcap" in one_line(res)


def test_fifo_config_does_not_hang_the_cli(tmp_path: Path) -> None:
    path = _special(tmp_path, "fifo")
    proc = subprocess.run([sys.executable, "-m", "gpcbench.cli", "run", str(path), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "FIFO" in proc.stderr and not (tmp_path / "o").exists()


# ------------------------------------------------------------------ YAML
@pytest.mark.parametrize("text, expected", [
    ("controller:\n  type: gpc\ncontroller:\n  type: psd\n", "key 'controller' appears twice (line 1 and line 3)"),
    ("simulation: {seed: 1, seed: 2}\n", "key 'seed' appears twice"),
    ("name: " + "[" * 5000 + "\n", "nested deeper than 32"),
    ("name: " + "{a: " * 5000 + "\n", "nested deeper than 32"),
    ("a:\n" + "".join(" " * (2 * i) + "- \n" for i in range(1, 60)), "nested deeper than 32"),
])
def test_yaml_duplicates_and_depth_are_refused(tmp_path: Path, text: str, expected: str) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(text)
    res = runner.invoke(app, ["validate", str(path)])
    assert res.exit_code == 2 and expected in one_line(res)


def test_deep_set_value_is_refused() -> None:
    res = runner.invoke(app, ["validate", "--set", "name=" + "[" * 3000, str(PAPER / "psd.yaml")])
    assert res.exit_code == 2 and "--set name" in one_line(res)


# ------------------------------------------------------------------ names
@pytest.mark.parametrize("name", ["abc\n", "abc\r\n", "a\x1b[2Jb", "abc\u202e"])
def test_run_names_need_a_full_match(tmp_path: Path, name: str) -> None:
    res = runner.invoke(app, ["run", "--out", str(tmp_path / "o"), "--name", name, "-q"])
    assert res.exit_code == 2 and "\x1b" not in res.stderr
    one_line(res)
    assert not (tmp_path / "o").exists()


def test_sweep_field_with_trailing_newline_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"base": str(PAPER / "psd.yaml"), "grid": {"simulation.seed\n": [1, 2]}}))
    with pytest.raises(ConfigError, match="not a dotted config field"):
        load_sweep(path)


def test_sweep_file_name_that_makes_invalid_run_names(tmp_path: Path) -> None:
    # the default name comes from the file name: cleaned into a valid run name
    path = tmp_path / "a=b+c.yaml"
    path.write_text(yaml.safe_dump({"base": str(PAPER / "psd.yaml"), "set": SHORT}))
    plan = load_sweep(path)
    assert plan.name == "a-b-c"
    res = run_sweep(plan, tmp_path / "o", executor="serial")
    assert res.exit_code == 0
    # a name given in the file that no run can have is refused before anything runs
    path.write_text(yaml.safe_dump({"name": "a..b", "base": str(PAPER / "psd.yaml"), "set": SHORT}))
    res = runner.invoke(app, ["sweep", str(path), "--out", str(tmp_path / "o2"), "-q"])
    assert res.exit_code == 2 and "does not make valid run names" in one_line(res)
    assert not (tmp_path / "o2").exists()


def test_grid_product_is_counted_before_expansion(tmp_path: Path) -> None:
    grid = {"simulation.seed": list(range(1000)), "controller.prediction_horizon": list(range(1, 1001)),
            "plant.payload_mass": [float(i) for i in range(1000)]}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"base": str(PAPER / "psd.yaml"), "grid": grid}))
    with pytest.raises(ConfigError, match="expands to 1000000000 variants; at most 10000"):
        load_sweep(path)


# ------------------------------------------------------------------ merge confinement
def _one_variant_sweep(tmp_path: Path) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"name": "m", "base": str(PAPER / "psd.yaml"), "set": SHORT,
                                    "grid": {"simulation.seed": [0, 1]}}))
    out = tmp_path / "shard"
    assert run_sweep(load_sweep(path), out, executor="serial").exit_code == 0
    return out


@pytest.mark.parametrize("evil", ["../../precious", "/abs/precious", "..", ".hidden", "0/../../precious",
                                  "000\n", 5, None])
def test_merge_refuses_variant_names_that_leave_out(tmp_path: Path, evil: object) -> None:
    shard = _one_variant_sweep(tmp_path)
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "keep.txt").write_text("mine")
    manifest = json.loads((shard / "sweep.json").read_text())
    manifest["variants"][0]["name"] = evil
    (shard / "sweep.json").write_text(json.dumps(manifest))
    out = tmp_path / "merged" / "x"
    res = runner.invoke(app, ["sweep", "merge", str(shard), "--out", str(out)])
    assert res.exit_code == 2 and "variants.0.name" in one_line(res)
    assert (precious / "keep.txt").read_text() == "mine"
    assert not out.exists()


def test_merge_does_not_follow_symlinked_variant_directories(tmp_path: Path) -> None:
    shard = _one_variant_sweep(tmp_path)
    secret = tmp_path / "secret"
    secret.mkdir()
    name = json.loads((shard / "sweep.json").read_text())["variants"][0]["name"]
    shutil.copytree(shard / "runs" / name, secret / "copy")
    shutil.rmtree(shard / "runs" / name)
    (shard / "runs" / name).symlink_to(secret / "copy")
    res = merge_sweeps([shard], tmp_path / "merged")
    assert res.rows[0]["status"] == "missing"
    assert not (tmp_path / "merged" / "runs" / name).exists()


def test_merge_refuses_an_out_whose_variant_entry_is_a_symlink_out(tmp_path: Path) -> None:
    shard = _one_variant_sweep(tmp_path)
    name = json.loads((shard / "sweep.json").read_text())["variants"][0]["name"]
    out = tmp_path / "merged"
    (out / "runs").mkdir(parents=True)
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "keep.txt").write_text("mine")
    (out / "runs" / name).symlink_to(victim)
    res = runner.invoke(app, ["sweep", "merge", str(shard), "--out", str(out)])
    assert res.exit_code == 2 and "leads outside" in one_line(res)
    assert (victim / "keep.txt").read_text() == "mine"


# ------------------------------------------------------------------ escapes in gates.md and on the terminal
def test_gate_names_cannot_forge_rows_or_escape_the_terminal(tmp_path: Path) -> None:
    evil = "x |\n| forged | `c` | 9 | PASS | 0 | - |\n\x1b[2J<script>"
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"name": "g", "base": str(PAPER / "psd.yaml"), "set": SHORT,
                                    "gates": [{"name": evil, "check": "tracking.position_max_mm < 0.0001"}]}))
    res = runner.invoke(app, ["sweep", str(path), "--out", str(tmp_path / "o"), "--workers", "1", "-q"])
    assert res.exit_code == 1
    assert "\x1b" not in res.output
    md = (tmp_path / "o" / "gates.md").read_text()
    rows = [line for line in md.splitlines() if line.startswith("|")]
    assert len(rows) == 3  # header, rule, the one gate
    assert "FAIL" in rows[2] and "<script>" not in md and "\x1b" not in md


# ------------------------------------------------------------------ numbers and caps
EDGE = [".inf", "-.inf", ".Inf", ".INF", "+.inf", ".nan", ".NaN", ".NAN", "1e308", "1.0e308", "-1e308",
        "5e-324", "2.2e-308", "-0.0", "0.0", "1e400", "-1e400", "0x7fffffffffffffff", "1" + "0" * 400,
        "true", "null", "'1.0'", "[]", "{}"]
FIELDS = ["simulation.duration", "simulation.sample_time", "simulation.settle_time", "simulation.seed",
          "trajectory.duration", "trajectory.hold", "controller.prediction_horizon", "controller.input_weight",
          "plant.payload_mass", "robot.geometry.arm_length", "simulation.safety.max_drive_force",
          "plan.duration", "plant.external_force"]


@pytest.mark.parametrize("field", FIELDS)
def test_edge_numbers_validate_or_are_one_line(field: str) -> None:
    for value in EDGE:
        res = runner.invoke(app, ["validate", str(PAPER / "incremental.yaml"), "--set", f"{field}={value}"])
        assert res.exit_code in (0, 2), (field, value, res.output)
        if res.exit_code == 2:
            assert field.split(".")[0] in one_line(res) or "--set" in one_line(res)
            assert " at 0x" not in res.stderr and "pydantic" not in res.stderr.lower()


@pytest.mark.parametrize("override, expected", [
    ("simulation.duration=7200", "settle phase; at most 7200 s"),
    ("simulation.settle_time=61", "simulation.settle_time"),
    ("simulation.duration=1e308", "simulation.duration"),
    ("plan={duration: 1000}", "plan.max_horizon is 50000 samples"),
])
def test_derived_quantities_are_capped_before_anything_runs(tmp_path: Path, override: str, expected: str) -> None:
    res = runner.invoke(app, ["run", str(PAPER / "incremental.yaml"), "--set", override,
                              "--out", str(tmp_path / "o"), "-q"])
    assert res.exit_code == 2 and expected in one_line(res)
    assert not (tmp_path / "o").exists()


def test_a_runs_own_config_yaml_validates(tmp_path: Path) -> None:
    cfg = load_config(PAPER / "psd.yaml", [f"description={'π😀' * 4999}", "name=" + "n" * 80]
                      + [f"{k}={json.dumps(v)}" for k, v in SHORT.items()])
    res = run_experiment(cfg, tmp_path, report=False)
    again = load_config(res.run_dir / "config.yaml")
    assert again.sha256() == cfg.sha256()


def test_a_numerical_fault_in_the_plant_is_a_safety_stop() -> None:
    cfg = load_config(PAPER / "absolute.yaml")
    exp = build_experiment(cfg)
    calls = {"n": 0}
    original = exp.plant.step

    def step(u):
        calls["n"] += 1
        if calls["n"] == 5:
            raise ZeroDivisionError("float division by zero")
        return original(u)

    exp.plant.step = step
    with np.errstate(all="ignore"):
        res = simulate(exp.plant, exp.robot, exp.observer, exp.policy, exp.reference, exp.safety, 50, exp.dt)
    assert res.status == "safety_stop" and "ZeroDivisionError" in res.stop_reason


def test_a_numerical_fault_in_the_measurement_is_a_safety_stop() -> None:
    cfg = load_config(PAPER / "absolute.yaml")
    exp = build_experiment(cfg)

    def broken(*args, **kwargs):
        raise np.linalg.LinAlgError("Singular matrix")

    exp.robot.forward_kinematics = broken
    res = simulate(exp.plant, exp.robot, exp.observer, exp.policy, exp.reference, exp.safety, 50, exp.dt)
    assert res.status == "safety_stop" and "numerical fault" in res.stop_reason
