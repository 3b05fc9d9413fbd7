"""Sweep worker processes start warm: the sweep script's own imports happen once, not once per worker."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from multiprocessing import get_all_start_methods
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = """
import os, sys
with open(os.environ["IMPORT_LOG"], "a") as log:   # one line per process that runs this file
    log.write(f"{os.getpid()} {__name__}\\n")
from gpcbench.sweep import run_sweep, sweep_from_dict

if __name__ == "__main__":
    spec = {"name": "w", "base": sys.argv[1],
            "set": {"trajectory": {"type": "point", "duration": 0.1, "hold": 0.1},
                    "simulation.steady_state_window": 0.05, "controller.control_horizon": None,
                    "controller.insensitivity_horizon": 0},
            "grid": {"controller.prediction_horizon": [8, 9, 10, 11]}}
    plan = sweep_from_dict(spec, origin="test")
    for k in range(2):  # the second pool reuses the forkserver
        res = run_sweep(plan, f"{sys.argv[2]}/{k}", workers=2, artefacts="metrics")
        assert not res.failed_rows, res.failed_rows
"""


@pytest.mark.skipif("forkserver" not in get_all_start_methods(), reason="workers are spawned: each imports itself")
def test_the_sweep_script_is_imported_once_for_all_workers(tmp_path: Path) -> None:
    script = tmp_path / "my_sweep.py"
    script.write_text(textwrap.dedent(SCRIPT), encoding="utf-8")
    log = tmp_path / "imports.log"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg", PYTHONPATH=str(ROOT), IMPORT_LOG=str(log))
    res = subprocess.run([sys.executable, str(script), str(ROOT / "configs/paper/incremental.yaml"),
                          str(tmp_path / "out")], env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    lines = [line.split() for line in log.read_text().splitlines()]
    client = [pid for pid, name in lines if name == "__main__"]
    others = [pid for pid, name in lines if name != "__main__"]
    assert len(client) == 1
    # the forkserver imports it once; without that each of the 2 + 2 workers would (4 lines)
    assert len(others) == 1, lines
    assert others[0] != client[0]
    assert len(list((tmp_path / "out" / "1" / "runs").iterdir())) == 4 + 1  # + the empty .staging
