"""Golden results of the paper's three experiments: regenerate, compare, report what changed.

``make golden`` (``python -m support.golden --write tests/data/golden``) runs the three paper
configs through :func:`gpcbench.simulate_experiment` and stores, per config, the metrics without the timing group
(``<name>.json``) and a short trace (``<name>.npz``: every 10th sample of t, the true pose, the
applied drive forces and the estimate). ``--check`` compares a fresh run against the stored
files with the tolerances below and exits 1 on any difference; tests call :func:`compare`.

Tolerances. The loop is deterministic for a given machine and library build; across BLAS
builds the last bits of the QR solution differ (~1e-15 relative), which can move an encoder
reading across one quantization step (1.67 um) now and then. The position trace tolerance,
0.1 um, is far below one count, so any change of behaviour shows; metrics get 1e-6 relative.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from gpcbench import load_config, simulate_experiment

PAPER_CONFIGS = ("absolute", "incremental", "psd")
TRACE_EVERY = 10
METRIC_RTOL = 1e-6
METRIC_ATOL = 1e-9
POSE_ATOL = 1e-7  # m (and rad)
FORCE_ATOL = 1e-4  # N
ESTIMATE_ATOL = 1e-6  # m, m/s, m/s^2 (mixed units: loose enough for the acceleration estimate)


def _paper_dir() -> Path:
    return Path(__file__).resolve().parents[2] / "configs" / "paper"


def golden_run(name: str) -> tuple[dict, dict[str, np.ndarray]]:
    """Metrics (timing removed) and the short trace of one paper config.

    Parameters
    ----------
    name : {"absolute", "incremental", "psd"}
        Paper config under ``configs/paper/``.
    """
    sim = simulate_experiment(load_config(_paper_dir() / f"{name}.yaml"))
    metrics = {key: value for key, value in sim.metrics.items() if key != "timing"}
    every = slice(None, None, TRACE_EVERY)
    trace = {"t": sim.time[every], "pose": sim.outputs[every], "force": sim.inputs[every],
             "estimate": sim.estimate[every]}
    return metrics, {key: np.ascontiguousarray(value, dtype=float) for key, value in trace.items()}


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in d.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def compare(name: str, golden_dir: Path, metrics: dict, trace: dict[str, np.ndarray]) -> list[str]:
    """Differences between a fresh result and the stored golden files (empty = identical)."""
    problems = []
    stored = json.loads((golden_dir / f"{name}.json").read_text())
    new, old = _flatten(metrics), _flatten(stored)
    for key in sorted(set(new) | set(old)):
        a, b = new.get(key), old.get(key)
        if isinstance(a, float) and isinstance(b, float):
            if not np.isclose(a, b, rtol=METRIC_RTOL, atol=METRIC_ATOL):
                problems.append(f"{name}: {key}: {b!r} -> {a!r}")
        elif a != b:
            problems.append(f"{name}: {key}: {b!r} -> {a!r}")
    with np.load(golden_dir / f"{name}.npz") as npz:
        for key, atol in (("t", 1e-12), ("pose", POSE_ATOL), ("force", FORCE_ATOL), ("estimate", ESTIMATE_ATOL)):
            old_arr, new_arr = npz[key], trace[key]
            if old_arr.shape != new_arr.shape:
                problems.append(f"{name}: trace {key}: shape {old_arr.shape} -> {new_arr.shape}")
                continue
            worst = float(np.max(np.abs(old_arr - new_arr))) if old_arr.size else 0.0
            if worst > atol:
                problems.append(f"{name}: trace {key}: max difference {worst:.3g} > {atol:g}")
    return problems


def write(name: str, golden_dir: Path, metrics: dict, trace: dict[str, np.ndarray]) -> None:
    """Store the golden files of one config."""
    golden_dir.mkdir(parents=True, exist_ok=True)
    (golden_dir / f"{name}.json").write_text(json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    arrays: dict[str, Any] = dict(trace)
    np.savez(golden_dir / f"{name}.npz", **arrays)


def main(argv: list[str] | None = None) -> int:
    """``python -m support.golden (--write | --check) DIR``."""
    parser = argparse.ArgumentParser(prog="python -m support.golden", description=__doc__.splitlines()[0])
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--write", metavar="DIR", type=Path, help="regenerate the golden files, print what changed")
    mode.add_argument("--check", metavar="DIR", type=Path, help="compare against the golden files, exit 1 on change")
    args = parser.parse_args(argv)
    golden_dir = args.write or args.check
    changed = 0
    for name in PAPER_CONFIGS:
        metrics, trace = golden_run(name)
        exists = (golden_dir / f"{name}.json").exists() and (golden_dir / f"{name}.npz").exists()
        problems = compare(name, golden_dir, metrics, trace) if exists else [f"{name}: no golden files yet"]
        for line in problems:
            print(line)
        changed += bool(problems)
        if args.write:
            write(name, golden_dir, metrics, trace)
        if not problems:
            print(f"{name}: unchanged")
    if args.write:
        print(f"wrote {golden_dir} ({changed} of {len(PAPER_CONFIGS)} changed)")
        return 0
    return 1 if changed else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
