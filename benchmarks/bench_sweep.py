"""Sweep throughput: one 16-variant sweep on 1 and 2 workers, and the speed-up.

Each variant is the paper's incremental GPC on a 2 s point-to-point move (100 samples at
20 ms); the grid is 4 prediction horizons x 4 input weights. The worker server is warmed
up first (one tiny sweep), so both timings cover running variants, not importing numpy; the
worker counts are timed in turn, ``--repeat`` times, and the best time of each is reported.

    .venv/bin/python benchmarks/bench_sweep.py                    # 1 and 2 workers
    .venv/bin/python benchmarks/bench_sweep.py --workers 1 2 4 --executor dask --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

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
    first = min(times[workers[0]])
    runs = [{"workers": n, "wall_time_s": min(times[n]), "wall_time_median_s": statistics.median(times[n]),
             "variant_median_s": statistics.median(medians[n]), "speedup": first / min(times[n])}
            for n in workers]
    # Other processes competing for the CPUs lower the speed-up: the load average says how many.
    return {"variants": len(plan.variants), "simulated_s": 2 * duration, "executor": executor,
            "cpus": os.cpu_count(), "load_before": load_before, "load_after": os.getloadavg()[0],
            "repeat": repeat, "runs": runs}


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--executor", choices=("local", "dask"), default="local")
    parser.add_argument("--simulated", type=float, default=6.0,
                        help="simulated seconds per variant (6 s: the paper experiment's length)")
    parser.add_argument("--repeat", type=int, default=3, help="timings per worker count (best is kept)")
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args(argv)
    results = bench_sweep(args.workers, args.executor, args.repeat, args.simulated / 2)
    print(f"sweep of {results['variants']} variants x {results['simulated_s']:g} s simulated "
          f"({results['executor']}, {results['cpus']} CPUs, load {results['load_before']:.1f}, "
          f"best of {results['repeat']})")
    for run in results["runs"]:
        print(f"  {run['workers']} worker(s): {run['wall_time_s']:6.2f} s (median {run['wall_time_median_s']:.2f} s)"
              f"   speed-up {run['speedup']:.2f}x   (median variant {run['variant_median_s']:.2f} s)")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":  # guard: forkserver and spawn workers import this file
    raise SystemExit(main())
