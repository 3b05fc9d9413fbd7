"""Running a sweep: resume, sharding, and the executors (local processes, Dask, serial).

Each variant runs through :func:`gpcbench.experiment.run_experiment` into
``DIR/runs/.staging`` (a complete run directory appears there atomically) and
is then renamed to ``DIR/runs/<variant name>``. A variant directory therefore
exists only once its run has ended; a sweep killed half-way leaves at most
hidden ``.staging/.incomplete-*`` folders, which ``--resume`` ignores.

Executors
---------
local
    :class:`concurrent.futures.ProcessPoolExecutor` with the ``forkserver``
    start method (``spawn`` where there is none), one BLAS thread per worker.
    The forkserver imports gpcbench once, so a worker starts in milliseconds.
dask
    ``dask.distributed``: a scheduler at ``scheduler`` (``tcp://host:8786``;
    the output folder must be on a file system the workers share), or a
    ``LocalCluster(n_workers=workers, threads_per_worker=1, processes=True)``.
serial
    In this process, one variant after another (debugging, tests; library only).
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import shutil
import signal
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gpcbench.config import ExperimentConfig
from gpcbench.errors import ConfigError
from gpcbench.experiment import run_experiment
from gpcbench.log.rundir import write_json
from gpcbench.sweep.lifeline import OWNER_ENV, arm_worker
from gpcbench.sweep.lock import STAGING, clean_staging, sweep_lock
from gpcbench.sweep.spec import SweepPlan, load_sweep, parse_shard, select_shard
from gpcbench.sweep.summary import (
    MANIFEST,
    RUNS,
    SweepResult,
    make_row,
    read_manifest,
    read_variant,
    write_outputs,
)

EXECUTORS = ("local", "dask", "serial")
#: Seconds to wait for a Dask scheduler given by address.
CONNECT_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class VariantTask:
    """Everything a worker needs to run one variant (picklable)."""

    index: int
    name: str
    config: ExperimentConfig
    runs_dir: str
    run_name: str
    argv: tuple[str, ...]
    analyze: bool = False
    """Fill the ``stability`` metrics (a gate names one; it costs about 0.3 s per variant)."""


def run_variant(task: VariantTask) -> dict[str, Any]:
    """Run one variant into ``runs_dir/<name>``; never raises.

    Returns
    -------
    dict
        ``index``, ``status``, ``stop_reason``, ``metrics`` (None if the run
        raised before writing any) and ``run_dir`` (the variant folder or None).
    """
    try:
        runs = Path(task.runs_dir)
        res = run_experiment(task.config, out=runs / STAGING, name=task.run_name, argv=list(task.argv), report=False,
                             analyze=task.analyze)
        target = runs / task.name
        if target.exists():  # a stale failed or outdated run of this variant (--resume)
            shutil.rmtree(target)
        os.rename(res.run_dir, target)
        return {
            "index": task.index,
            "status": res.status,
            "stop_reason": res.metrics.get("stop_reason"),
            "metrics": res.metrics,
            "run_dir": target.name,
        }
    except Exception as exc:  # noqa: BLE001 - a failing variant is recorded, never fatal
        return _failure(task, exc)


def _failure(task: VariantTask, exc: BaseException | str) -> dict[str, Any]:
    reason = exc if isinstance(exc, str) else f"{type(exc).__name__}: {exc}"
    return {
        "index": task.index,
        "status": "failed",
        "stop_reason": reason,
        "metrics": None,
        "run_dir": None,
    }


# --------------------------------------------------------------------------- executors
Done = Callable[[dict[str, Any]], None]
#: Called with the pids of the worker processes once they exist (recorded in the sweep lock).
Pids = Callable[[list[int]], None] | None


def _init_worker() -> None:
    # Ctrl-C goes to the parent, which ends the pool; SIGTERM is the parent's way to end a worker;
    # the worker dies with its parent (lifeline); one BLAS thread per process.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    arm_worker()
    os.environ["OPENBLAS_NUM_THREADS"] = "1"


@contextlib.contextmanager
def _single_thread_blas() -> Iterator[None]:
    """Set OPENBLAS/OMP/MKL_NUM_THREADS=1 while workers start (they inherit the environment)."""
    names = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
    saved = {n: os.environ.get(n) for n in names}
    os.environ.update({n: "1" for n in names})
    try:
        yield
    finally:
        for n, value in saved.items():
            if value is None:
                os.environ.pop(n, None)
            else:
                os.environ[n] = value


def _mp_context() -> multiprocessing.context.BaseContext:
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        # Import numpy, scipy and gpcbench once in the server; each worker is a cheap, warm fork of it.
        # The lifeline module comes first: the forkserver dies with the sweep process.
        ctx.set_forkserver_preload(["gpcbench.sweep.lifeline", __name__, "gpcbench.sweep.warmup"])
        return ctx
    return multiprocessing.get_context("spawn")


def _execute_serial(tasks: list[VariantTask], workers: int, scheduler: str | None, done: Done,
                    on_pids: Pids = None) -> None:
    for task in tasks:
        done(run_variant(task))


def _execute_local(tasks: list[VariantTask], workers: int, scheduler: str | None, done: Done,
                   on_pids: Pids = None) -> None:
    ctx = _mp_context()
    pending = list(tasks)
    with _single_thread_blas(), _owner_env(), _sigterm_interrupts():
        # A worker that dies (segfault, OOM kill) breaks the whole pool: the variants still
        # pending get one more try in a fresh pool, then count as failed.
        for _attempt in range(2):
            broken: list[VariantTask] = []
            pool = ProcessPoolExecutor(max_workers=min(workers, len(pending)), mp_context=ctx, initializer=_init_worker)
            try:
                futures = {pool.submit(run_variant, t): t for t in pending}
                if on_pids is not None:
                    on_pids(sorted(getattr(pool, "_processes", {}) or {}))
                for fut in as_completed(futures):
                    task = futures[fut]
                    try:
                        outcome = fut.result()
                    except BrokenProcessPool:
                        broken.append(task)
                        continue
                    except Exception as exc:  # noqa: BLE001 - e.g. an unpicklable result
                        outcome = _failure(task, exc)
                    done(outcome)
            except BaseException:
                # Ctrl-C or SIGTERM: stop the workers now; their half-written runs stay hidden.
                for proc in list(getattr(pool, "_processes", {}).values()):
                    proc.terminate()
                raise
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
            if not broken:
                return
            pending = sorted(broken, key=lambda t: t.index)
    for task in pending:
        done(_failure(task, "worker process died (twice)"))


@contextlib.contextmanager
def _owner_env() -> Iterator[None]:
    """Name this process as the pool's owner in the environment the forkserver and workers inherit."""
    saved = os.environ.get(OWNER_ENV)
    os.environ[OWNER_ENV] = str(os.getpid())
    try:
        yield
    finally:
        if saved is None:
            os.environ.pop(OWNER_ENV, None)
        else:
            os.environ[OWNER_ENV] = saved


@contextlib.contextmanager
def _sigterm_interrupts() -> Iterator[None]:
    """Turn SIGTERM (a cancelled CI job) into KeyboardInterrupt so the workers are ended too."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _execute_dask(tasks: list[VariantTask], workers: int, scheduler: str | None, done: Done,
                  on_pids: Pids = None) -> None:
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    try:
        if scheduler:
            try:
                client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
            except Exception as exc:  # noqa: BLE001 - any connection problem is bad input
                raise ConfigError(f"--scheduler {scheduler}: cannot connect ({type(exc).__name__}: {exc})") from None
        else:
            cluster = LocalCluster(
                n_workers=min(workers, len(tasks)),
                threads_per_worker=1,
                processes=True,
                # A free port: the scheduler's HTTP server starts even without the dashboard, and on
                # the default :8787 a second sweep (or test run) beside this one would collide.
                dashboard_address=":0",
                silence_logs=logging.ERROR,
                env={"OPENBLAS_NUM_THREADS": "1"},
            )
            client = Client(cluster)
        with client:
            tag = uuid.uuid4().hex[:8]
            futures = {client.submit(run_variant, t, key=f"gpcbench-{t.run_name}-{tag}", pure=False): t for t in tasks}
            for fut in as_completed(list(futures)):
                task = futures[fut]
                try:
                    outcome = fut.result()
                except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker
                    outcome = _failure(task, exc)
                done(outcome)
    finally:
        if cluster is not None:
            cluster.close()


_RUNNERS = {"local": _execute_local, "dask": _execute_dask, "serial": _execute_serial}


# --------------------------------------------------------------------------- the sweep
def default_out(plan: SweepPlan) -> Path:
    """``runs/sweeps/<sweep name>``."""
    return Path("runs") / "sweeps" / plan.name


def _prepare_out(out: Path, manifest: dict[str, Any], resume: bool) -> None:
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a directory")
    existing = (out / MANIFEST).exists()
    runs = out / RUNS
    has_runs = runs.is_dir() and any(not p.name.startswith(".") for p in runs.iterdir())
    if resume:
        if existing and read_manifest(out)["spec_sha256"] != manifest["spec_sha256"]:
            raise ConfigError(
                f"--out {out}: holds a different sweep (its variants or gates differ); choose another --out"
            )
    elif existing or has_runs:
        raise ConfigError(
            f"--out {out}: already holds sweep results; pass --resume to continue that sweep, or choose another --out"
        )
    try:
        runs.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot create it: {exc.strerror}") from None


def run_sweep(
    sweep: SweepPlan | str | Path,
    out: str | Path | None = None,
    *,
    workers: int | None = None,
    executor: str = "local",
    scheduler: str | None = None,
    shard: tuple[int, int] | str | None = None,
    resume: bool = False,
    argv: list[str] | None = None,
    on_start: Callable[[int, int], None] | None = None,
    on_result: Callable[[dict[str, Any]], None] | None = None,
) -> SweepResult:
    """Run every variant of a sweep (or of one shard) and write the summary.

    Parameters
    ----------
    sweep : SweepPlan or path
        A plan from :func:`~gpcbench.sweep.load_sweep`, or a sweep file.
    out : path, optional
        Sweep directory (default ``runs/sweeps/<name>``).
    workers : int, optional
        Worker processes (default ``os.cpu_count()``); for Dask the LocalCluster size.
    executor : {"local", "dask", "serial"}
        Process pool, Dask distributed, or in-process one by one.
    scheduler : str, optional
        Dask scheduler address; without it Dask starts a LocalCluster.
    shard : (i, n) or "i/n", optional
        Run only the variants with ``index % n == i - 1``.
    resume : bool
        Skip variants whose directory holds a completed run of the same config.
    argv : list of str, optional
        Command line recorded in every meta.json (default ``sys.argv``).
    on_start : callable(n_to_run, n_skipped), optional
        Called once before the first variant starts.
    on_result : callable(row), optional
        Called with each finished variant's summary row.

    Returns
    -------
    SweepResult
        Rows, gate results, figures, wall time; ``exit_code`` is 0 when every
        gate passed and every variant completed.

    Raises
    ------
    ConfigError
        Bad sweep file, option or output folder (nothing has run).
    """
    plan = sweep if isinstance(sweep, SweepPlan) else load_sweep(sweep)
    if isinstance(shard, str):
        shard = parse_shard(shard)
    elif shard is not None:
        parse_shard(f"{shard[0]}/{shard[1]}")
    if executor not in EXECUTORS:
        raise ConfigError(f"--executor {executor!r}: expected one of {', '.join(EXECUTORS)}")
    if scheduler and executor != "dask":
        raise ConfigError("--scheduler is only used with --executor dask")
    workers = (os.cpu_count() or 1) if workers is None else workers
    if workers < 1:
        raise ConfigError(f"--workers {workers}: must be at least 1")
    out = Path(out) if out is not None else default_out(plan)
    manifest = plan.manifest()
    _prepare_out(out, manifest, resume)

    with sweep_lock(out) as lock:
        # Half-written variants of an earlier, killed sweep: nobody else writes here (we hold the lock).
        clean_staging(out / RUNS)
        selected = select_shard(plan.variants, shard)
        manifest = {
            **manifest,
            "shard": list(shard) if shard else None,
            "selected": [v.index for v in selected],
        }
        write_json(out / MANIFEST, manifest)
        entries = {e["index"]: e for e in manifest["variants"]}
        fields = list(plan.fields)
        rows: dict[int, dict[str, Any]] = {}
        skipped = []
        if resume:
            for v in selected:
                metrics = read_variant(out / RUNS / v.name, entries[v.index]["config_sha256"])
                if metrics is not None and metrics.get("status") == "completed":
                    rows[v.index] = make_row(entries[v.index], fields, metrics, run_dir=f"{RUNS}/{v.name}")
                    skipped.append(v.index)
        todo = [v for v in selected if v.index not in rows]
        runs_dir = str((out / RUNS).resolve())
        recorded_argv = tuple(argv if argv is not None else sys.argv)
        # The loop analysis costs more than a short variant's simulation: only when a gate reads
        # it (a stability.* key, or health.warning_count, which counts the margin warnings too).
        analyze = any(g.condition.metric.startswith("stability.") or g.condition.metric == "health.warning_count"
                      for g in plan.gates)
        tasks = [
            VariantTask(v.index, v.name, v.config, runs_dir, f"{plan.name}-{v.index:03d}", recorded_argv, analyze)
            for v in todo
        ]
        if on_start is not None:
            on_start(len(tasks), len(skipped))

        def done(outcome: dict[str, Any]) -> None:
            entry = entries[outcome["index"]]
            run_dir = f"{RUNS}/{outcome['run_dir']}" if outcome["run_dir"] else None
            row = make_row(
                entry,
                fields,
                outcome["metrics"],
                status=outcome["status"],
                stop_reason=outcome["stop_reason"],
                run_dir=run_dir,
            )
            rows[outcome["index"]] = row
            if on_result is not None:
                on_result(row)

        t0 = time.perf_counter()
        if tasks:
            try:
                _RUNNERS[executor](tasks, workers, scheduler, done, on_pids=lock.add_pids)
            finally:
                if executor != "dask":  # the local workers have ended: what they left is garbage
                    clean_staging(out / RUNS)
        wall = time.perf_counter() - t0
        ordered = [rows[i] for i in sorted(rows)]
        gates, figures = write_outputs(out, manifest, ordered)
        return SweepResult(
            out=out,
            rows=ordered,
            gates=gates,
            figures=figures,
            wall_time_s=wall,
            ran=[t.index for t in tasks],
            skipped=skipped,
        )
