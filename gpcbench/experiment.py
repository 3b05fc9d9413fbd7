"""One closed-loop experiment from config to a complete run directory.

:func:`run_experiment` builds the numerics, runs :func:`gpcbench.simulate.simulate`
with two callbacks (the MCAP logger and the metrics accumulator), and writes
``config.yaml``, ``meta.json``, ``run.mcap`` and ``metrics.json`` into a
temporary directory that is renamed when complete. A run stopped by the
safety logic, a signal or an unexpected error still leaves a readable
``run.mcap`` and a ``metrics.json`` whose status says what happened.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gpcbench.build import build_experiment, controller_label
from gpcbench.config import ExperimentConfig
from gpcbench.log import rundir
from gpcbench.log.recorder import McapRecorder
from gpcbench.metrics import MetricsAccumulator
from gpcbench.simulate import StepRecord, simulate


@dataclass
class RunResult:
    """What :func:`run_experiment` returns."""

    run_dir: Path
    metrics: dict
    status: str


def run_experiment(
    cfg: ExperimentConfig,
    out: str | Path = "runs",
    *,
    name: str | None = None,
    argv: list[str] | None = None,
    progress: Callable[[StepRecord], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    report: bool = False,
) -> RunResult:
    """Run one closed-loop experiment and write its run directory.

    Parameters
    ----------
    cfg : ExperimentConfig
        Validated config.
    out : str or Path
        Parent folder of the run directory.
    name : str, optional
        Run name (default ``cfg.name``); letters, digits, '.', '_', '-'.
    argv : list of str, optional
        Command line recorded in meta.json.
    progress : callable, optional
        Extra per-sample callback (progress bars).
    should_stop : callable, optional
        Polled every sample; True ends the run as ``interrupted``.
    report : bool
        Draw the single-run report into ``figures/`` at the end.

    Returns
    -------
    RunResult
        The final run directory, the metrics dict and the status.
    """
    from threadpoolctl import threadpool_limits

    from gpcbench.log.runlog import RunLogger

    run_name = rundir.check_run_name(name or cfg.name)
    controller = controller_label(cfg)
    sha = cfg.sha256()
    base_name = f"{rundir.utc_stamp()}_{run_name}_{sha[:8]}"
    config_yaml = cfg.to_yaml()
    temp = rundir.make_temp_dir(out)
    meta = rundir.base_meta(seed=cfg.simulation.seed, argv=argv, config_sha256=sha, name=run_name,
                            controller=controller)
    meta["run_id"] = base_name
    (temp / "config.yaml").write_text(config_yaml, encoding="utf-8")
    rundir.write_json(temp / "meta.json", meta)

    metrics_acc = MetricsAccumulator(cfg.simulation.sample_time, cfg.simulation.steady_state_window)
    status, reason = "failed", None
    wall = 0.0
    failure_trace = None
    try:
        exp = build_experiment(cfg)
        t_ref = np.arange(exp.n_steps) * exp.dt
        ref_xz = np.atleast_2d(exp.reference.evaluate(t_ref)[0])[:, :2]
        run_meta = {"run_id": base_name, "controller": controller, "seed": str(cfg.simulation.seed),
                    "config_sha256": sha, "git_commit": str(meta["git"]["commit"]),
                    "gpcbench_version": str(meta["gpcbench_version"]), "name": run_name}
        with RunLogger(temp / "run.mcap", sample_time=exp.dt, metadata=run_meta,
                       attachments={"config.yaml": ("application/yaml", config_yaml.encode())}) as logger:
            recorder = McapRecorder(logger, cfg, ref_xz)
            callbacks: list[Callable[[StepRecord], None]] = [recorder, metrics_acc]
            if progress is not None:
                callbacks.append(progress)

            def on_step(rec: StepRecord) -> None:
                for cb in callbacks:
                    cb(rec)

            logger.log_event(0, 2, f"run started: {controller}, {exp.n_steps} samples of {exp.dt:g} s")
            # One BLAS thread: small solves are several times slower with two (performance.md §6).
            with threadpool_limits(limits=1, user_api="blas"), np.errstate(all="ignore"):
                t0 = time.perf_counter()
                try:
                    sim = simulate(exp.plant, exp.robot, exp.observer, exp.policy, exp.reference, exp.safety,
                                   exp.n_steps, exp.dt, callback=on_step, should_stop=should_stop,
                                   settle_steps=exp.settle_steps)
                    status, reason = sim.status, sim.stop_reason
                except KeyboardInterrupt:
                    status, reason = "interrupted", "interrupted by signal"
                finally:
                    wall = time.perf_counter() - t0
            last = max(metrics_acc.steps - 1, 0)
            level = 2 if status == "completed" else 4
            logger.log_event(last, level, f"run ended: {status}" + (f" ({reason})" if reason else ""))
    except Exception as exc:  # any unexpected failure still leaves metrics.json saying so
        status, reason = "failed", f"{type(exc).__name__}: {exc}"
        failure_trace = traceback.format_exc()
    metrics = metrics_acc.result(status=status, stop_reason=reason, controller=controller, wall_time_s=wall)
    rundir.write_json(temp / "metrics.json", metrics)
    if report and (temp / "run.mcap").exists() and status in ("completed", "safety_stop"):
        try:
            from gpcbench.report import write_report

            write_report([temp], out=temp / "figures")
        except Exception as exc:  # a plotting problem must not lose the run
            meta["report_error"] = f"{type(exc).__name__}: {exc}"
    meta.update(status=status, stop_reason=reason, finished_utc=rundir.utc_iso(), steps=metrics_acc.steps)
    if failure_trace:
        meta["traceback"] = failure_trace
    rundir.write_json(temp / "meta.json", meta)
    final = rundir.finalize(temp, out, base_name)
    return RunResult(run_dir=final, metrics=metrics, status=status)
