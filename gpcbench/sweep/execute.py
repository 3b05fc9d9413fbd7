"""Running a sweep: resume, sharding, and the executors (local processes, Dask, serial).

Each variant runs through :func:`gpcbench.experiment.run_experiment` on a worker, into a scratch
folder of the worker's own, and the client alone writes ``DIR``: it publishes each variant as
``DIR/runs/<variant name>`` (complete or absent, :mod:`gpcbench.storage`), then the summary, the
gates and the figures. ``DIR`` may be a local folder or an fsspec URL (``s3://bucket/prefix``);
Dask workers never see it: their task returns the metrics, the status and the run directory's
files as bytes (which files: ``artefacts``). Workers of the local process pool share the client's
file system by construction; for a local ``DIR`` they write the run in ``DIR/runs/.staging`` and
return its path, and the client publishes it with one rename (no copy, no second write). A sweep
killed half-way leaves at most hidden staging folders, which ``--resume`` ignores and the next
sweep removes.

Executors
---------
local
    :class:`concurrent.futures.ProcessPoolExecutor` with the ``forkserver``
    start method (``spawn`` where there is none), one BLAS thread per worker.
    The forkserver imports gpcbench once, so a worker starts in milliseconds.
dask
    ``dask.distributed``: a scheduler at ``scheduler`` (``tcp://host:8786``; the
    workers need gpcbench installed, no shared file system), or a
    ``LocalCluster(n_workers=workers, threads_per_worker=1, processes=True)``.
serial
    In this process, one variant after another (debugging, tests; library only).
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import multiprocessing.spawn
import os
import signal
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from gpcbench.errors import ConfigError
from gpcbench.storage import STAGING, Store
from gpcbench.sweep.lifeline import MAIN_ENV, OWNER_ENV, arm_worker
from gpcbench.sweep.lock import sweep_lock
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
from gpcbench.sweep.variant import ARTEFACTS, VariantTask, failure, run_variant

EXECUTORS = ("local", "dask", "serial")
#: Seconds to wait for a Dask scheduler given by address.
CONNECT_TIMEOUT_S = 10.0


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
def _environ(values: dict[str, str]) -> Iterator[None]:
    """Set environment variables for the block (the forkserver and workers started in it inherit them)."""
    saved = {n: os.environ.get(n) for n in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for n, value in saved.items():
            if value is None:
                os.environ.pop(n, None)
            else:
                os.environ[n] = value


def _pool_env() -> dict[str, str]:
    """Return what the forkserver and the workers inherit from the environment.

    One BLAS thread each (OPENBLAS/OMP/MKL_NUM_THREADS=1), this process's gpcbench first on the
    path, this process as the pool's owner (:mod:`~gpcbench.sweep.lifeline`) and its main
    script, which the forkserver imports once for all workers (:mod:`~gpcbench.sweep.warmup`).
    """
    env = dict.fromkeys(("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"), "1")
    env[OWNER_ENV] = str(os.getpid())
    # The forkserver (``python -c``) would put the working directory first on its sys.path and
    # import the gpcbench found there, whatever this process runs: it is told where this one's is.
    here = str(Path(__file__).resolve().parents[2])
    env["PYTHONSAFEPATH"] = "1"
    path = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    if here not in (str(Path(p).resolve()) for p in path):  # left as it is when it names it already
        env["PYTHONPATH"] = os.pathsep.join([here, *path])
    # the path exactly as each worker is told it (a worker whose __main__ has it skips the import)
    env[MAIN_ENV] = multiprocessing.spawn.get_preparation_data("sweep").get("init_main_from_path", "")
    return env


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
    with _environ(_pool_env()), _sigterm_interrupts():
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
                    task = futures.pop(fut)  # a finished variant's bytes are not held to the end
                    try:
                        outcome = fut.result()
                    except BrokenProcessPool:
                        broken.append(task)
                        continue
                    except Exception as exc:  # noqa: BLE001 - e.g. an unpicklable result
                        outcome = failure(task, exc)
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
        done(failure(task, "worker process died (twice)"))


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
            finished = as_completed()
            by_key: dict[str, VariantTask] = {}
            for t in tasks:
                key = f"gpcbench-{t.run_name}-{tag}"
                by_key[key] = t
                finished.add(client.submit(run_variant, t, key=key, pure=False))
            for fut in finished:
                task = by_key.pop(str(fut.key))
                try:
                    outcome = fut.result()
                except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker
                    outcome = failure(task, exc)
                fut.release()  # the worker drops the variant's files once the client has them
                done(outcome)
    finally:
        if cluster is not None:
            cluster.close()


_RUNNERS = {"local": _execute_local, "dask": _execute_dask, "serial": _execute_serial}


# --------------------------------------------------------------------------- the sweep
def default_out(plan: SweepPlan) -> Path:
    """``runs/sweeps/<sweep name>``."""
    return Path("runs") / "sweeps" / plan.name


def _prepare_out(store: Store, manifest: dict[str, Any], resume: bool) -> None:
    out = store.url
    if store.local and store.local_path().exists() and not store.local_path().is_dir():
        raise ConfigError(f"--out {out}: exists and is not a directory")
    existing = store.exists(MANIFEST)
    has_runs = any(not name.startswith(".") for name in store.listdir(RUNS))
    if resume:
        if existing and read_manifest(store)["spec_sha256"] != manifest["spec_sha256"]:
            raise ConfigError(
                f"--out {out}: holds a different sweep (its variants or gates differ); choose another --out"
            )
    elif existing or has_runs:
        raise ConfigError(
            f"--out {out}: already holds sweep results; pass --resume to continue that sweep, or choose another --out"
        )
    if store.local:
        try:
            (store.local_path() / RUNS).mkdir(parents=True, exist_ok=True)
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
    artefacts: str = "run",
) -> SweepResult:
    """Run every variant of a sweep (or of one shard) and write the summary.

    Parameters
    ----------
    sweep : SweepPlan or path
        A plan from :func:`~gpcbench.sweep.load_sweep`, or a sweep file.
    out : path or URL, optional
        Sweep directory (default ``runs/sweeps/<name>``); an fsspec URL such as
        ``s3://bucket/prefix`` writes to object storage (:mod:`gpcbench.storage`).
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
    artefacts : {"metrics", "run", "figures"}
        What each variant's run directory keeps (:data:`ARTEFACTS`); ``metrics`` sends the least
        through the cluster, ``figures`` draws each variant's figures on its worker.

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
    if artefacts not in ARTEFACTS:
        raise ConfigError(f"--artefacts {artefacts!r}: expected one of {', '.join(ARTEFACTS)}")
    store = Store(out if out is not None else default_out(plan))
    manifest = plan.manifest()
    store.check()
    _prepare_out(store, manifest, resume)

    with sweep_lock(store) as lock:
        # Half-written variants of an earlier, killed sweep: nobody else writes here (we hold the lock).
        store.clean_staging(RUNS)
        selected = select_shard(plan.variants, shard)
        manifest = {
            **manifest,
            "shard": list(shard) if shard else None,
            "selected": [v.index for v in selected],
        }
        store.write_json(MANIFEST, manifest)
        entries = {e["index"]: e for e in manifest["variants"]}
        fields = list(plan.fields)
        rows: dict[int, dict[str, Any]] = {}
        skipped = []
        if resume:
            for v in selected:
                metrics = read_variant(store, entries[v.index]["config_sha256"], f"{RUNS}/{v.name}")
                if metrics is not None and metrics.get("status") == "completed":
                    rows[v.index] = make_row(entries[v.index], fields, metrics, run_dir=f"{RUNS}/{v.name}")
                    skipped.append(v.index)
        todo = [v for v in selected if v.index not in rows]
        # Local workers of a local sweep directory write their runs into its staging folder, from
        # where the client renames them into place (the lock holder cleans it up after a kill); any
        # other worker writes in its own temporary directory and sends the files.
        staging = str((store.local_path() / RUNS / STAGING).resolve()) if store.local and executor != "dask" else None
        recorded_argv = tuple(argv if argv is not None else sys.argv)
        # The loop analysis costs more than a short variant's simulation: only when a gate reads
        # it (a stability.* key, or health.warning_count, which counts the margin warnings too).
        analyze = any(g.condition.metric.startswith("stability.") or g.condition.metric == "health.warning_count"
                      for g in plan.gates)
        tasks = [
            VariantTask(v.index, v.name, v.config, f"{plan.name}-{v.index:03d}", recorded_argv, analyze,
                        artefacts, staging)
            for v in todo
        ]
        if on_start is not None:
            on_start(len(tasks), len(skipped))

        task_times: list[float] = []

        def done(outcome: dict[str, Any]) -> None:
            entry = entries[outcome["index"]]
            run_dir = None
            if outcome["files"] or outcome["staged"]:
                run_dir = f"{RUNS}/{entry['name']}"
                # replaces a stale failed or outdated run of this variant (--resume)
                if outcome["staged"]:
                    store.publish_staged(run_dir, Path(outcome["staged"]), replace=True)
                else:
                    store.publish(run_dir, outcome["files"], replace=True)
            row = make_row(
                entry,
                fields,
                outcome["metrics"],
                status=outcome["status"],
                stop_reason=outcome["stop_reason"],
                run_dir=run_dir,
            )
            rows[outcome["index"]] = row
            if outcome["task_s"] is not None:
                task_times.append(outcome["task_s"])
            if on_result is not None:
                on_result(row)

        t0, cpu0 = time.perf_counter(), time.process_time()
        if tasks:
            try:
                _RUNNERS[executor](tasks, workers, scheduler, done, on_pids=lock.add_pids)
            finally:
                if executor != "dask":  # the local workers have ended: what they left is garbage
                    with contextlib.suppress(Exception):  # (the storage may be what failed)
                        store.clean_staging(RUNS)
        wall, client_cpu = time.perf_counter() - t0, time.process_time() - cpu0
        ordered = [rows[i] for i in sorted(rows)]
        gates, figures = write_outputs(store, manifest, ordered)
        return SweepResult(
            out=store.local_path() if store.local else store.url,
            rows=ordered,
            gates=gates,
            figures=figures,
            wall_time_s=wall,
            ran=[t.index for t in tasks],
            skipped=skipped,
            task_time_s=task_times,
            client_cpu_s=client_cpu,
        )
