"""gpcbench benchmark suite (``make bench``): controller stages, closed loop, cold start, memory, peers.

Measures, on this machine and in one run:

* the GPC controller step and its stages (model composition, linearization,
  discretization, prediction, solve, observer) at N = 10, 20, 50, absolute and
  incremental, on the real robot model (``RobotModel`` of the nominal Sliding Star) at
  states sampled along the S trajectory (>= 2000 timed steps after a warm-up);
* the closed loop of the default experiment (``simulate``: plant, encoders, FK, observer,
  controller, safety) and the whole ``run_experiment`` with MCAP logging, as real-time
  factors;
* ``gpcbench run`` (default experiment, figures included) and ``gpcbench --help`` in a cold
  process; the peak RSS of a 10-minute simulated run;
* peers on the same linear problem: python-control ``solve_ocp`` warm-started with the
  shifted previous solution, and OSQP on the condensed problem (H updated every step),
  as ratios against our whole step, with their accuracy against our solution;
* ``benchmarks/bench_sweep.py`` and ``benchmarks/bench_report.py`` when present.

It prints a table, writes ``bench.json`` and never fails on a missed target (the
``targets`` list says met / gap). BLAS runs on one thread, as in the control loop
(``OPENBLAS_NUM_THREADS=1`` and threadpoolctl; reference/performance.md §6)::

    .venv/bin/python benchmarks/run.py --out bench.json        # what make bench runs
    .venv/bin/python benchmarks/run.py --quick --out /tmp/b.json   # a fast smoke run
"""

from __future__ import annotations

import os

# Before numpy is imported: one BLAS thread, as the control loop runs (performance.md §6).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import argparse  # noqa: E402
import datetime as _dt  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import re  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import scaling  # noqa: E402

from gpcbench import replace  # noqa: E402
from gpcbench.build import build_experiment, build_observer  # noqa: E402
from gpcbench.config import default_config  # noqa: E402
from gpcbench.control import (  # noqa: E402
    GPCController,
    prediction_matrices,
    sample_model,  # noqa: E402
    solve_square_root,
)
from gpcbench.control.model import RobotModel  # noqa: E402
from gpcbench.control.qp_compiled import compile_kernel as compile_qp_kernel  # noqa: E402
from gpcbench.control.riccati import compile_kernel  # noqa: E402
from gpcbench.preview import SampledReference  # noqa: E402
from gpcbench.robot import SlidingStar  # noqa: E402
from gpcbench.simulate import simulate  # noqa: E402
from gpcbench.trajectory import SCurve  # noqa: E402

DT = 0.02
STAGES = ("composition", "linearization", "discretization", "prediction", "solve", "observer")
#: The paper's settings per variant (configs/paper/*.yaml); N is varied, No and Nu follow it.
PAPER = {
    "absolute": {"No": 0, "Nu": lambda n: n, "qu": 3.0e-5},
    "incremental": {"No": 1, "Nu": lambda n: n - 1, "qu": 5.0e-6},
}


# --------------------------------------------------------------------------- helpers


def summary(seconds) -> dict:
    """Median, p99, p95, max and count of per-sample times, in µs."""
    us = np.asarray(seconds, dtype=float) * 1e6
    blocks = [np.median(b) for b in np.array_split(us, max(1, min(5, us.size // 200)))]
    return {
        "median_us": float(np.median(us)),
        "p95_us": float(np.percentile(us, 95)),
        "p99_us": float(np.percentile(us, 99)),
        "max_us": float(us.max()),
        "best_block_median_us": float(min(blocks)),
        "samples": int(us.size),
    }


def gpcbench_cmd() -> list[str]:
    """The installed console script beside this interpreter, else ``python -m gpcbench.cli``."""
    script = Path(sys.executable).with_name("gpcbench")
    return [str(script)] if script.exists() else [sys.executable, "-m", "gpcbench.cli"]


def trajectory_states(n: int):
    """n consecutive samples t_k = k dt along the S curve (wrapping over motion + hold).

    Returns the estimated state [y, ẏ, ÿ] (9,), the measured pose and the reference
    preview at each sample; a small deterministic perturbation keeps the problems
    from being exactly on the reference.
    """
    traj = SCurve(duration=4.0, hold=2.0)
    grid = SampledReference(traj, DT)
    period = int(round(traj.total_time / DT))
    rng = np.random.default_rng(0)
    out = []
    for k in range(n):
        t = (k % period) * DT
        pos, vel, acc = grid.evaluate(t)
        x_hat = np.concatenate([pos, vel, acc]) + rng.normal(scale=1e-5, size=9)
        out.append((t, x_hat, grid))
    return out


def nominal_model() -> RobotModel:
    """The controller's model of the default experiment: nominal robot, gravity 10 % low."""
    return RobotModel(SlidingStar(), inputs="drives", gravity_scale=0.9)


def make_controller(variant: str, N: int, *, No: int | None = None, Nu: int | None = None,
                    solver: str = "auto"):
    p = PAPER[variant]
    return GPCController(
        nominal_model(), DT, prediction_horizon=N,
        control_horizon=p["Nu"](N) if Nu is None else Nu,
        insensitivity_horizon=p["No"] if No is None else No,
        output_weight=1.0, input_weight=p["qu"], variant=variant,
        linearization="difference", discretization="series", series_order=12, solver=solver,
    )


# --------------------------------------------------------------------------- controller


class _ControllerCase:
    """One (variant, N) case of the controller benchmark, run a round at a time."""

    def __init__(self, variant: str, N: int, steps: int, warmup: int) -> None:
        self.variant, self.N = variant, N
        self.ctrl = make_controller(variant, N)
        self.observer = build_observer(default_config([]))
        self.states = trajectory_states(steps + warmup)
        self.observer.reset(self.states[0][1][:3])
        self.warmup = warmup
        self.next = 0
        self.step_t: list[float] = []
        self.loop_t: list[float] = []
        self.round_medians: list[float] = []
        self.round_medians_obs: list[float] = []
        self.stages: dict[str, list[float]] = {s: [] for s in STAGES}

    def run(self, n: int) -> None:
        """The next n samples (the first ``warmup`` of the case are not recorded)."""
        clock = time.perf_counter
        ctrl, observer, stages = self.ctrl, self.observer, self.stages
        start = len(self.step_t)
        for t, x_hat, grid in self.states[self.next : self.next + n]:
            t0 = clock()
            observer.step(x_hat[:3])
            t1 = clock()
            w = grid.preview(t, DT, self.N)
            t2 = clock()
            out = ctrl.step(x_hat, w)
            t3 = clock()
            self.next += 1
            if self.next <= self.warmup:
                continue
            self.step_t.append(t3 - t2)
            self.loop_t.append(t3 - t0)  # observer + preview + step: what metrics.json times
            stages["observer"].append(t1 - t0)
            for name, value in out.stage_times.items():
                stages[name].append(value)
        if len(self.step_t) > start:
            self.round_medians.append(float(np.median(self.step_t[start:])) * 1e6)
            self.round_medians_obs.append(float(np.median(self.loop_t[start:])) * 1e6)

    def result(self) -> dict:
        ctrl = self.ctrl
        return {
            "variant": self.variant, "N": self.N, "No": ctrl.No, "Nu": ctrl.Nu, "nx": ctrl.nx,
            "unknowns": ctrl.Nu * ctrl.nu, "rows": (ctrl.N - ctrl.No) * ctrl.ny,
            "step": summary(self.step_t),
            "step_round_medians_us": self.round_medians,
            "step_with_observer": summary(self.loop_t),
            "step_with_observer_round_medians_us": self.round_medians_obs,
            "stages": {name: summary(v) for name, v in self.stages.items()},
            "fallbacks": ctrl.fallback_count,
        }


def bench_controllers(cases: list[tuple[str, int]], steps: int, warmup: int, rounds: int = 8) -> list:
    """Whole GPCController.step, its stages and the observer for every case.

    The cases run interleaved, ``rounds`` rounds of steps/rounds samples each (after the
    warm-up), so that a change of the machine's load during the run hits every case alike;
    ``step_round_medians_us`` shows how much it moved.
    """
    runs = [_ControllerCase(v, n, steps, warmup) for v, n in cases]
    for case in runs:
        case.run(warmup)
    per_round = -(-steps // rounds)
    for _ in range(rounds):
        for case in runs:
            case.run(per_round)
    return [case.result() for case in runs]


def bench_controller(variant: str, N: int, steps: int, warmup: int) -> dict:
    """One case of :func:`bench_controllers`."""
    return bench_controllers([(variant, N)], steps, warmup, rounds=1)[0]


# --------------------------------------------------------------------------- constrained GPC


def bench_constrained(N: int, steps: int, warmup: int, rounds: int = 8, limit: float = 32.0) -> list:
    """Constrained GPCController.step against the unconstrained one on the same states, same run.

    States along the fast S (1 s, which needs 39.5 N), the controller of each variant three ways:
    unconstrained, with a 160 N box (never active) and with a `limit` box (active on part of the
    S). Interleaved in rounds like :func:`bench_controllers`. Ratios: the median step of the
    active case over the samples where the active set is not empty, and of the inactive case,
    to the unconstrained median; overheads in µs as the median per-sample difference to the
    unconstrained step on the same state. The active case runs three times: with the default
    engine (the compiled method, KKT-checked, then DAQP, then numpy), with DAQP first (the previous
    default) and with the numpy Goldfarb–Idnani method alone.
    """
    from gpcbench.control import DriveConstraints
    from gpcbench.control.qp import ActiveSetQP

    traj = SCurve(duration=1.0, hold=1.0)
    grid = SampledReference(traj, DT)
    period = int(round(traj.total_time / DT))
    rng = np.random.default_rng(0)
    states = []
    for k in range(steps + warmup):
        pos, vel, acc = grid.evaluate((k % period) * DT)
        states.append(((k % period) * DT, np.concatenate([pos, vel, acc]) + rng.normal(scale=1e-5, size=9)))
    out = []
    for variant in ("absolute", "incremental"):
        cases = {}
        for name, bound in (("unconstrained", None), ("inactive", 160.0), ("active", limit), ("active_daqp", limit),
                            ("active_gi", limit)):
            ctrl = make_controller(variant, N)
            if bound is not None:
                ctrl.constraints = DriveConstraints(
                    n_act=4, nu=4, control_horizon=ctrl.Nu, incremental=variant == "incremental", dt=DT,
                    lower=[-bound] * 4, upper=[bound] * 4)
                if name in ("active_daqp", "active_gi"):
                    ctrl.constraints._qp = ActiveSetQP(engine="daqp" if name == "active_daqp" else "goldfarb-idnani")
                    ctrl.constraints._qp.prepare(ctrl.constraints.pairs[0].size, ctrl.Nu * 4)
            cases[name] = {"ctrl": ctrl, "t": [], "active": [], "iterations": [], "round": []}
        per_round = -(-steps // rounds)
        order = [(0, warmup)] + [(warmup + i * per_round, min(warmup + (i + 1) * per_round, steps + warmup))
                                 for i in range(rounds)]
        for r, (a, b) in enumerate(order):
            for case in cases.values():
                ctrl, clock = case["ctrl"], time.perf_counter
                for t, x_hat in states[a:b]:
                    w = grid.preview(t, DT, N)
                    t0 = clock()
                    res = ctrl.step(x_hat, w)
                    t1 = clock()
                    if r == 0:
                        continue
                    case["t"].append(t1 - t0)
                    case["round"].append(r)
                    case["active"].append(0 if res.qp is None else res.qp.active.size)
                    case["iterations"].append(0 if res.qp is None else res.qp.iterations)
        base = float(np.median(cases["unconstrained"]["t"]))
        act = cases["active"]
        on = np.asarray(act["active"]) > 0
        t_act = np.asarray(act["t"])
        its = np.asarray(act["iterations"])
        t_unc = np.asarray(cases["unconstrained"]["t"])

        def round_ratios(t: np.ndarray, on_: np.ndarray, case: dict, cases: dict = cases) -> list[float]:
            """Per round: median active step / median unconstrained step of the same round."""
            rounds, base_t = np.asarray(case["round"]), np.asarray(cases["unconstrained"]["t"])
            base_r = np.asarray(cases["unconstrained"]["round"])
            return [float(np.median(t[(rounds == r) & on_]) / np.median(base_t[base_r == r]))
                    for r in range(1, rounds.max() + 1) if ((rounds == r) & on_).any()]

        out.append({
            "variant": variant, "N": N, "limit_N": limit,
            "unconstrained": summary(cases["unconstrained"]["t"]),
            "inactive": summary(cases["inactive"]["t"]),
            "active_steps": summary(t_act[on]) if on.any() else None,
            "active_fraction": float(on.mean()),
            "iterations_median_active": float(np.median(its[on])) if on.any() else None,
            "iterations_max": int(its.max()),
            "active_set_max": int(np.max(act["active"])),
            # Absolute overheads [µs]: medians of the per-sample differences to the unconstrained
            # step on the same state in the same round (paired, so load that hits both cancels).
            "overhead_inactive_us": float(np.median(np.asarray(cases["inactive"]["t"]) - t_unc)) * 1e6,
            "overhead_active_us": float(np.median(t_act[on] - t_unc[on])) * 1e6 if on.any() else None,
            "ratio_inactive": float(np.median(cases["inactive"]["t"])) / base,
            "ratio_active": float(np.median(t_act[on])) / base if on.any() else None,
            "ratio_all_samples_of_active_case": float(np.median(t_act)) / base,
            "engine_fallbacks": act["ctrl"].constraints._qp.fallbacks,
            "engine_fallback_reasons": dict(act["ctrl"].constraints._qp.reasons),
            "ratio_active_round_medians": round_ratios(t_act, on, act),
            **{key: _constrained_case(cases[name], base, t_unc, round_ratios)
               for key, name in (("daqp", "active_daqp"), ("goldfarb_idnani", "active_gi"))},
        })
    return out


def _constrained_case(case: dict, base: float, t_unc: np.ndarray, round_ratios) -> dict:
    """The active case of :func:`bench_constrained` with another first engine: ratio, overhead, iterations."""
    on, t = np.asarray(case["active"]) > 0, np.asarray(case["t"])
    if not on.any():
        return {"active_steps": None, "ratio_active": None, "overhead_active_us": None}
    return {
        "active_steps": summary(t[on]), "ratio_active": float(np.median(t[on])) / base,
        "overhead_active_us": float(np.median(t[on] - t_unc[on])) * 1e6,
        "iterations_median_active": float(np.median(np.asarray(case["iterations"])[on])),
        "ratio_active_round_medians": round_ratios(t, on, case),
        "engine_fallbacks": case["ctrl"].constraints._qp.fallbacks,
    }


# --------------------------------------------------------------------------- loop and run


def bench_loop(repeats: int) -> dict:
    """The default experiment's simulate loop (no callbacks): wall time and real-time factor."""
    cfg = default_config([])
    walls, steps = [], 0
    step_us: list[float] = []
    run_medians: list[float] = []
    compiled_cfg, compiled_medians = replace(cfg, **{"controller.compiled": "always"}), []
    for _ in range(repeats):
        exp = build_experiment(cfg)
        rec: list = []
        with threadpool_limits(limits=1, user_api="blas"), np.errstate(all="ignore"):
            t0 = time.perf_counter()
            res = simulate(exp.plant, exp.robot, exp.observer, exp.policy, exp.reference, exp.safety,
                           exp.n_steps, exp.dt, callback=rec.append, settle_steps=exp.settle_steps)
            walls.append(time.perf_counter() - t0)
        steps = res.steps
        step_us.extend(r.step_time for r in rec)
        run_medians.append(float(np.median([r.step_time for r in rec])) * 1e6)
        # The same loop with the model stages compiled (controller.compiled: always), interleaved.
        exp_c = build_experiment(compiled_cfg)
        rec.clear()
        with threadpool_limits(limits=1, user_api="blas"), np.errstate(all="ignore"):
            simulate(exp_c.plant, exp_c.robot, exp_c.observer, exp_c.policy, exp_c.reference, exp_c.safety,
                     exp_c.n_steps, exp_c.dt, callback=rec.append, settle_steps=exp_c.settle_steps)
        compiled_medians.append(float(np.median([r.step_time for r in rec])) * 1e6)
    wall = float(np.median(walls))
    simulated = steps * exp.dt
    return {
        "controller_step_in_loop_compiled_run_medians_us": compiled_medians,
        "steps": steps, "settle_steps": exp.settle_steps, "simulated_s": simulated,
        "wall_s_median": wall, "wall_s_best": min(walls), "wall_s_all": walls,
        "realtime_factor": simulated / wall,
        "realtime_factor_best": simulated / min(walls),
        "realtime_factor_incl_settle": (steps + exp.settle_steps) * exp.dt / wall,
        "per_sample_us": wall / (steps + exp.settle_steps) * 1e6,
        "controller_step_in_loop": summary(step_us),
        "controller_step_in_loop_run_medians_us": run_medians,
    }


def bench_run_experiment(repeats: int, loop: dict) -> dict:
    """run_experiment (MCAP logging, metrics, run directory; no figures) on the default config."""
    from gpcbench.experiment import run_experiment

    cfg = default_config([])
    totals, loops = [], []
    with tempfile.TemporaryDirectory(prefix="bench-run-") as tmp:
        for i in range(repeats):
            t0 = time.perf_counter()
            res = run_experiment(cfg, Path(tmp) / str(i), report=False)
            totals.append(time.perf_counter() - t0)
            loops.append(res.metrics["timing"]["wall_time_s"])
            steps = res.metrics["steps"]
    loop_wall = float(np.median(loops))
    simulated = steps * cfg.simulation.sample_time
    return {
        "steps": steps, "total_s_median": float(np.median(totals)),
        "loop_with_logging_s_median": loop_wall, "loop_with_logging_s_all": loops,
        "realtime_factor": simulated / loop_wall,
        "realtime_factor_best": simulated / min(loops),
        "logging_per_step_us_best": (min(loops) - loop["wall_s_best"]) / steps * 1e6,
        "realtime_factor_whole_call": simulated / float(np.median(totals)),
        "logging_per_step_us": (loop_wall - loop["wall_s_median"]) / steps * 1e6,
        # issue 17.1: the run with its log against the same loop in memory
        "logging_ratio": loop_wall / loop["wall_s_median"],
        "logging_ratio_best": min(loops) / loop["wall_s_best"],
    }


def bench_cold(repeats: int) -> dict:
    """`gpcbench run` (default experiment, figures when the report module exists) and --help, cold."""
    cmd = gpcbench_cmd()
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    help_t, run_t, figures = [], [], []
    for _ in range(max(repeats, 5)):
        t0 = time.perf_counter()
        subprocess.run([*cmd, "--help"], env=env, stdout=subprocess.DEVNULL, check=True)
        help_t.append(time.perf_counter() - t0)
    with tempfile.TemporaryDirectory(prefix="bench-cold-") as tmp:
        for i in range(repeats):
            out = Path(tmp) / str(i)
            t0 = time.perf_counter()
            proc = subprocess.run([*cmd, "run", "--out", str(out)], env=env, capture_output=True, text=True)
            run_t.append(time.perf_counter() - t0)
            if proc.returncode != 0:
                raise SystemExit(f"bench: gpcbench run failed ({proc.returncode}): {proc.stderr[-500:]}")
            run_dir = next(out.iterdir())
            figures.append(sorted(p.name for p in (run_dir / "figures").glob("*")) if
                           (run_dir / "figures").is_dir() else [])
    imp = subprocess.run([sys.executable, "-X", "importtime", "-c", "import gpcbench.cli"], env=env,
                         capture_output=True, text=True)
    cli_import = None
    for line in imp.stderr.splitlines():
        m = re.match(r"import time:\s+\d+ \|\s+(\d+) \| gpcbench\.cli$", line)
        if m:
            cli_import = int(m.group(1)) / 1e6
    return {
        "run_s_median": float(np.median(run_t)), "run_s_best": min(run_t), "run_s_all": run_t,
        "figures": figures[0] if figures else [],
        "help_s_median": float(np.median(help_t)), "help_s_best": min(help_t), "help_s_all": help_t,
        "cli_import_s": cli_import, "command": [*cmd, "run", "--out", "<tmp>"],
    }


def bench_memory(duration: float) -> dict:
    """Peak RSS of `gpcbench run --set simulation.duration=...` in a child (RUSAGE_CHILDREN)."""
    cmd = gpcbench_cmd()
    wrapper = ("import resource, subprocess, sys, time\n"
               "t = time.perf_counter()\n"
               "r = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)\n"
               "print(r.returncode, time.perf_counter() - t,"
               " resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
               "sys.stderr.write(r.stderr.decode()[-500:])\n")
    with tempfile.TemporaryDirectory(prefix="bench-mem-") as tmp:
        args = [*cmd, "run", "--out", tmp, "-q", "--set", f"simulation.duration={duration:g}"]
        proc = subprocess.run([sys.executable, "-c", wrapper, *args], capture_output=True, text=True,
                              env={**os.environ, "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"})
        code, wall, rss_kb = proc.stdout.split()
        run_dir = next(Path(tmp).iterdir())
        metrics = json.loads((run_dir / "metrics.json").read_text())
        mcap_mb = (run_dir / "run.mcap").stat().st_size / 1e6
        figures = (run_dir / "figures").is_dir()
    if int(code) not in (0, 1):
        raise SystemExit(f"bench: the {duration:g} s run failed: {proc.stderr}")
    return {
        "simulated_s": duration, "status": metrics["status"], "steps": metrics["steps"],
        "peak_rss_mb": int(rss_kb) / 1024, "wall_s": float(wall), "figures": figures,
        "loop_wall_s": metrics["timing"]["wall_time_s"],
        "loop_realtime_factor": metrics["timing"]["realtime_factor"], "run_mcap_mb": mcap_mb,
    }


# --------------------------------------------------------------------------- peers


def _linear_problems(variant: str, N: int, n: int, warmup: int = 100):
    """Our whole step on n consecutive samples, and the linear problem each step solved.

    No = 0 and Nu = N, so that the problem is the plain finite-horizon one python-control
    states: outputs x_1..x_N, inputs u_0..u_{N-1}. Our steps are timed in their own pass
    (the peers run afterwards on the stored problems, each in its own loop). Returns
    (our step times [s], problems); a problem is (A, B, C, x, w, U, F, G, qu) with A, B
    the step's own discretized model and U our whole optimal sequence.
    """
    ctrl = make_controller(variant, N, No=0, Nu=N)
    states = trajectory_states(n + warmup)
    ours, problems = [], []
    for i, (t, x_hat, grid) in enumerate(states):
        w = grid.preview(t, DT, N)
        t0 = time.perf_counter()
        ctrl.step(x_hat, w)
        if i >= warmup:
            ours.append(time.perf_counter() - t0)
    ctrl = make_controller(variant, N, No=0, Nu=N)
    qu = float(PAPER[variant]["qu"])
    for i, (t, x_hat, grid) in enumerate(states):
        w = grid.preview(t, DT, N)
        out = ctrl.step(x_hat, w)
        if i < warmup:
            continue
        x, A, B, _ = ctrl.discrete_model(x_hat)  # the model this step solved with
        F, G = prediction_matrices(A, B, ctrl._C, N, incremental=ctrl.incremental)
        U, _ = solve_square_root(F, G, x, w.reshape(-1), 1.0, qu)  # the whole sequence
        assert np.allclose(U[: ctrl.nu], out.du if ctrl.incremental else out.u, rtol=1e-9, atol=1e-9)
        problems.append((A, B, ctrl._C.copy(), x, w, U, F, G, qu))
    return ours, problems


def bench_solve_ocp(variant: str, N: int, steps: int) -> dict:
    """python-control solve_ocp (SLSQP shooting), warm-started with the shifted previous inputs."""
    import warnings

    import control as ct

    ours, problems = _linear_problems(variant, N, steps, warmup=20)
    peer, err, rel_err, success = [], [], [], 0
    guess = None
    for A, B, C, x, w, U, _, _, qu in problems:
        nx, nu = B.shape
        # A clock state tau (tau+ = tau + 1) indexes the reference: the time-varying
        # criterion of GPC as an integral cost(x, u) of a time-invariant system.
        A_aug = np.zeros((nx + 2, nx + 2))
        A_aug[:nx, :nx] = A
        A_aug[nx, nx] = A_aug[nx, nx + 1] = A_aug[nx + 1, nx + 1] = 1.0
        B_aug = np.vstack([B, np.zeros((2, nu))])
        sys_d = ct.ss(A_aug, B_aug, np.eye(nx + 2), np.zeros((nx + 2, nu)), DT)
        qu2 = qu * qu

        def cost(xa, u, w=w, C=C, nx=nx, qu2=qu2):
            i = int(round(xa[nx]))
            val = qu2 * float(u @ u)
            if i >= 1:
                e = C @ xa[:nx] - w[i - 1]
                val += float(e @ e)
            return val

        def terminal(xa, u, w=w, C=C, nx=nx):
            e = C @ xa[:nx] - w[-1]
            return float(e @ e)

        x0 = np.concatenate([x, [0.0, 1.0]])
        timepts = np.arange(N + 1) * DT
        init = None if guess is None else np.hstack([guess[:, 1:], guess[:, -1:]])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t0 = time.perf_counter()
            res = ct.optimal.solve_ocp(sys_d, timepts, x0, cost, terminal_cost=terminal,
                                       initial_guess=init, print_summary=False)
            peer.append(time.perf_counter() - t0)
        guess = np.asarray(res.inputs)
        success += bool(res.success)
        d = float(np.max(np.abs(guess[:, 0] - U[:nu])))
        err.append(d)
        rel_err.append(d / max(float(np.max(np.abs(U[:nu]))), 1e-12))
    return {
        "variant": variant, "N": N, "No": 0, "Nu": N, "peer": summary(peer), "ours": summary(ours),
        "ratio_median": float(np.median(peer) / np.median(ours)),
        "first_move_abs_error_max": float(np.max(err)),
        "first_move_rel_error_median": float(np.median(rel_err)),
        "reported_success": f"{success}/{len(peer)}",
        "method": "control.optimal.solve_ocp, discrete-time shooting, SLSQP, shifted warm start",
    }


class _QuietStdout:
    """Silence C-level writes to stdout (OSQP's polishing notice) inside the block."""

    def __enter__(self):
        sys.stdout.flush()
        self._saved = os.dup(1)
        self._null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(self._null, 1)
        return self

    def __exit__(self, *exc):
        os.dup2(self._saved, 1)
        os.close(self._saved)
        os.close(self._null)


def bench_osqp(variant: str, N: int, steps: int, tight: bool) -> dict:
    """OSQP on the condensed QP min ½UᵀHU + qᵀU, H = 2(GᵀQy²G + Qu²) updated every step.

    ``tight=False``: H and q as they are, default settings (eps 1e-3). At this cost scale
    (entries of H from ~1e-10 to 1e-2) the residuals pass eps at the first check (25
    iterations), far from the optimum. ``tight=True``: the objective scaled by 1/max|H|
    (same minimizer) and eps 1e-6 with polishing, which converges.
    """
    import osqp
    import scipy.sparse as sp

    ours, problems = _linear_problems(variant, N, steps)
    peer, err, rel_err, statuses = [], [], [], {}
    prob = None
    settings = {"verbose": False}
    if tight:
        settings.update(eps_abs=1e-6, eps_rel=1e-6, polishing=True)
    for _, _, _, x, w, U, F, G, qu in problems:
        M = G.shape[1]
        t0 = time.perf_counter()
        H = 2.0 * (G.T @ G)
        H[np.diag_indices(M)] += 2.0 * qu * qu
        q = 2.0 * (G.T @ (F @ x - w.reshape(-1)))
        if tight:
            scale = 1.0 / float(np.max(np.abs(H)))
            H *= scale
            q *= scale
        if prob is None:
            P = sp.triu(sp.csc_matrix(np.ones((M, M))), format="csc")
            rows, cols = P.indices, np.repeat(np.arange(M), np.diff(P.indptr))
            prob = osqp.OSQP()
            prob.setup(sp.csc_matrix((H[rows, cols], P.indices, P.indptr), shape=(M, M)), q,
                       sp.eye(M, format="csc"), np.full(M, -np.inf), np.full(M, np.inf), **settings)
        else:
            prob.update(Px=H[rows, cols], q=q)
        with _QuietStdout():
            res = prob.solve(raise_error=False)
        peer.append(time.perf_counter() - t0)
        statuses[res.info.status] = statuses.get(res.info.status, 0) + 1
        nu = U.size // N
        d = float(np.max(np.abs(res.x[:nu] - U[:nu])))
        err.append(d)
        rel_err.append(d / max(float(np.max(np.abs(U[:nu]))), 1e-12))
    return {
        "variant": variant, "N": N, "No": 0, "Nu": N, "settings": "scaled, eps 1e-6 + polish" if tight
        else "default (eps 1e-3)", "peer": summary(peer), "ours": summary(ours),
        "ratio_median": float(np.median(peer) / np.median(ours)),
        "first_move_abs_error_max": float(np.max(err)),
        "first_move_rel_error_median": float(np.median(rel_err)),
        "status_counts": statuses,
    }


# --------------------------------------------------------------------------- other scripts


def bench_planning(repeats: int) -> dict:
    """The 2.5 s plan of configs/examples/plan.yaml's move with two obstacles, and without them.

    Alternated in one process, best of `repeats` each (planning is deterministic: the spread is
    the machine's other tenants); issue 16's target is the ratio with / without <= 3.
    """
    from gpcbench.build import _plan_cached
    from gpcbench.config import ExperimentConfig

    cfg = ExperimentConfig.model_validate({"plan": {
        "start": [-0.08, -0.06, 0.0], "end": [0.08, 0.06, 0.05], "duration": 2.5,
        "obstacles": [{"type": "circle", "center": [0.0, 0.0], "radius": 0.02},
                      {"type": "box", "center": [0.05, -0.06], "size": [0.03, 0.02], "angle": 0.5}]}})
    assert cfg.plan is not None
    free = cfg.plan.model_copy(update={"obstacles": ()})
    times: dict[str, list[float]] = {"obstacles": [], "free": []}
    for _ in range(repeats):
        for key, plan in (("obstacles", cfg.plan), ("free", free)):
            _plan_cached.cache_clear()
            t0 = time.perf_counter()
            _plan_cached(plan, cfg.robot, cfg.simulation.sample_time)
            times[key].append(time.perf_counter() - t0)
    best = {k: min(v) for k, v in times.items()}
    return {"plan_2_5s_two_obstacles_s": best["obstacles"], "plan_2_5s_free_s": best["free"],
            "ratio": best["obstacles"] / best["free"], "repeats": repeats}


def bench_plan_200(repeats: int) -> dict:
    """The 200-sample plan: configs/examples/plan.yaml's move with plan.duration = 4.0 s (N 200 -> 15).

    Best of `repeats` (planning is deterministic: the spread is the machine's other tenants),
    median beside it; issue 17's target is <= 0.3 s. Also the 2.5 s plan of the same move in
    the same rounds, whose ratio shows the growth in N (linear solves: N solves of O(N) each).
    """
    from gpcbench.build import _plan_cached
    from gpcbench.config.load import load_config

    cfgs = {n: load_config(ROOT / "configs" / "examples" / "plan.yaml", [f"plan.duration={d}"])
            for n, d in ((200, 4.0), (125, 2.5))}
    times: dict[int, list[float]] = {200: [], 125: []}
    solves = 0
    for _ in range(repeats):
        for n, cfg in cfgs.items():
            assert cfg.plan is not None
            _plan_cached.cache_clear()
            t0 = time.perf_counter()
            plan = _plan_cached(cfg.plan, cfg.robot, cfg.simulation.sample_time)
            times[n].append(time.perf_counter() - t0)
            if n == 200:
                solves = int(plan.horizons.size)
    return {"plan_200_samples_s": min(times[200]), "plan_200_samples_median_s": float(np.median(times[200])),
            "plan_125_samples_s": min(times[125]), "ratio_200_125": min(times[200]) / min(times[125]),
            "solves": solves, "repeats": repeats}


def bench_script(name: str, args: list[str], timeout: float) -> dict:
    """Run benchmarks/<name> with --json into a temp file; {"skipped": why} when absent or failing."""
    path = ROOT / "benchmarks" / name
    if not path.exists():
        return {"skipped": f"{name} not present"}
    with tempfile.TemporaryDirectory(prefix="bench-sub-") as tmp:
        out = Path(tmp) / "out.json"
        t0 = time.perf_counter()
        try:
            proc = subprocess.run([sys.executable, str(path), *args, "--json", str(out)],
                                  capture_output=True, text=True, timeout=timeout, cwd=ROOT)
        except subprocess.TimeoutExpired:
            return {"skipped": f"{name} timed out after {timeout:g} s"}
        if proc.returncode != 0 or not out.exists():
            return {"skipped": f"{name} exited {proc.returncode}: {proc.stderr.strip()[-300:]}"}
        result = json.loads(out.read_text())
        result["script_wall_s"] = time.perf_counter() - t0
        return result


# --------------------------------------------------------------------------- report


def git_state() -> dict:
    def git(*args):
        try:
            return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                                  timeout=10).stdout.strip()
        except (OSError, subprocess.TimeoutExpired):
            return ""
    return {"commit": git("rev-parse", "HEAD"), "dirty": bool(git("status", "--porcelain", "-uno"))}


def targets(res: dict) -> list[dict]:
    """Each target of the performance issue: measured value, limit, met."""
    out = []

    def add(name, value, op, limit, unit, median=None):
        met = None if value is None else (value <= limit if op == "<=" else value >= limit)
        out.append({"target": name, "value": value, "limit": f"{op} {limit:g} {unit}", "met": met,
                    "median_of_repeats": median})

    ctrl = {(c["variant"], c["N"]): c for c in res["controller"]}
    for variant in ("absolute", "incremental"):
        # Issue 17: long horizons linear in N (the whole step: composition, linearization,
        # discretization, prediction, solve), best round as for N = 10.
        for N, limit in ((50, 400), (100, 800)):
            c = ctrl.get((variant, N))
            if c:
                add(f"GPC step N={N} {variant}: median (best round)", min(c["step_round_medians_us"]), "<=",
                    limit, "us", c["step"]["median_us"])
        c10, c50 = ctrl.get((variant, 10)), ctrl.get((variant, 50))
        if c10 and c50:
            # Medians of the same rounds (interleaved), so a load change hits both alike.
            ratios = [b / a for a, b in zip(c10["step_round_medians_us"], c50["step_round_medians_us"],
                                            strict=False)]
            add(f"GPC step N=50 / N=10 {variant}: ratio (median of rounds)", float(np.median(ratios)), "<=", 5,
                "x")
    for variant in ("absolute", "incremental"):
        c = ctrl.get((variant, 10))
        if c:
            # Other tenants of the machine only ever add time: the least disturbed round of
            # >= 250 consecutive steps is the estimate of what the code costs; the median over
            # all samples is beside it in bench.json and in the table.
            add(f"GPC step N=10 {variant}: median (best round)", min(c["step_round_medians_us"]),
                "<=", 100, "us")
            add(f"GPC step N=10 {variant}: median (all samples)", c["step"]["median_us"], "<=", 100,
                "us")
            add(f"GPC step N=10 {variant}: p99 (all samples)", c["step"]["p99_us"], "<=", 300, "us")
            add(f"GPC step + observer N=10 {variant}: median (best round)",
                min(c["step_with_observer_round_medians_us"]), "<=", 100, "us")
    for c in res.get("constrained", []):
        add(f"constrained GPC step N=10 {c['variant']}, none active: ratio to unconstrained",
            c["ratio_inactive"], "<=", 1.1, "x")
        if c["ratio_active"] is not None:
            add(f"constrained GPC step N=10 {c['variant']}, active: ratio to unconstrained",
                c["ratio_active"], "<=", 1.5, "x")
        # The same as absolute overheads (paired per-sample differences), which do not shrink
        # when the unconstrained step gets faster: ~5 µs none active, ~35 µs active.
        add(f"constrained GPC step N=10 {c['variant']}, none active: overhead", c["overhead_inactive_us"],
            "<=", 5, "us")
        if c["overhead_active_us"] is not None:
            add(f"constrained GPC step N=10 {c['variant']}, active: overhead", c["overhead_active_us"],
                "<=", 35, "us")
    for p in res.get("peers", {}).get("solve_ocp", []):
        add(f"vs solve_ocp warm, N={p['N']} {p['variant']}: ratio", p["ratio_median"], ">=", 100, "x")
    if "loop" in res:
        lp = res["loop"]
        inloop = lp["controller_step_in_loop"]
        # What metrics.json reports as controller_step_*: observer + preview + GPC step, timed
        # by simulate() inside the running loop (plant, FK and safety between the steps).
        add("controller step in the default experiment's loop: median (best run)",
            min(lp["controller_step_in_loop_run_medians_us"]), "<=", 100, "us", inloop["median_us"])
        add("controller step in the default experiment's loop, issue 17: median (best run)",
            min(lp["controller_step_in_loop_run_medians_us"]), "<=", 70, "us", inloop["median_us"])
        add("the same loop with controller.compiled: always, issue 17: median (best run)",
            min(lp["controller_step_in_loop_compiled_run_medians_us"]), "<=", 70, "us",
            float(np.median(lp["controller_step_in_loop_compiled_run_medians_us"])))
        add("controller step in the default experiment's loop: p99 (all runs)", inloop["p99_us"], "<=",
            300, "us")
        add("closed loop (simulate), default experiment: real-time factor (best run)",
            lp["realtime_factor_best"], ">=", 50, "x", lp["realtime_factor"])
    if "run_experiment" in res:
        ex = res["run_experiment"]
        add("MCAP logging per sample, default experiment (best runs)", ex["logging_per_step_us_best"], "<=", 25,
            "us", ex["logging_per_step_us"])
        add("run with log / in memory, default experiment (best runs)", ex["logging_ratio_best"], "<=", 1.25, "x",
            ex["logging_ratio"])
    if "cold" in res:
        c = res["cold"]
        add("gpcbench run, cold, with figures (best run)", c["run_s_best"], "<=", 3, "s", c["run_s_median"])
        add("gpcbench --help, cold (best run)", c["help_s_best"], "<=", 0.5, "s", c["help_s_median"])
    if "planning" in res:
        add("plan 2.5 s with two obstacles / without: ratio (best runs)", res["planning"]["ratio"], "<=", 3, "x")
    if "plan_200" in res:  # issue 17.4: planning linear in N per solve
        p = res["plan_200"]
        add("plan of 200 samples, plan.yaml's move in 4 s (best run)", p["plan_200_samples_s"], "<=", 0.3, "s",
            p["plan_200_samples_median_s"])
    if "memory" in res:
        add(f"peak RSS, {res['memory']['simulated_s']:g} s simulated run", res["memory"]["peak_rss_mb"],
            "<=", 200, "MB")
    sweep = res.get("sweep", {})
    if len(sweep.get("runs", [])) == 2:  # benchmarks/bench_sweep.py: 1 and 2 workers, best of 3 each
        one, two = sweep["runs"]
        add(f"{sweep['variants']}-variant sweep, process pool 2 vs 1 worker", two["speedup"], ">=", 1.8, "x")
        add(f"{sweep['variants']}-variant sweep: the client's CPU per variant", two["client_cpu_ms_per_variant"],
            "<=", 5, "ms")
    tp = res.get("throughput", {})
    if "speedup_dask_2_vs_1" in tp:  # benchmarks/bench_sweep.py --throughput
        add(f"{tp['variants']}-variant sweep, LocalCluster 2 vs 1 worker", tp["speedup_dask_2_vs_1"], ">=", 1.8, "x")
        add(f"{tp['dry_run']['variants']}-variant --dry-run: CPU time", tp["dry_run"]["cpu_s"], "<=", 2, "s")
        add(f"{tp['dry_run']['variants']}-variant --dry-run: peak RSS", tp["dry_run"]["peak_rss_mb"], "<=", 200, "MB")
    return out


def print_table(res: dict) -> None:
    w = sys.stdout.write
    w("\nGPC controller step on the robot model (µs; median / p99 over "
      f"{res['controller'][0]['step']['samples']} steps)\n")
    head = f"{'variant':12s} {'N':>3s} " + " ".join(f"{s[:6]:>7s}" for s in STAGES)
    w(head + f" {'step':>13s} {'best':>6s} {'+obs':>13s} {'best':>6s}\n")
    for c in res["controller"]:
        st = " ".join(f"{c['stages'][s]['median_us']:7.1f}" for s in STAGES)
        so = c["step_with_observer"]
        w(f"{c['variant']:12s} {c['N']:3d} {st} {c['step']['median_us']:6.1f}/{c['step']['p99_us']:<6.0f}"
          f" {min(c['step_round_medians_us']):6.1f} {so['median_us']:6.1f}/{so['p99_us']:<6.0f}"
          f" {min(c['step_with_observer_round_medians_us']):6.1f}\n")
    w("(stages: medians over all samples; step, +obs (observer + preview + step): median/p99 over all\n"
      " samples, and the median of the least disturbed of the rounds of consecutive steps)\n")
    for c in res.get("constrained", []):
        act = c["active_steps"]
        w(f"constrained GPC {c['variant']} N={c['N']} (fast S, box {c['limit_N']:g} N, active on "
          f"{100 * c['active_fraction']:.0f} % of samples): unconstrained {c['unconstrained']['median_us']:.0f} µs, "
          f"none active {c['inactive']['median_us']:.0f} µs (x{c['ratio_inactive']:.2f}), active "
          f"{act['median_us'] if act else float('nan'):.0f} µs (x{c['ratio_active'] or float('nan'):.2f}); "
          f"iterations median {c['iterations_median_active']} max {c['iterations_max']}, "
          f"active set <= {c['active_set_max']}; overhead {c['overhead_active_us'] or float('nan'):.1f} µs; "
          f"engine fallbacks {c.get('engine_fallbacks', '?')} {c.get('engine_fallback_reasons', '')}\n")
        for key, label in (("daqp", "DAQP first"), ("goldfarb_idnani", "Goldfarb-Idnani (numpy) alone")):
            o = c.get(key)
            if o and o["active_steps"]:
                w(f"  same, {label}: active {o['active_steps']['median_us']:.0f} µs (x{o['ratio_active']:.2f}), "
                  f"overhead {o['overhead_active_us']:.1f} µs, iterations median {o['iterations_median_active']}\n")
    if "loop" in res:
        lp, ex = res["loop"], res.get("run_experiment", {})
        cs = lp["controller_step_in_loop"]
        w(f"\nclosed loop, default experiment ({lp['simulated_s']:g} s simulated + "
          f"{lp['settle_steps'] * DT:g} s settle): median {lp['wall_s_median'] * 1e3:.0f} ms = "
          f"{lp['realtime_factor']:.0f}x real time (best {lp['realtime_factor_best']:.0f}x; "
          f"{lp['per_sample_us']:.0f} µs/sample); controller step in the loop "
          f"{cs['median_us']:.0f}/{cs['p99_us']:.0f} µs (median/p99)\n")
        if ex:
            w(f"run_experiment with MCAP logging: loop {ex['loop_with_logging_s_median'] * 1e3:.0f} ms "
              f"({ex['realtime_factor']:.0f}x, best {ex['realtime_factor_best']:.0f}x), whole call "
              f"{ex['total_s_median'] * 1e3:.0f} ms; logging {ex['logging_per_step_us']:.0f} µs/step "
              f"(best {ex['logging_per_step_us_best']:.0f})\n")
    if "cold" in res:
        c = res["cold"]
        w(f"cold: gpcbench run {c['run_s_median']:.2f} s median, {c['run_s_best']:.2f} s best "
          f"(figures: {len(c['figures'])} files), --help {c['help_s_median']:.2f} s "
          f"(import gpcbench.cli {c['cli_import_s'] or 0:.3f} s)\n")
    if "memory" in res:
        m = res["memory"]
        w(f"{m['simulated_s']:g} s simulated run: peak RSS {m['peak_rss_mb']:.0f} MB, wall {m['wall_s']:.1f} s, "
          f"loop {m['loop_realtime_factor']:.0f}x real time, run.mcap {m['run_mcap_mb']:.0f} MB\n")
    for kind, rows in res.get("peers", {}).items():
        for p in rows:
            extra = f" [{p['settings']}]" if "settings" in p else ""
            w(f"peer {kind}{extra} {p['variant']} N={p['N']}: {p['peer']['median_us']:.0f} µs vs ours "
              f"{p['ours']['median_us']:.0f} µs -> {p['ratio_median']:.1f}x; first move off by up to "
              f"{p['first_move_abs_error_max']:.3g} N (median rel. {p['first_move_rel_error_median']:.1e})\n")
    sweep = res.get("sweep")
    if sweep and "runs" in sweep:
        runs = ", ".join(f"{r['workers']} worker(s) {r['wall_time_s']:.2f} s (x{r['speedup']:.2f})"
                         for r in sweep["runs"])
        w(f"sweep ({sweep['variants']} variants, benchmarks/bench_sweep.py): {runs}\n")
    elif sweep:
        w(f"sweep: {sweep}\n")
    report = res.get("report")
    if report and "write_report_s" in report:
        w(f"report (benchmarks/bench_report.py, {report.get('run_mcap_MB', '?')} MB run.mcap): "
          f"write_report {report['write_report_s']['median']:.2f} s, cold CLI "
          f"{report.get('cli_cold_s', float('nan')):.2f} s\n")
    elif report:
        w(f"report: {report}\n")
    sc = res.get("scaling")
    if sc:
        w(f"\nstep time vs N ({sc['variant']}, µs median): N " + " ".join(f"{n:>7d}" for n in sc["horizons"]) + "\n")
        for name, ys in (("ours (auto)", sc["ours_us"]), ("dense QR", sc["dense_qr_us"]),
                         *((k, v["us"]) for k, v in sc["peers"].items())):
            w(f"  {name:28s}" + " ".join(f"{y:7.0f}" for y in ys) + "\n")
        if sc["skipped_peers"]:
            w(f"  not installed (skipped): {', '.join(sc['skipped_peers'])}\n")
    w("\ntargets\n")
    width = max(len(t["target"]) for t in res["targets"]) if res["targets"] else 10
    w(f"  {'target':{width}s} | {'measured':>9s} | {'limit':>11s} | met/gap\n")
    for t in res["targets"]:
        value = "-" if t["value"] is None else f"{t['value']:.3g}"
        if t["met"] is None:
            flag = "n/a"
        elif t["met"]:
            flag = "met"
        else:  # how far off: measured over the limit (>= targets: limit over measured)
            lim = float(t["limit"].split()[1])
            flag = f"GAP {t['value'] / lim if t['limit'].startswith('<=') else lim / t['value']:.2f}x"
        median = "" if t.get("median_of_repeats") is None else f"  (median of repeats {t['median_of_repeats']:.3g})"
        w(f"  {t['target']:{width}s} | {value:>9s} | {t['limit']:>11s} | {flag}{median}\n")
    w("  (best = least disturbed repeat: other tenants of this 2-core machine only add time)\n")
    load = res["meta"]["loadavg"]
    w(f"\nload average before/after: {load['before']} / {load['after']} on {res['meta']['cpus']} cores\n")


def main(argv: list[str] | None = None) -> int:
    """Run the suite; print the table and write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "bench.json", help="JSON output (bench.json)")
    parser.add_argument("--quick", action="store_true", help="few samples, skip the slow parts (smoke run)")
    parser.add_argument("--steps", type=int, default=2000, help="timed controller steps per case")
    parser.add_argument("--horizons", type=int, nargs="+", default=[10, 20, 50, 100])
    parser.add_argument("--history", type=Path, default=ROOT / "benchmarks" / "history.csv",
                        help="CSV that each run appends a row to")
    parser.add_argument("--plot", type=Path, default=ROOT / "bench_scaling.png",
                        help="plot of step time against N")
    parser.add_argument("--memory-duration", type=float, default=600.0, help="simulated seconds [s]")
    parser.add_argument("--skip", nargs="*", default=[],
                        choices=["loop", "cold", "memory", "peers", "sweep", "report", "scaling"])
    args = parser.parse_args(argv)
    steps, warmup = (200, 50) if args.quick else (args.steps, 300)
    skip = set(args.skip) | ({"memory", "sweep", "report"} if args.quick else set())

    res: dict = {"meta": {
        "date_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "python": platform.python_version(), "numpy": np.__version__,
        "platform": platform.platform(), "cpus": os.cpu_count(),
        "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        "loadavg": {"before": [round(v, 2) for v in os.getloadavg()]}, "git": git_state(),
        "command": "make bench  (= .venv/bin/python benchmarks/run.py --out bench.json)",
        "quick": args.quick,
    }}
    import scipy

    res["meta"]["scipy"] = scipy.__version__
    # The Riccati kernel is compiled (or loaded from numba's cache) here, never inside a timing.
    res["meta"]["riccati_kernel_load_s"] = compile_kernel()
    # The model stages' kernels likewise (control/sample_kernel.py).
    res["meta"]["sample_kernel_load_s"] = sample_model.compile_kernel()
    res["meta"]["qp_kernel_load_s"] = compile_qp_kernel()
    t_start = time.perf_counter()
    with threadpool_limits(limits=1, user_api="blas"), np.errstate(all="ignore"):
        res["controller"] = bench_controllers(
            [(v, n) for v in ("absolute", "incremental") for n in args.horizons], steps, warmup)
        res["constrained"] = bench_constrained(10, steps, warmup)
        if "peers" not in skip:
            n_ocp = 20 if args.quick else 100
            n_osqp = steps
            res["peers"] = {
                "solve_ocp": [bench_solve_ocp(v, 10, n_ocp) for v in ("absolute", "incremental")],
                "osqp": [bench_osqp(v, n, n_osqp, tight) for v in ("absolute", "incremental")
                         for n in args.horizons if n <= 50 for tight in (False, True)],
            }
        if "scaling" not in skip:
            horizons = (10, 20, 50) if args.quick else scaling.HORIZONS
            res["scaling"] = scaling.bench_scaling(make_controller, trajectory_states, DT, 40 if args.quick else 400,
                                                   horizons)
            if "peers" not in skip:
                scaling.add_osqp_curve(res["scaling"], bench_osqp, 40 if args.quick else 400)
    if "loop" not in skip:
        res["loop"] = bench_loop(3 if args.quick else 15)
        res["run_experiment"] = bench_run_experiment(2 if args.quick else 9, res["loop"])
    if "cold" not in skip:
        res["cold"] = bench_cold(1 if args.quick else 5)
    if "memory" not in skip:
        res["memory"] = bench_memory(args.memory_duration)
    if "planning" not in skip:
        res["planning"] = bench_planning(1 if args.quick else 3)
        res["plan_200"] = bench_plan_200(1 if args.quick else 5)
    if "sweep" not in skip:
        res["sweep"] = bench_script("bench_sweep.py", [], timeout=900)
        res["throughput"] = bench_script("bench_sweep.py", ["--throughput", "200"], timeout=1800)
    if "report" not in skip:
        res["report"] = bench_script("bench_report.py", [], timeout=900)
    res["meta"]["loadavg"]["after"] = [round(v, 2) for v in os.getloadavg()]
    res["meta"]["bench_wall_s"] = time.perf_counter() - t_start
    res["targets"] = targets(res)
    args.out.write_text(json.dumps(res, indent=2) + "\n", encoding="utf-8")
    print_table(res)
    print(f"\nwrote {args.out}")
    if "scaling" in res:
        print(f"wrote {scaling.plot_scaling(res['scaling'], args.plot)}")
    if not args.quick:
        scaling.append_history(args.history, res["meta"], res["targets"])
        print(f"appended a row to {args.history}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
