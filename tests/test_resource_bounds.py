"""Measured bounds of issue 15: every input ends in time and under 1 GB, whatever it holds.

Each test starts one child process (tests/support/bounded.py) that runs a gpcbench command over a
corpus of hostile inputs, one after the other, timing each (wall clock) and recording its peak
resident set. The parent reads the child's own peak RSS from the kernel (``os.wait4``), so the
bound holds for the process as a whole, not only for what Python allocates. Bounds (acceptance of
issue 15): ``validate`` ends within 10 s and ``run`` within 60 s for configs whose simulated time is
under a minute; every process stays under 1 GB; the exit code is 0, 1 or 2, never a traceback.
``make fuzz`` raises the number of mutated inputs (``GPCBENCH_FUZZ_EXAMPLES``) and runs every
shipped config with under a minute of simulated time.
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import yaml

from gpcbench import load_config
from gpcbench.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
HOSTILE = sorted((ROOT / "tests" / "data" / "hostile").iterdir())
HOSTILE_SWEEPS = sorted((ROOT / "tests" / "data" / "hostile-sweeps").iterdir())
EXAMPLES = int(os.environ.get("GPCBENCH_FUZZ_EXAMPLES", "60"))
LONG = EXAMPLES > 60  # the make fuzz campaign
GIB_KIB = 1024 * 1024  # ru_maxrss is in KiB on Linux
VALIDATE_S, RUN_S = 10, 60


def measure(tmp_path: Path, limit_s: int, command: list[str], inputs: list[str]) -> list[dict]:
    """Run ``gpcbench command`` over ``inputs`` in one child; check the bounds; return its records."""
    results = tmp_path / "bounded.jsonl"
    log = tmp_path / "bounded.stderr"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "tests"), str(ROOT)]),
           "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    with open(log, "wb") as err:
        proc = subprocess.Popen([sys.executable, "-m", "support.bounded", str(results), str(limit_s),
                                 command[0], *command[1:], "--", *inputs],
                                cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=err)
        # a backstop only: the child arms its own per-input alarm; 30 s covers its imports
        backstop = threading.Timer(limit_s * len(inputs) + 30, proc.kill)
        backstop.start()
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        finally:
            backstop.cancel()
        proc.returncode = os.waitstatus_to_exitcode(status)
    lines = [json.loads(line) for line in results.read_text(encoding="utf-8").splitlines()] if results.exists() else []
    records = [r for r in lines if "input" in r]
    started = [r["start"] for r in lines if "start" in r]
    if proc.returncode != 0:
        pytest.fail(f"the child ended with {proc.returncode} while on {started[-1] if started else 'its imports'!r} "
                    f"(a negative code is a signal: -14 is the {limit_s} s alarm): {log.read_text()[-2000:]}")
    assert [r["input"] for r in records] == inputs
    assert usage.ru_maxrss < GIB_KIB, f"peak RSS {usage.ru_maxrss / 1024:.0f} MiB"
    for r in records:
        assert r["exit"] in (0, 1, 2), f"{r['input']}: {r['exit']}"
        assert r["seconds"] < limit_s, f"{r['input']}: {r['seconds']:.1f} s"
        assert r["peak_kib"] < GIB_KIB, f"{r['input']}: {r['peak_kib'] / 1024:.0f} MiB"
    return records


def special_files(folder: Path) -> list[str]:
    """Inputs that hang or exhaust memory when read naively: FIFO, device, sparse 2 GB, deep YAML."""
    folder.mkdir()
    os.mkfifo(folder / "fifo.yaml")
    (folder / "zero.yaml").symlink_to("/dev/zero")
    (folder / "urandom.yaml").symlink_to("/dev/urandom")
    (folder / "dir.yaml").mkdir()
    with open(folder / "sparse.yaml", "wb") as fh:  # 2 GB that take no disk
        fh.truncate(2_000_000_000)
    (folder / "deep.yaml").write_text("name: " + "[" * 100_000 + "\n")
    (folder / "wide.yaml").write_text("name: [" + "0," * 400_000 + "0]\n")
    (folder / "long-line.yaml").write_text("name: " + "a" * 999_000 + "\n")
    (folder / "trajectory-fifo.yaml").write_text(f"trajectory: {{type: file, path: {folder / 'fifo.yaml'}}}\n")
    (folder / "trajectory-zero.yaml").write_text("trajectory: {type: file, path: /dev/zero}\n")
    edges = ["1e308", "-1e308", ".inf", "-.Inf", ".NAN", "5e-324", "-0.0", "0x7fffffffffffffff", "1e-320"]
    for i, edge in enumerate(edges):
        for field in ("simulation.duration", "simulation.sample_time", "controller.prediction_horizon",
                      "trajectory.duration", "simulation.settle_time"):
            section, key = field.split(".")
            (folder / f"edge-{i}-{section}-{key}.yaml").write_text(f"{section}:\n  {key}: {edge}\n")
    return sorted(str(p) for p in folder.iterdir() if p.name != "fifo.yaml") + [str(folder / "fifo.yaml")]


def byte_mutations(folder: Path, count: int, seed: int = 15) -> list[str]:
    """``count`` seeded byte-level mutations (insert, replace, truncate, duplicate) of a shipped config."""
    folder.mkdir()
    raw = (ROOT / "configs" / "paper" / "incremental.yaml").read_bytes()
    rng = random.Random(seed)
    paths = []
    for i in range(count):
        at = rng.randrange(len(raw) + 1)
        blob = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 24)))
        how = rng.choice(["insert", "replace", "truncate", "duplicate"])
        mutated = {"insert": raw[:at] + blob + raw[at:], "replace": raw[:at] + blob + raw[at + len(blob):],
                   "truncate": raw[:at], "duplicate": raw[:at] + raw[at:] * rng.randrange(2, 50)}[how]
        path = folder / f"m{i:05d}.yaml"
        path.write_bytes(mutated)
        paths.append(str(path))
    return paths


def test_validate_ends_within_10_s_and_1_gb_on_every_hostile_input(tmp_path: Path) -> None:
    inputs = ([str(p) for p in HOSTILE] + special_files(tmp_path / "special")
              + byte_mutations(tmp_path / "mutated", EXAMPLES))
    records = measure(tmp_path, VALIDATE_S, ["validate"], inputs)
    by_input = {r["input"]: r["exit"] for r in records}
    assert all(by_input[str(p)] == 2 for p in HOSTILE)
    assert by_input[str(tmp_path / "special" / "fifo.yaml")] == 2


def test_sweep_files_are_checked_within_10_s_and_1_gb(tmp_path: Path) -> None:
    huge = tmp_path / "huge-grid.yaml"  # 10^12 variants: must be counted, never expanded
    huge.write_text(yaml.safe_dump({"name": "huge", "base": {"simulation": {"seed": 1}},
                                    "grid": {"simulation.seed": list(range(10_000)),
                                             "controller.input_weight": [0.1 * i for i in range(1, 10_001)],
                                             "plant.payload_mass": [0.01 * i for i in range(1, 10_001)]}}))
    inputs = [str(p) for p in HOSTILE_SWEEPS] + [str(huge)]
    records = measure(tmp_path, VALIDATE_S, ["sweep", "--dry-run", "--out", str(tmp_path / "out")], inputs)
    assert all(r["exit"] == 2 for r in records), records
    assert not (tmp_path / "out").exists()


def _under_a_minute(path: Path) -> bool:
    """Tell whether a config simulates under a minute, settle phase included."""
    cfg = load_config(path)
    return cfg.total_time + cfg.simulation.settle_time < 60.0


def test_run_ends_within_60_s_and_1_gb_for_hostile_and_short_configs(tmp_path: Path) -> None:
    short = tmp_path / "short.yaml"
    short.write_text("trajectory: {type: point, duration: 0.3, hold: 0.3}\nsimulation: {steady_state_window: 0.1}\n")
    shipped = sorted(p for p in (ROOT / "configs").rglob("*.yaml")
                     if "sweeps" not in p.parts and _under_a_minute(p)) if LONG else []
    runs = [str(short)] + [str(p) for p in shipped]
    out = tmp_path / "runs"
    records = measure(tmp_path, RUN_S, ["run", "--out", str(out), "-q"], [str(p) for p in HOSTILE] + runs)
    by_input = {r["input"]: r["exit"] for r in records}
    assert all(by_input[str(p)] == 2 for p in HOSTILE)
    assert by_input[str(short)] == 0
    assert len(list(out.iterdir())) == len(runs)  # the hostile ones left nothing


def test_a_yaml_file_of_too_many_values_is_refused_in_one_line(tmp_path: Path) -> None:
    # 800 kB, under the 1 MB cap, yet 400 000 values took 54 s of wall time to load before the cap
    path = tmp_path / "wide.yaml"
    path.write_text("name: [" + "0," * 400_000 + "0]\n")
    with pytest.raises(ConfigError, match=r"wide\.yaml: YAML holds more than 50000 values"):
        load_config(path)
