"""Sweep throughput: one 16-variant sweep on 1 and 2 workers, and the speed-up.

Each variant is the paper's incremental GPC on a 2 s point-to-point move (100 samples at
20 ms); the grid is 4 prediction horizons x 4 input weights. The worker server is warmed
up first (one tiny sweep), so both timings cover running variants, not importing numpy; the
worker counts are timed in turn, ``--repeat`` times, and the best time of each is reported.

    .venv/bin/python benchmarks/bench_sweep.py                    # 1 and 2 workers
    .venv/bin/python benchmarks/bench_sweep.py --workers 1 2 4 --executor dask --json out.json
    .venv/bin/python benchmarks/bench_sweep.py --throughput 200   # LocalCluster 1/2 workers, pool; dry run

``--throughput N`` runs an N-variant sweep (6 s simulated each) on a Dask LocalCluster with 1 and
2 workers and on the process pool with 2: variants per second, the scheduler overhead per variant
(worker-seconds not spent inside a variant's task, per variant; the Dask cluster is started and
warmed up before the timed sweep, its start time reported beside) and the
speed-up; then a cold ``gpcbench sweep --dry-run`` of a 10,000-variant sweep (wall time, peak RSS).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from distributed import LocalCluster  # noqa: E402

from gpcbench.sweep import run_sweep, sweep_from_dict  # noqa: E402

BASE = str(ROOT / "configs/paper/incremental.yaml")


def bench_spec(n_horizons: int = 4, n_weights: int = 4, duration: float = 1.0) -> dict:
    """A sweep of ``n_horizons x n_weights`` variants of ``2 * duration`` s simulated each."""
    return {
        "name": "bench-sweep",
        "base": BASE,
        "set": {
            "trajectory": {"type": "point", "duration": duration, "hold": duration},
            "simulation.steady_state_window": duration / 2,
            "controller.control_horizon": None,
            "controller.insensitivity_horizon": 0,
        },
        "grid": {
            "controller.prediction_horizon": [8, 10, 12, 14, 16, 18][:n_horizons],
            "controller.input_weight": [2e-5, 3e-5, 5e-5, 8e-5, 1e-4, 1.5e-4][:n_weights],
        },
        "gates": ["tracking.position_max_mm < 50"],
    }


def bench_sweep(workers: list[int], executor: str = "local", repeat: int = 3, duration: float = 1.0) -> dict:
    """Run the 16-variant sweep ``repeat`` times per worker count, interleaved.

    Returns the best and median wall time [s] per worker count and the speed-up of
    the best times against the first worker count (the best time is the least
    disturbed by other load on the machine).
    """
    load_before = os.getloadavg()[0]
    plan = sweep_from_dict(bench_spec(duration=duration), origin="bench-sweep")
    warm = sweep_from_dict({**bench_spec(1, 1, 0.2), "gates": []}, origin="warm-up")
    times: dict[int, list[float]] = {n: [] for n in workers}
    medians: dict[int, list[float]] = {n: [] for n in workers}
    client_ms: dict[int, list[float]] = {n: [] for n in workers}
    busy: dict[int, list[float]] = {n: [] for n in workers}
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        run_sweep(warm, Path(tmp) / "warm", workers=1, executor=executor)
        for k in range(repeat):
            for n in workers:
                res = run_sweep(plan, Path(tmp) / f"w{n}-{k}", workers=n, executor=executor)
                if res.failed_rows:
                    raise SystemExit(f"bench: {len(res.failed_rows)} variants did not complete "
                                     f"({res.failed_rows[0]['stop_reason']})")
                times[n].append(res.wall_time_s)
                per_variant = sorted(r["timing.wall_time_s"] for r in res.rows)
                medians[n].append(per_variant[len(per_variant) // 2])
                client_ms[n].append(1e3 * res.client_cpu_s / len(res.rows))
                busy[n].append(sum(res.task_time_s) / (n * res.wall_time_s))
    first = min(times[workers[0]])
    runs = [{"workers": n, "wall_time_s": min(times[n]), "wall_time_median_s": statistics.median(times[n]),
             "variant_median_s": statistics.median(medians[n]), "speedup": first / min(times[n]),
             "client_cpu_ms_per_variant": statistics.median(client_ms[n]),
             "busy_fraction": max(busy[n])}
            for n in workers]
    # The workers' share of the wall time spent inside variants (best repeat): what the sweep
    # machinery costs (start, dispatch, tail), apart from the variants slowing down when other
    # load takes the cores. n x busy(n) / busy(1): the speed-up if they did not.
    for run in runs:
        run["speedup_at_equal_variant_time"] = run["workers"] * run["busy_fraction"] / runs[0]["busy_fraction"]
    # Other processes competing for the CPUs lower the speed-up: the load average says how many.
    return {"variants": len(plan.variants), "simulated_s": 2 * duration, "executor": executor,
            "cpus": os.cpu_count(), "load_before": load_before, "load_after": os.getloadavg()[0],
            "repeat": repeat, "runs": runs}


def throughput_spec(n_variants: int, simulated: float) -> dict:
    """``n_variants`` (a multiple of 2; up to 200) variants: 2 GPC variants x horizons x input weights."""
    per = n_variants // 2
    horizons = [8, 9, 10, 11, 12, 13, 14, 15, 16, 17][: max(1, min(10, per))]
    weights = [1e-5 * (k + 1) for k in range(max(1, per // len(horizons)))]
    spec = bench_spec(duration=simulated / 2)
    spec["name"] = "bench-throughput"
    spec["grid"] = {"controller.variant": ["absolute", "incremental"],
                    "controller.prediction_horizon": horizons, "controller.input_weight": weights}
    return spec


def bench_throughput(n_variants: int = 200, simulated: float = 6.0) -> dict:
    """Variants per second and scheduler overhead on LocalCluster (1, 2 workers) and the process pool."""
    plan = sweep_from_dict(throughput_spec(n_variants, simulated), origin="bench-throughput")
    cases = [("dask", 1), ("dask", 2), ("local", 2)]
    load_before = os.getloadavg()[0]
    out: dict = {"variants": len(plan.variants), "simulated_s": simulated, "cpus": os.cpu_count(),
                 "load_before": load_before, "runs": []}
    with tempfile.TemporaryDirectory(prefix="bench-throughput-") as tmp:
        run_sweep(sweep_from_dict({**bench_spec(1, 1, 0.2), "gates": []}, origin="warm-up"), Path(tmp) / "warm",
                  workers=1)
        for executor, workers in cases:
            with contextlib.ExitStack() as stack:
                scheduler, start_s = None, 0.0
                if executor == "dask":  # the cluster starts (and warms up) outside the timed sweep
                    t0 = time.perf_counter()
                    cluster = stack.enter_context(LocalCluster(
                        n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                        silence_logs=logging.ERROR, env={"OPENBLAS_NUM_THREADS": "1"}))
                    scheduler = cluster.scheduler_address
                    start_s = time.perf_counter() - t0
                    run_sweep(sweep_from_dict({**bench_spec(1, 2, 0.2), "gates": []}, origin="warm-up"),
                              Path(tmp) / f"warm-dask{workers}", executor="dask", scheduler=scheduler)
                res = run_sweep(plan, Path(tmp) / f"{executor}{workers}", workers=workers, executor=executor,
                                scheduler=scheduler)
            if res.failed_rows:
                raise SystemExit(f"bench: {len(res.failed_rows)} variants did not complete")
            n, busy = len(res.rows), sum(res.task_time_s)
            out["runs"].append({
                "executor": executor, "workers": workers, "wall_time_s": res.wall_time_s, "cluster_start_s": start_s,
                "variants_per_s": n / res.wall_time_s, "task_median_s": statistics.median(res.task_time_s),
                "overhead_per_variant_ms": 1e3 * (workers * res.wall_time_s - busy) / n})
    one = out["runs"][0]["wall_time_s"]
    out["speedup_dask_2_vs_1"] = one / out["runs"][1]["wall_time_s"]
    out["load_after"] = os.getloadavg()[0]
    out["dry_run"] = bench_dry_run()
    return out


def bench_dry_run(n_configs: int = 200, n_seeds: int = 50) -> dict:
    """Cold ``gpcbench sweep --dry-run`` of ``n_configs x n_seeds`` variants: wall time and peak RSS."""
    spec = throughput_spec(n_configs, 6.0)
    spec["seeds"] = list(range(n_seeds))
    # The child reports its own peak RSS and CPU time: on a shared machine the wall time is mostly waiting.
    # VmHWM, not ru_maxrss: Linux carries ru_maxrss over exec, so a forked child would report the
    # bench process's own size.
    probe = ("import os, re, sys\nfrom gpcbench.cli import main\ntry:\n    main()\nfinally:\n"
             "    hwm = re.search(r'VmHWM:\\s+(\\d+)', open('/proc/self/status').read()).group(1)\n"
             "    t = os.times()\n"
             "    print(f'@@ {int(hwm) / 1024:.1f} {t.user + t.system:.3f}', file=sys.stderr)\n")
    with tempfile.TemporaryDirectory(prefix="bench-dry-") as tmp:
        path = Path(tmp) / "big.yaml"
        path.write_text(json.dumps(spec), encoding="utf-8")  # JSON is YAML
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-c", probe, "sweep", str(path), "--dry-run"],
                              capture_output=True, text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"bench: dry run exited {proc.returncode}: {proc.stderr[-300:]}")
    rss_mb, cpu_s = (float(x) for x in proc.stderr.split("@@ ")[-1].split())
    return {"variants": n_configs * n_seeds, "wall_s": wall, "cpu_s": cpu_s, "peak_rss_mb": rss_mb,
            "listed": sum(1 for line in proc.stdout.splitlines() if line[:5].strip().isdigit())}


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--executor", choices=("local", "dask"), default="local")
    parser.add_argument("--simulated", type=float, default=6.0,
                        help="simulated seconds per variant (6 s: the paper experiment's length)")
    parser.add_argument("--repeat", type=int, default=3, help="timings per worker count (best is kept)")
    parser.add_argument("--json", type=Path, help="also write the results here")
    parser.add_argument("--throughput", type=int, metavar="N",
                        help="instead: N-variant throughput on LocalCluster 1/2 workers and the pool, and a dry run")
    args = parser.parse_args(argv)
    if args.throughput:
        results = bench_throughput(args.throughput, args.simulated)
        print(f"throughput: {results['variants']} variants x {results['simulated_s']:g} s simulated "
              f"({results['cpus']} CPUs, load {results['load_before']:.1f} -> {results['load_after']:.1f})")
        for run in results["runs"]:
            print(f"  {run['executor']:5s} {run['workers']} worker(s): {run['wall_time_s']:6.1f} s, "
                  f"{run['variants_per_s']:5.2f} variants/s, overhead {run['overhead_per_variant_ms']:6.1f} ms/variant "
                  f"(median task {run['task_median_s']:.2f} s; cluster start {run['cluster_start_s']:.1f} s)")
        print(f"  speed-up LocalCluster 2 vs 1 worker: {results['speedup_dask_2_vs_1']:.2f}x")
        d = results["dry_run"]
        print(f"  --dry-run of {d['variants']} variants: {d['wall_s']:.2f} s wall, {d['cpu_s']:.2f} s CPU, "
              f"peak RSS {d['peak_rss_mb']:.0f} MB")
        if args.json:
            args.json.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
        return 0
    results = bench_sweep(args.workers, args.executor, args.repeat, args.simulated / 2)
    print(f"sweep of {results['variants']} variants x {results['simulated_s']:g} s simulated "
          f"({results['executor']}, {results['cpus']} CPUs, load {results['load_before']:.1f}, "
          f"best of {results['repeat']}; load after {results['load_after']:.1f})")
    for run in results["runs"]:
        print(f"  {run['workers']} worker(s): {run['wall_time_s']:6.2f} s (median {run['wall_time_median_s']:.2f} s)"
              f"   speed-up {run['speedup']:.2f}x   (median variant {run['variant_median_s']:.2f} s; "
              f"client CPU {run['client_cpu_ms_per_variant']:.1f} ms/variant; workers busy "
              f"{100 * run['busy_fraction']:.0f} %: {run['speedup_at_equal_variant_time']:.2f}x at equal variant time)")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":  # guard: forkserver and spawn workers import this file
    raise SystemExit(main())
