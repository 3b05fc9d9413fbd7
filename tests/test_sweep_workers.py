"""Sweep workers: they start warm (the sweep script is imported once), and what their runs leave behind."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
import uuid
from multiprocessing import get_all_start_methods
from pathlib import Path

import pytest

from gpcbench.storage import MARKER, STAGING, Store
from gpcbench.sweep import run_sweep, sweep_from_dict
from gpcbench.sweep.variant import ARTEFACTS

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
    script = tmp_path / "scripts" / "my_sweep.py"
    script.parent.mkdir()
    script.write_text(textwrap.dedent(SCRIPT), encoding="utf-8")
    # another gpcbench in the working directory: the forkserver must import the script's, not this one
    (tmp_path / "gpcbench").mkdir()
    (tmp_path / "gpcbench" / "__init__.py").write_text("raise SystemExit('the wrong gpcbench')\n")
    log = tmp_path / "imports.log"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg", PYTHONPATH=str(ROOT), IMPORT_LOG=str(log))
    res = subprocess.run([sys.executable, str(script), str(ROOT / "configs/paper/incremental.yaml"),
                          str(tmp_path / "out")], env=env, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "wrong gpcbench" not in res.stderr
    lines = [line.split() for line in log.read_text().splitlines()]
    client = [pid for pid, name in lines if name == "__main__"]
    others = [pid for pid, name in lines if name != "__main__"]
    assert len(client) == 1
    # the forkserver imports it once; without that each of the 2 + 2 workers would (4 lines)
    assert len(others) == 1, lines
    assert others[0] != client[0]
    assert len(list((tmp_path / "out" / "1" / "runs").iterdir())) == 4 + 1  # + the empty .staging


def _files(store: Store, rel: str) -> dict[str, bytes]:
    if store.local:
        base = store.local_path(rel)
        return {p.relative_to(base).as_posix(): p.read_bytes() for p in base.rglob("*") if p.is_file()}
    base = store._key(rel)
    return {k[len(base):].lstrip("/"): bytes(store.fs.cat_file(k)) for k in store.fs.find(base)}


@pytest.mark.parametrize("artefacts", ARTEFACTS)
def test_a_staged_run_keeps_the_files_a_sent_one_does(tmp_path: Path, artefacts: str) -> None:
    # A local sweep directory: the run is staged beside it and renamed into place; memory://: the
    # files travel as bytes and are published. Both keep exactly the files `artefacts` names (the
    # health gate makes the run write loop.json, which neither keeps).
    spec = {"name": "a", "base": str(ROOT / "configs/paper/incremental.yaml"),
            "set": {"trajectory": {"type": "point", "duration": 0.1, "hold": 0.1},
                    "simulation.steady_state_window": 0.05},
            "grid": {"controller.prediction_horizon": [10, 12] if artefacts != "figures" else [10]},
            "gates": ["health.warning_count < 1000"]}
    plan = sweep_from_dict(spec, origin="test")
    local = run_sweep(plan, tmp_path / "local", executor="serial", artefacts=artefacts)
    url = f"memory://gpcbench-test-{uuid.uuid4().hex[:8]}/sweep"
    sent = run_sweep(plan, url, executor="serial", artefacts=artefacts)
    assert local.exit_code == 0 and sent.exit_code == 0
    assert not list((tmp_path / "local" / "runs" / STAGING).iterdir())
    expected = {"config.yaml", "meta.json", "metrics.json"} | ({"run.mcap"} if artefacts != "metrics" else set())
    for a, b in zip(local.rows, sent.rows, strict=True):
        staged, published = _files(Store(tmp_path / "local"), a["run_dir"]), _files(Store(url), b["run_dir"])
        assert {n for n in staged if "/" not in n} == expected
        assert set(published) - set(staged) == {MARKER}  # object storage's completion marker
        nested = {n for n in staged if "/" in n}
        assert all(n.startswith("figures/") for n in nested)
        assert any(n.endswith(".png") for n in nested) == (artefacts == "figures")
        assert staged["config.yaml"] == published["config.yaml"]


def test_only_a_folder_in_the_staging_area_is_published_by_rename(tmp_path: Path) -> None:
    store = Store(tmp_path / "s")
    outside = tmp_path / "elsewhere" / "run"
    outside.mkdir(parents=True)
    with pytest.raises(ValueError, match="not in the staging area"):
        store.publish_staged("runs/a", outside)
    assert outside.is_dir() and not store.exists("runs/a")
    staged = store.local_path(f"runs/{STAGING}/.incomplete-x/run")
    for content in (b"old", b"new"):
        staged.mkdir(parents=True)
        (staged / "metrics.json").write_bytes(content)
        if content == b"old":
            store.publish_staged("runs/a", staged)
            with pytest.raises(FileExistsError):  # a published folder is never replaced unasked
                staged.mkdir(parents=True)
                (staged / "metrics.json").write_bytes(b"late")
                store.publish_staged("runs/a", staged)
            shutil.rmtree(staged)
        else:
            store.publish_staged("runs/a", staged, replace=True)
    assert store.read_bytes("runs/a/metrics.json", 10) == b"new" and not staged.exists()
    with pytest.raises(ValueError, match="not in the staging area"):
        Store("memory://gpcbench-test/x").publish_staged("runs/a", staged)
    store.publish("runs/b", {"metrics.json": b"1"})
    with pytest.raises(FileExistsError):  # the copying publish says the same (publish_new tries the next name)
        store.publish("runs/b", {"metrics.json": b"2"})
    assert store.read_bytes("runs/b/metrics.json", 10) == b"1" and not store.listdir(f"runs/{STAGING}")[1:]
