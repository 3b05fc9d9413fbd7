"""Report time of a 60 s run: ``write_report`` in process, and ``gpcbench report`` cold.

Makes one 60 s run of the paper's incremental GPC (3000 samples at 20 ms; the S trajectory
then a hold), then times

* ``write_report([run_dir])`` in this process, after one warm-up call (the import of
  matplotlib is not counted; loading run.mcap, drawing and saving the PNGs are);
* ``gpcbench report RUN_DIR`` as a fresh process (everything: interpreter start, imports).

The target is under 5 s wall for either.

    .venv/bin/python benchmarks/bench_report.py                     # make a run, time it
    .venv/bin/python benchmarks/bench_report.py --run-dir runs/X    # time an existing run
    .venv/bin/python benchmarks/bench_report.py --format png,svg --repeat 5 --json out.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gpcbench.report import write_report  # noqa: E402

CONFIG = str(ROOT / "configs/paper/incremental.yaml")
TARGET_S = 5.0


def make_run(out: Path, duration: float) -> Path:
    """One run of ``duration`` simulated seconds, without its report; returns its directory."""
    from gpcbench import load_config, run_experiment

    cfg = load_config(CONFIG, [f"simulation.duration={duration}"])
    result = run_experiment(cfg, out, name="bench-report", report=False)
    if result.status != "completed":
        raise SystemExit(f"the benchmark run ended {result.status}: {result.metrics['stop_reason']}")
    return result.run_dir


def time_in_process(run_dir: Path, out: Path, formats: str, repeat: int) -> list[float]:
    """Wall times of ``write_report`` [s], after one untimed warm-up call."""
    write_report([run_dir], out=out, formats=formats)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        write_report([run_dir], out=out, formats=formats)
        times.append(time.perf_counter() - t0)
    return times


def time_cold(run_dir: Path, out: Path, formats: str) -> float:
    """Wall time of ``gpcbench report`` in a fresh interpreter [s]."""
    cmd = [sys.executable, "-c", "from gpcbench.cli import main; main()", "report", str(run_dir),
           "--out", str(out), "--format", formats]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
    return time.perf_counter() - t0


def main() -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run-dir", type=Path, help="time this run instead of making one")
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds [s]")
    parser.add_argument("--format", default="png", help="figure formats (default png)")
    parser.add_argument("--repeat", type=int, default=3, help="timed in-process calls")
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="bench-report-") as tmp:
        tmp_path = Path(tmp)
        if args.run_dir is None:
            t0 = time.perf_counter()
            run_dir = make_run(tmp_path / "runs", args.duration)
            print(f"made a {args.duration:g} s run in {time.perf_counter() - t0:.1f} s: {run_dir.name}")
        else:
            run_dir = args.run_dir
        size_mb = (run_dir / "run.mcap").stat().st_size / 1e6
        warm = time_in_process(run_dir, tmp_path / "warm", args.format, args.repeat)
        cold = time_cold(run_dir, tmp_path / "cold", args.format)
    result = {
        "run_mcap_MB": round(size_mb, 2),
        "formats": args.format,
        "write_report_s": {"min": min(warm), "median": statistics.median(warm), "all": warm},
        "cli_cold_s": cold,
        "target_s": TARGET_S,
        "within_target": max(max(warm), cold) < TARGET_S,
    }
    print(f"run.mcap {size_mb:.1f} MB; write_report: median {statistics.median(warm):.2f} s "
          f"(min {min(warm):.2f} s, {args.repeat} calls); gpcbench report cold: {cold:.2f} s; "
          f"target < {TARGET_S:g} s: {'ok' if result['within_target'] else 'MISSED'}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
