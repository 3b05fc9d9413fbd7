"""Step time against the prediction horizon, the history of ``make bench`` and its plot.

Used by ``benchmarks/run.py``:

* :func:`bench_scaling`: the whole GPC step (``solver="auto"``: the Riccati recursion from
  16 criterion rows on) and the dense QR (``solver="dense"``) at N = 10 ... 200, and the
  installed peers on the same linear problems (OSQP on the condensed QP, scaled, eps 1e-6;
  acados and do-mpc are not installed here and are skipped by name), interleaved in rounds;
* :func:`append_history`: one row per run in ``benchmarks/history.csv`` (commit, date, load,
  every target's value), the header growing when a target is added;
* :func:`plot_scaling`: the step time against N, log-log, for ours, the dense QR and the peers.
"""

from __future__ import annotations

import csv
import importlib.util
import time
from pathlib import Path

import numpy as np

from gpcbench._files import replacing

#: Horizons of the scaling curve.
HORIZONS = (10, 20, 50, 100, 150, 200)
#: Peers that would be measured when installed (reference/peers.md); see bench_scaling.
PEERS = ("osqp", "acados_template", "do_mpc")


def _median_us(t: list[float]) -> float:
    return float(np.median(t)) * 1e6


def bench_scaling(make_controller, trajectory_states, dt: float, steps: int, horizons=HORIZONS,
                  variant: str = "absolute", rounds: int = 4) -> dict:
    """Median whole-step time [µs] per N for ours, the dense QR and the installed peers.

    The dense QR's step costs O(N³) (36 ms at N = 200): it gets ``max(8, steps·10/N)``
    samples per N, ours and the peers `steps`. Rounds interleave the solvers so that a change
    of the machine's load hits all of them; the per-round medians are kept.
    """
    states = trajectory_states(steps + 20)
    out: dict = {"variant": variant, "horizons": list(horizons), "ours_us": [], "dense_qr_us": [],
                 "ours_round_medians_us": [], "dense_round_medians_us": [], "peers": {},
                 "skipped_peers": [p for p in PEERS if importlib.util.find_spec(p) is None]}
    for N in horizons:
        ours = make_controller(variant, N, solver="auto")
        dense = make_controller(variant, N, solver="dense")
        n_dense = max(8, min(steps, steps * 10 // N))
        times: dict[str, list[float]] = {"ours": [], "dense": []}
        medians: dict[str, list[float]] = {"ours": [], "dense": []}
        for r in range(rounds):
            for name, ctrl, n in (("ours", ours, steps), ("dense", dense, n_dense)):
                chunk = -(-n // rounds)
                sub = []
                for t, x_hat, grid in states[r * chunk % len(states):][:chunk]:
                    w = grid.preview(t, dt, N)
                    t0 = time.perf_counter()
                    ctrl.step(x_hat, w)
                    sub.append(time.perf_counter() - t0)
                if r > 0 or rounds == 1:  # the first round warms up
                    times[name] += sub
                    medians[name].append(_median_us(sub))
        out["ours_us"].append(_median_us(times["ours"]))
        out["dense_qr_us"].append(_median_us(times["dense"]))
        out["ours_round_medians_us"].append(medians["ours"])
        out["dense_round_medians_us"].append(medians["dense"])
    return out


def add_osqp_curve(res: dict, bench_osqp, steps: int) -> None:
    """OSQP (scaled, eps 1e-6, polish) on the condensed problem at each N of the curve."""
    if "osqp" in res["skipped_peers"]:
        return
    # Its dense H of (Nu·nu)² entries: N <= 100 (0.1 s per solve beyond).
    horizons = [N for N in res["horizons"] if N <= 100]
    rows = [bench_osqp(res["variant"], N, max(8, steps * 10 // N), True) for N in horizons]
    res["peers"]["osqp (condensed, eps 1e-6)"] = {"horizons": horizons, "us": [r["peer"]["median_us"] for r in rows]}


def plot_scaling(res: dict, path: Path) -> Path:
    """Step time against N (log-log) for ours, the dense QR and the measured peers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    N = res["horizons"]
    ax.loglog(N, res["ours_us"], "o-", label="gpcbench step (auto: Riccati from 16 rows)")
    ax.loglog(N, res["dense_qr_us"], "s--", label="gpcbench step, dense square-root QR")
    for name, peer in res["peers"].items():
        ax.loglog(peer["horizons"], peer["us"], "^:", label=f"{name}, solve only")
    ax.set_xticks(N, [str(n) for n in N])
    ax.minorticks_off()
    ax.axhline(400, color="0.6", lw=0.8)
    ax.axhline(800, color="0.6", lw=0.8)
    ax.set_xlabel("prediction horizon N [samples]")
    ax.set_ylabel("median step time [µs]")
    skipped = ", ".join(res["skipped_peers"])
    ax.set_title(f"GPC step vs horizon ({res['variant']})" + (f"; not installed: {skipped}" if skipped else ""),
                 fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with replacing(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return path


def append_history(path: Path, meta: dict, targets: list[dict]) -> dict:
    """Append this run to the CSV (union of the old header and this run's columns)."""
    row = {"date_utc": meta["date_utc"], "commit": meta["git"]["commit"][:12],
           "dirty": int(bool(meta["git"]["dirty"])), "quick": int(bool(meta.get("quick"))),
           "load_before": meta["loadavg"]["before"][0], "load_after": meta["loadavg"].get("after", [None])[0]}
    for t in targets:
        row[t["target"]] = "" if t["value"] is None else f"{t['value']:.4g}"
    old: list[dict] = []
    header: list[str] = []
    if path.exists():
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            header = list(reader.fieldnames or [])
            old = list(reader)
    header += [k for k in row if k not in header]
    with replacing(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=header)
        writer.writeheader()
        writer.writerows([*old, row])
    return row
