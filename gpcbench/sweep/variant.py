"""One variant on a worker: its task, what it returns, and which files of its run directory it keeps.

:func:`run_variant` is what the executors of :mod:`gpcbench.sweep.execute` run on their workers
(it is picklable by reference, so workers import this module, not the sweep script's). The run
is written into a scratch folder of the worker's; what comes back is either the path of the
finished run directory in the sweep directory's staging folder (workers on the client's own
file system), or its files as bytes (any worker, e.g. a Dask cluster without a shared disk).
"""

from __future__ import annotations

import os
import shutil
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gpcbench.config import ExperimentConfig
from gpcbench.experiment import RunResult, run_experiment
from gpcbench.log.rundir import TEMP_PREFIX

__all__ = ["ARTEFACTS", "VariantTask", "failure", "run_variant"]

#: What a variant's run directory keeps: ``metrics`` (config.yaml, meta.json, metrics.json),
#: ``run`` (those and run.mcap; the default) or ``figures`` (also its figures/, drawn on the worker).
ARTEFACTS = ("metrics", "run", "figures")


@dataclass(frozen=True)
class VariantTask:
    """Everything a worker needs to run one variant (picklable; no path of the sweep directory)."""

    index: int
    name: str
    config: ExperimentConfig
    run_name: str
    argv: tuple[str, ...]
    analyze: bool = False
    """Fill the ``stability`` metrics (a gate names one; it costs about 0.3 s per variant)."""
    artefacts: str = "run"
    """Which files travel back (:data:`ARTEFACTS`)."""
    staging: str | None = None
    """A folder on the sweep directory's own file system (the local pool with a local ``DIR``): the
    worker leaves the finished run directory there and returns its path, for the client to rename
    into place. None: the run is written in the worker's temporary directory and its files travel
    back as bytes."""


def run_variant(task: VariantTask) -> dict[str, Any]:
    """Run one variant in a scratch folder of the worker's and return what it produced; never raises.

    Returns
    -------
    dict
        ``index``, ``status``, ``stop_reason``, ``metrics`` (None if the run raised before
        writing any), ``task_s`` (wall time on the worker [s]) and the run directory (per
        ``task.artefacts``; neither if the run raised): ``staged`` (its path in
        ``task.staging``) or ``files`` (relative path -> bytes).
    """
    t0 = time.perf_counter()
    try:
        if task.staging is None:
            scratch = tempfile.mkdtemp(prefix=TEMP_PREFIX)
            try:
                res = _run(task, scratch)
                return _outcome(task, res, t0, files=_artefacts(res.run_dir, task.artefacts))
            finally:
                _discard(scratch)
        # run_experiment writes under a hidden name there and renames the run when whole; what a
        # killed worker or client leaves there, the lock holder removes (Store.clean_staging)
        os.makedirs(task.staging, exist_ok=True)
        res = _run(task, task.staging)
        for path in _kept(res.run_dir, task.artefacts)[1]:
            path.unlink()
        return _outcome(task, res, t0, staged=str(res.run_dir))
    except Exception as exc:  # noqa: BLE001 - a failing variant is recorded, never fatal
        return failure(task, exc)


def _discard(path: str) -> None:
    """Remove a scratch folder in a background thread, while the worker goes on to its next variant.

    Removing a run directory is mostly waiting: on ext4 the unlink of a file that was renamed
    over (meta.json, metrics.json) waits for the writeback that rename started, ~15 ms per run.
    """
    threading.Thread(target=shutil.rmtree, args=(path,), kwargs={"ignore_errors": True},
                     name="gpcbench-discard", daemon=True).start()


def _run(task: VariantTask, out: str) -> RunResult:
    return run_experiment(task.config, out=out, name=task.run_name, argv=list(task.argv),
                          report=task.artefacts == "figures", analyze=task.analyze)


def _outcome(task: VariantTask, res: RunResult, t0: float, *, files: dict[str, bytes] | None = None,
             staged: str | None = None) -> dict[str, Any]:
    return {
        "index": task.index,
        "status": res.status,
        "stop_reason": res.metrics.get("stop_reason"),
        "metrics": res.metrics,
        "files": files or {},
        "staged": staged,
        "task_s": time.perf_counter() - t0,
    }


def _kept(run_dir: Path, which: str) -> tuple[list[Path], list[Path]]:
    """Split the files of ``run_dir`` into those a sweep keeps (per ``which``, :data:`ARTEFACTS`) and the rest."""
    keep = {"config.yaml", "meta.json", "metrics.json"} | ({"run.mcap"} if which != "metrics" else set())
    kept: list[Path] = []
    dropped: list[Path] = []
    for p in sorted(run_dir.rglob("*")):
        if p.is_file():
            wanted = p.name in keep and p.parent == run_dir or which == "figures" and p.parent != run_dir
            (kept if wanted else dropped).append(p)
    return kept, dropped


def _artefacts(run_dir: Path, which: str) -> dict[str, bytes]:
    return {p.relative_to(run_dir).as_posix(): p.read_bytes() for p in _kept(run_dir, which)[0]}


def failure(task: VariantTask, exc: BaseException | str) -> dict[str, Any]:
    """Return the outcome of a variant that did not run to its end (``exc``: the error or its text)."""
    reason = exc if isinstance(exc, str) else f"{type(exc).__name__}: {exc}"
    return {
        "index": task.index,
        "status": "failed",
        "stop_reason": reason,
        "metrics": None,
        "files": {},
        "staged": None,
        "task_s": None,
    }
