"""A seeded fault harness: a signal (or a full disk) at a known point of `run`, `report`, `plan`, `sweep`.

The CLI runs in a subprocess through a driver that wraps one function (``FAULT_TARGET``) so that
its ``FAULT_NTH`` call first sends ``FAULT_SIG`` to the process itself: the signal arrives at a
known point, decided by the seed and never by timing. Afterwards the contract is checked: exit
code 1 when the signal fired (0 or 1 otherwise), at most two lines on stderr and no traceback,
every run directory under its final name complete (config.yaml, meta.json, metrics.json with the
status, a run.mcap that passes the checker, whole figures), no temporary file under a final
directory, no sweep lock or staging left, no process left. ``make fuzz`` runs the campaign
(``GPCBENCH_FUZZ_TRIALS``, default 6 here).
"""

from __future__ import annotations

import json
import os
import random
import resource
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from gpcbench.tools.check_mcap import check_mcap

ROOT = Path(__file__).resolve().parents[1]
TRIALS = int(os.environ.get("GPCBENCH_FUZZ_TRIALS", "6"))
SEED = int(os.environ.get("GPCBENCH_FUZZ_SEED", "15"))

DRIVER = r"""
import importlib, os, signal, sys
from pathlib import Path
target, nth, sig = os.environ["FAULT_TARGET"], int(os.environ["FAULT_NTH"]), int(os.environ["FAULT_SIG"])
module_name, _, attr = target.partition(":")
owner = importlib.import_module(module_name)
*path, name = attr.split(".")
for part in path:
    owner = getattr(owner, part)
original = getattr(owner, name)
calls = [0]
def wrapper(*args, **kwargs):
    calls[0] += 1
    if calls[0] == nth and os.getpid() == int(os.environ["FAULT_PID"] or os.getpid()):
        Path(os.environ["FAULT_MARK"]).write_text("fired")
        os.kill(os.getpid(), sig)
    return original(*args, **kwargs)
setattr(owner, name, staticmethod(wrapper) if isinstance(owner, type) and isinstance(
    owner.__dict__.get(name), staticmethod) else wrapper)
from gpcbench.cli import main
sys.argv = ["gpcbench", *sys.argv[1:]]
main()
"""

#: (command, where the fault goes, how many calls there are at most)
PHASES = [
    ("run", "gpcbench.metrics:MetricsAccumulator.__call__", 100),  # the loop
    ("run", "matplotlib.figure:Figure.savefig", 3),                 # drawing the figures
    ("run", "os:replace", 8),                                        # writing JSON and figures
    ("run", "os:rename", 1),                                         # finalizing the run directory
    ("report", "matplotlib.figure:Figure.savefig", 3),
    ("report", "os:replace", 6),
    ("plan", "os:replace", 6),
    ("plan", "matplotlib.figure:Figure.savefig", 4),
    ("sweep", "os:replace", 12),
    ("sweep", "os:rename", 3),
]


def _command(kind: str, tmp: Path) -> list[str]:
    out = tmp / "out"
    short = ["--set", "trajectory={type: point, duration: 0.6, hold: 0.4}",
             "--set", "simulation.steady_state_window=0.2"]
    if kind == "run":
        return ["run", str(ROOT / "configs" / "paper" / "psd.yaml"), "--out", str(out), "-q", *short]
    if kind == "report":
        return ["report", str(ROOT / "tests" / "data" / "golden-run"), "--out", str(out), "--format", "png,svg"]
    if kind == "plan":
        return ["plan", str(ROOT / "configs" / "examples" / "plan.yaml"), "--out", str(out),
                "--set", "plan.duration=0.4", "--set", "plan.min_horizon=12"]
    sweep = tmp / "s.yaml"
    sweep.write_text(f"name: sig\nbase: {ROOT / 'configs' / 'paper' / 'psd.yaml'}\n"
                     "set: {trajectory: {type: point, duration: 0.4, hold: 0.4}, simulation.steady_state_window: 0.2}\n"
                     "grid: {simulation.seed: [0, 1, 2]}\n")
    return ["sweep", str(sweep), "--out", str(out), "--workers", "1", "-q"]


def _png_complete(path: Path) -> bool:
    data = path.read_bytes()
    return data.startswith(b"\x89PNG\r\n\x1a\n") and data.endswith(b"IEND\xaeB`\x82")


def check_contract(out: Path, proc: subprocess.CompletedProcess, fired: bool, kind: str) -> None:
    """Raise AssertionError where the state after the fault breaks the contract."""
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode in (0, 1), (proc.returncode, proc.stderr)
    if fired:
        assert proc.returncode == 1, proc.stderr
    assert len([ln for ln in proc.stderr.splitlines() if ln.strip()]) <= 2, proc.stderr
    if not out.exists():
        return
    for path in out.rglob("*"):
        hidden = any(part.startswith(".") for part in path.relative_to(out).parts)
        if hidden:
            # allowed: a run directory still under its temporary name; never a sweep's leftovers
            assert ".staging" not in path.parts or path.name == ".staging" or kind != "sweep", path
            assert path.name != ".sweep.lock", path
            continue
        assert not path.name.endswith(".tmp"), path
        if path.suffix == ".png":
            assert _png_complete(path), path
        if path.suffix == ".svg":
            assert path.read_text().rstrip().endswith("</svg>"), path
        if path.suffix == ".json":
            json.loads(path.read_text())
        if path.name in ("run.mcap", "plan.mcap"):
            assert check_mcap(path) == [], path
        if path.name == "metrics.json" and path.parent.parent.name != "figures":
            status = json.loads(path.read_text()).get("status")
            assert status in ("completed", "interrupted", "safety_stop", "failed"), status
            for name in ("config.yaml", "meta.json", "run.mcap"):
                assert (path.parent / name).is_file(), path.parent


def _trial(tmp: Path, kind: str, target: str, nth: int, sig: int, fsize: int | None = None) -> None:
    tmp.mkdir(parents=True, exist_ok=True)
    mark = tmp / "fired"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg", FAULT_TARGET=target, FAULT_NTH=str(nth),
               FAULT_SIG=str(sig), FAULT_MARK=str(mark), FAULT_PID="", PYTHONPATH=str(ROOT))

    def limit() -> None:
        if fsize is not None:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    proc = subprocess.run([sys.executable, "-c", DRIVER, *_command(kind, tmp)], capture_output=True, text=True,
                          env=env, timeout=300, preexec_fn=limit, cwd=tmp)
    check_contract(tmp / "out", proc, mark.exists(), kind)


@pytest.mark.parametrize("kind, target, nth, sig", [
    ("run", "matplotlib.figure:Figure.savefig", 1, signal.SIGINT),
    ("run", "matplotlib.figure:Figure.savefig", 2, signal.SIGTERM),
    ("report", "matplotlib.figure:Figure.savefig", 2, signal.SIGTERM),
    ("sweep", "os:replace", 8, signal.SIGINT),
], ids=["run-figures-SIGINT", "run-figures-SIGTERM", "report-SIGTERM", "sweep-outputs-SIGINT"])
def test_signal_at_a_known_point_keeps_the_contract(tmp_path: Path, kind: str, target: str, nth: int, sig: int) -> None:
    _trial(tmp_path, kind, target, nth, sig)


def test_signal_while_drawing_marks_the_run_interrupted(tmp_path: Path) -> None:
    _trial(tmp_path, "run", "matplotlib.figure:Figure.savefig", 1, signal.SIGINT)
    (run_dir,) = [p for p in (tmp_path / "out").iterdir() if not p.name.startswith(".")]
    assert json.loads((run_dir / "metrics.json").read_text())["status"] == "interrupted"
    assert json.loads((run_dir / "meta.json").read_text())["status"] == "interrupted"


@pytest.mark.parametrize("fsize", [20_000, 200_000, 2_000_000])
def test_a_full_disk_is_one_line_and_never_a_silent_success(tmp_path: Path, fsize: int) -> None:
    # RLIMIT_FSIZE makes every write past fsize bytes fail (EFBIG), as a full disk or quota would.
    _trial(tmp_path, "run", "os:getpid", 10**9, signal.SIGINT, fsize=fsize)


def test_campaign(tmp_path: Path) -> None:
    rng = random.Random(SEED)
    for i in range(TRIALS):
        kind, target, calls = rng.choice(PHASES)
        sig = rng.choice([signal.SIGINT, signal.SIGTERM])
        fsize = rng.choice([None, None, None, 50_000, 500_000])
        try:
            _trial(tmp_path / f"t{i}", kind, target, rng.randint(1, calls), sig, fsize)
        except AssertionError as exc:
            raise AssertionError(f"trial {i} (seed {SEED}): {kind} {target} {sig!r} fsize={fsize}: {exc}") from exc


def _descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:
            continue
        if fields[0] not in ("Z", "X"):
            children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    found, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.add(child)
            todo.append(child)
    return found


def _running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0] not in ("Z", "X")
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux-only")
def test_sigkill_of_a_sweep_leaves_no_process(tmp_path: Path) -> None:
    import time

    cmd = _command("sweep", tmp_path)
    sweep = Path(cmd[1])
    sweep.write_text(sweep.read_text().replace("hold: 0.4", "hold: 60.0").replace("[0, 1, 2]", "[0, 1, 2, 3, 4]"))
    cmd[cmd.index("--workers") + 1] = "2"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg", PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "gpcbench.cli", *cmd], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    lock = tmp_path / "out" / ".sweep.lock"
    deadline = time.monotonic() + 60
    # the lock lists the workers once they run
    while time.monotonic() < deadline and not (lock.exists() and len(lock.read_text().splitlines()) >= 3):
        time.sleep(0.05)
    tree = _descendants(proc.pid)
    assert len(tree) >= 4, tree  # resource tracker, forkserver, two workers
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and any(_running(p) for p in tree):
        time.sleep(0.05)
    assert not [p for p in tree if _running(p)]
    # --resume takes the lock over (its owner and workers are gone) and finishes the rest
    res = subprocess.run([sys.executable, "-m", "gpcbench.cli", *cmd, "--resume"], env=env, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert not list((tmp_path / "out" / "runs" / ".staging").iterdir())
