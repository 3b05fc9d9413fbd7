"""One closed-loop experiment: in memory (:func:`simulate_experiment`) or to a run directory.

The wiring build -> :func:`gpcbench.simulate.simulate` with callbacks -> metrics exists once, in
:class:`ClosedLoop`. :func:`simulate_experiment` runs it and returns the arrays;
:func:`run_experiment` runs it with the MCAP logger as one more callback and writes
``config.yaml``, ``meta.json``, ``run.mcap`` and ``metrics.json`` (and ``loop.json``, the linearized
loop, when analysed) into a temporary directory
that is renamed when complete. A run stopped by the safety logic, a signal or an unexpected
error still leaves a readable ``run.mcap`` and a ``metrics.json`` whose status says what
happened.
"""

from __future__ import annotations

import dataclasses
import shutil
import time
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from gpcbench.build import Experiment, build_experiment, controller_label
from gpcbench.config import ExperimentConfig
from gpcbench.control.observer import observer_report
from gpcbench.errors import GpcbenchError
from gpcbench.log import RunLogger, rundir
from gpcbench.log.live import Pacer
from gpcbench.log.recorder import McapRecorder
from gpcbench.metrics import MetricsAccumulator
from gpcbench.results import RunResult, SimulationResult, TraceRecorder
from gpcbench.simulate import NUMERICAL_FAULTS, StepRecord, simulate

__all__ = ["ClosedLoop", "McapRecorder", "RunResult", "SimulationResult", "run_experiment", "simulate_experiment"]

Callback = Callable[[StepRecord], None]


class ClosedLoop:
    """One experiment built from its config and run once in memory: the one wiring of the loop.

    Builds the numerics (:func:`gpcbench.build.build_experiment`), runs
    :func:`gpcbench.simulate.simulate` with the metrics accumulator and the array recorder as
    callbacks (plus any given), one BLAS thread and floating-point warnings off, and returns a
    :class:`SimulationResult`. :func:`simulate_experiment`, :func:`run_experiment` and the
    golden-result and claims tests all run experiments through it.

    Parameters
    ----------
    cfg : ExperimentConfig
        Validated config.

    Examples
    --------
    >>> import gpcbench
    >>> cfg = gpcbench.load_config({"trajectory": {"type": "point", "duration": 0.4, "hold": 0.2},
    ...                             "simulation": {"steady_state_window": 0.1, "settle_time": 0.1}})
    >>> loop = ClosedLoop(cfg)
    >>> loop.build().n_steps
    30
    >>> loop.run().status
    'completed'
    """

    def __init__(self, cfg: ExperimentConfig, *, analyze: bool = False) -> None:
        self.cfg = cfg
        self.controller = controller_label(cfg)
        self.analyze = bool(analyze)
        self.experiment: Experiment | None = None
        self.metrics = MetricsAccumulator(cfg.simulation.sample_time, cfg.simulation.steady_state_window)
        self.trace = TraceRecorder(int(round(cfg.total_time / cfg.simulation.sample_time)))
        self.wall_time = 0.0
        """Wall-clock time of the loop [s]."""
        self.stability: dict[str, float | None] | None = None
        """The ``stability`` section once :meth:`run` has analysed the loop (None: not analysed)."""
        self.stability_error: str | None = None
        """Why the loop could not be analysed, or None."""
        self.analysis: Any = None
        """The :class:`~gpcbench.analysis.LoopAnalysis` once analysed (its record is ``loop.json``)."""

    def build(self) -> Experiment:
        """Build the numeric objects (once) and return them."""
        if self.experiment is None:
            self.experiment = build_experiment(self.cfg)
            limits = getattr(getattr(self.experiment.policy, "controller", None), "constraints", None)
            bounds = None
            if limits is not None:  # the constrained GPC: its metrics section measures against these
                rate = None if limits.rate_dt is None else limits.rate_dt / limits.dt
                bounds = (limits.lo, limits.hi, rate)
            sim = self.cfg.simulation
            self.metrics = MetricsAccumulator(sim.sample_time, sim.steady_state_window, bounds,
                                              count_size=self.experiment.plant.resolution)
        return self.experiment

    def _analyze(self) -> None:
        """Compute the stability section (GPC only; a PSD loop stays unanalysed, without a warning)."""
        if not self.analyze or self.cfg.controller.type != "gpc":
            return
        from gpcbench.analysis import analyze_loop  # python-control: imported only when analysing

        try:
            self.analysis = analyze_loop(self.cfg, experiment=self.experiment)
            self.stability = dict(self.analysis.metrics())
        except (GpcbenchError, *NUMERICAL_FAULTS) as exc:
            self.stability_error = f"{type(exc).__name__}: {exc}".splitlines()[0]

    def run(self, callbacks: Sequence[Callback] = (), should_stop: Callable[[], bool] | None = None
            ) -> SimulationResult:
        """Run the loop; a KeyboardInterrupt ends it as ``interrupted``.

        Parameters
        ----------
        callbacks : sequence of callable, optional
            Called with each :class:`~gpcbench.simulate.StepRecord` after the metrics and arrays
            have taken it (logging, progress bars).
        should_stop : callable, optional
            Polled every sample; True ends the run as ``interrupted``.

        Returns
        -------
        SimulationResult
        """
        exp = self.build()
        sinks: tuple[Callback, ...] = (self.metrics, self.trace, *callbacks)

        def on_step(rec: StepRecord) -> None:
            for sink in sinks:
                sink(rec)

        status, reason = "failed", None
        # One BLAS thread: small solves are several times slower with two (performance.md §6).
        with threadpool_limits(limits=1, user_api="blas"), np.errstate(all="ignore"):
            t0 = time.perf_counter()
            try:
                outcome = simulate(exp.plant, exp.robot, exp.observer, exp.policy, exp.reference, exp.safety,
                                   exp.n_steps, exp.dt, callback=on_step, should_stop=should_stop,
                                   settle_steps=exp.settle_steps)
                status, reason = outcome.status, outcome.stop_reason
            except KeyboardInterrupt:
                status, reason = "interrupted", "interrupted by signal"
            finally:
                self.wall_time = time.perf_counter() - t0
            if status != "interrupted":
                self._analyze()
        return self.result(status, reason)

    @property
    def steps(self) -> int:
        """Samples recorded so far."""
        return self.metrics.steps

    def result(self, status: str, stop_reason: str | None) -> SimulationResult:
        """Return the samples recorded so far, their metrics and the given status."""
        metrics = self.metrics.result(status=status, stop_reason=stop_reason, controller=self.controller,
                                      wall_time_s=self.wall_time, stability=self.stability)
        if self.experiment is not None:
            metrics["observer"] = {"type": self.cfg.controller.observer.type,
                                   **observer_report(self.experiment.observer, self.experiment.dt)}
        if self.stability_error is not None:
            metrics["warnings"].append(f"stability: the loop could not be analysed ({self.stability_error})")
            metrics["health"]["warning_count"] = len(metrics["warnings"])
        return self.trace.result(metrics, status, stop_reason)


def simulate_experiment(cfg: ExperimentConfig, *, callbacks: Sequence[Callback] = (),
                        should_stop: Callable[[], bool] | None = None, analyze: bool = False) -> SimulationResult:
    """Run one closed-loop experiment in memory (no files) and return its arrays and metrics.

    Parameters
    ----------
    cfg : ExperimentConfig
        Validated config (:func:`gpcbench.load_config`, :func:`gpcbench.replace`).
    callbacks : sequence of callable, optional
        Extra per-sample callbacks, each called with a :class:`~gpcbench.simulate.StepRecord`.
    should_stop : callable, optional
        Polled every sample; True ends the run as ``interrupted``.
    analyze : bool, optional
        Also linearize the loop and fill the ``stability`` metrics (GPC only; about 0.3 s, two to
        three times the simulation of the paper case; default off).

    Returns
    -------
    SimulationResult
        ``time`` (n,), ``outputs`` (n, 3), ``reference`` (n, 3), ``inputs`` (n, 4),
        ``states`` (n, 6), ``estimate`` (n, 9), ``metrics`` (as metrics.json), ``status``,
        ``stop_reason``.

    Examples
    --------
    >>> import gpcbench
    >>> cfg = gpcbench.load_config({"trajectory": {"type": "point", "duration": 0.4, "hold": 0.2},
    ...                             "simulation": {"steady_state_window": 0.1, "settle_time": 0.1}})
    >>> sim = simulate_experiment(cfg)
    >>> sim.status, sim.time.shape, sim.metrics["controller"]
    ('completed', (30,), 'gpc-incremental')
    >>> error_mm = 1e3 * abs(sim.outputs[:, :2] - sim.reference[:, :2]).max()
    >>> bool(error_mm == sim.metrics["tracking"]["position_max_mm"] or error_mm < 10.0)
    True
    """
    return ClosedLoop(cfg, analyze=analyze).run(callbacks, should_stop)


def run_experiment(
    cfg: ExperimentConfig,
    out: str | Path = "runs",
    *,
    name: str | None = None,
    argv: list[str] | None = None,
    progress: Callback | None = None,
    should_stop: Callable[[], bool] | None = None,
    report: bool = True,
    sink: Callable[[str, int, bytes], None] | None = None,
    pace: float = 0.0,
    analyze: bool = False,
    report_progress: Callable[[str, int, int], None] | None = None,
    log_time: str = "wall",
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
        Draw the single-run report into ``figures/`` at the end (the default, as ``gpcbench run``).
    sink : callable, optional
        ``sink(topic, log_time_ns, data)`` gets every run.mcap message as it is written, e.g.
        :meth:`gpcbench.log.live.LiveServer.publish` (``gpcbench run --live``).
    pace : float >= 0, optional
        Hold the loop to wall-clock time × `pace` (1: real time; default 0: as fast as possible).
    analyze : bool, optional
        Linearize the loop after the run and fill the ``stability`` metrics and their warnings
        (GPC only; the default, as ``gpcbench run``; sweeps turn it on only for a gate on a
        ``stability.*`` key).
    report_progress : callable, optional
        ``report_progress(figure, done, total)`` while the report is drawn
        (:func:`gpcbench.report.write_report`'s ``progress``).
    log_time : {"wall", "sim"}, optional
        run.mcap log times: ``"wall"`` (default) from the run's wall-clock start (kept in
        meta.json as ``log_time_start_ns``), ``"sim"`` simulated time from 0 (files of two runs
        of one config then differ only in measured timings).

    Returns
    -------
    RunResult
        The final run directory, the status, the metrics dict and the :class:`SimulationResult`.

    Examples
    --------
    >>> import gpcbench, tempfile
    >>> cfg = gpcbench.load_config({"trajectory": {"type": "point", "duration": 0.4, "hold": 0.2},
    ...                             "simulation": {"steady_state_window": 0.1, "settle_time": 0.1}})
    >>> res = run_experiment(cfg, out=tempfile.mkdtemp(), report=False)
    >>> res.status, sorted(p.name for p in res.run_dir.iterdir())
    ('completed', ['config.yaml', 'meta.json', 'metrics.json', 'run.mcap'])
    """
    if log_time not in ("wall", "sim"):
        raise ValueError(f"log_time must be 'wall' or 'sim', got {log_time!r}")
    run_name = rundir.check_run_name(name or cfg.name)
    controller = controller_label(cfg)
    sha = cfg.sha256()
    base_name = f"{rundir.utc_stamp()}_{run_name}_{sha[:8]}"
    config_yaml = cfg.to_yaml()
    temp = rundir.make_temp_dir(out)
    try:
        meta = rundir.base_meta(seed=cfg.simulation.seed, argv=argv, config_sha256=sha, name=run_name,
                                controller=controller)
        meta["run_id"] = base_name
        meta["log_time_start_ns"] = time.time_ns() if log_time == "wall" else 0
        (temp / "config.yaml").write_text(config_yaml, encoding="utf-8")
        rundir.write_json(temp / "meta.json", meta)

        loop = ClosedLoop(cfg, analyze=analyze)
        status, reason = "failed", None
        failure_trace = None
        try:
            exp = loop.build()
            t_ref = np.arange(exp.n_steps) * exp.dt
            ref_xz = np.atleast_2d(exp.reference.evaluate(t_ref)[0])[:, :2]
            run_meta = {"run_id": base_name, "controller": controller, "seed": str(cfg.simulation.seed),
                        "config_sha256": sha, "git_commit": str(meta["git"]["commit"]),
                        "gpcbench_version": str(meta["gpcbench_version"]), "name": run_name}
            config_attachment = {"config.yaml": ("application/yaml", config_yaml.encode())}
            with RunLogger(temp / "run.mcap", sample_time=exp.dt, metadata=run_meta, sink=sink,
                           start_ns=meta["log_time_start_ns"], attachments=config_attachment) as logger:
                geo = cfg.robot.geometry
                recorder = McapRecorder(logger, ref_xz, guide_half_distance_x=geo.guide_half_distance_x,
                                        guide_half_distance_z=geo.guide_half_distance_z, arm_length=geo.arm_length,
                                        stroke=geo.stroke, max_drive_force=cfg.simulation.safety.max_drive_force)
                callbacks: list[Callback] = [recorder]
                if progress is not None:
                    callbacks.append(progress)
                if pace > 0:
                    pacer, dt = Pacer(pace), exp.dt

                    def hold(rec: StepRecord) -> None:  # sample k is due at k dt / pace
                        pacer.wait(rec.k * dt, should_stop)

                    callbacks.append(hold)
                logger.log_event(0, 2, f"run started: {controller}, {exp.n_steps} samples of {exp.dt:g} s")
                simulation = loop.run(callbacks, should_stop)
                status, reason = simulation.status, simulation.stop_reason
                level = 2 if status == "completed" else 4
                ended = f"run ended: {status}" + (f" ({reason})" if reason else "")
                logger.log_event(max(loop.steps - 1, 0), level, ended)
        except OSError:  # the disk is full or gone: the log cannot be whole, so no run directory appears
            raise
        except Exception as exc:  # any unexpected failure still leaves metrics.json saying so
            status, reason = "failed", f"{type(exc).__name__}: {exc}"
            failure_trace = traceback.format_exc()
            simulation = loop.result(status, reason)
        metrics = simulation.metrics
        # The report reads the run's metrics.json (status, numbers): write it before drawing, and
        # again below if a signal while drawing changes the status.
        rundir.write_json(temp / "metrics.json", metrics)
        if loop.analysis is not None:  # the linearized loop, for the report's Bode/Nyquist figure
            rundir.write_json(temp / "loop.json", loop.analysis.record())
        # The loop's per-sample buffers (metrics accumulator, trace) are not needed any more:
        # freed before drawing, which reads everything back from run.mcap (peak memory).
        steps = loop.steps
        del loop
        report_error = None
        if report and (temp / "run.mcap").exists() and status in ("completed", "safety_stop"):
            try:
                from gpcbench.report import write_report  # matplotlib: imported only when drawing

                write_report([temp], out=temp / "figures", progress=report_progress)
            except KeyboardInterrupt:  # a second signal while drawing: the figures written so far are whole
                status, reason = "interrupted", "interrupted by signal while drawing the figures"
            except Exception as exc:  # a plotting problem (or a full disk) must not lose the run
                report_error = meta["report_error"] = f"{type(exc).__name__}: {exc}"
        if status != "interrupted" and should_stop is not None and should_stop():
            # a signal after the loop (while drawing): the run did not end as asked
            status, reason = "interrupted", "interrupted by signal after the loop, while drawing the figures"
        if status != metrics.get("status"):
            metrics = {**metrics, "status": status, "stop_reason": reason}
            simulation = dataclasses.replace(simulation, metrics=metrics, status=status, stop_reason=reason)
        rundir.write_json(temp / "metrics.json", metrics)
        meta.update(status=status, stop_reason=reason, finished_utc=rundir.utc_iso(), steps=steps)
        if failure_trace:
            meta["traceback"] = failure_trace
        rundir.write_json(temp / "meta.json", meta)
        final = rundir.finalize(temp, out, base_name)
        return RunResult(run_dir=final, status=status, metrics=metrics, simulation=simulation,
                         report_error=report_error)
    except BaseException:
        # a full disk, a second signal: nothing incomplete stays, under any name
        shutil.rmtree(temp, ignore_errors=True)
        raise
