"""Peak memory of a run: what is freed before the report is drawn, and what the loop keeps.

The peak RSS of a long run is measured by ``benchmarks/run.py`` (bench_memory); these tests
check the mechanisms it relies on, on a short run: the loop's per-sample buffers are gone
before drawing starts, each figure is collected before the next is drawn, and the metrics
accumulator keeps packed float64 rather than an object per value.
"""

from __future__ import annotations

import array
import weakref

import gpcbench
import gpcbench.report
from gpcbench import experiment
from gpcbench.experiment import run_experiment
from gpcbench.metrics import MetricsAccumulator

SHORT = {"trajectory": {"type": "point", "duration": 0.4, "hold": 0.2},
         "simulation": {"steady_state_window": 0.1, "settle_time": 0.1}}


def test_the_loop_buffers_are_freed_before_the_report_is_drawn(tmp_path, monkeypatch) -> None:
    loops: list[weakref.ref] = []
    alive_when_drawing: list[bool] = []
    accumulators: list[weakref.ref] = []
    init = experiment.ClosedLoop.__init__

    def tracked_init(self, *args, **kwargs):
        init(self, *args, **kwargs)
        loops.append(weakref.ref(self))

    draw = gpcbench.report.write_report

    def checked_draw(*args, **kwargs):
        alive_when_drawing.append(any(ref() is not None for ref in loops + accumulators))
        return draw(*args, **kwargs)

    build = experiment.ClosedLoop.build

    def tracked_build(self):
        out = build(self)
        accumulators.append(weakref.ref(self.metrics))
        return out

    monkeypatch.setattr(experiment.ClosedLoop, "__init__", tracked_init)
    monkeypatch.setattr(experiment.ClosedLoop, "build", tracked_build)
    monkeypatch.setattr(gpcbench.report, "write_report", checked_draw)
    res = run_experiment(gpcbench.load_config(SHORT), out=tmp_path, report=True)
    assert res.status == "completed" and (res.run_dir / "figures" / "overview.png").exists()
    assert len(loops) == 1 and alive_when_drawing == [False]
    assert res.simulation.time.shape == (res.metrics["steps"],)  # the result itself is kept


def test_each_figure_is_collected_before_the_next_is_drawn(tmp_path, monkeypatch) -> None:
    run = run_experiment(gpcbench.load_config(SHORT), out=tmp_path / "runs", report=False)
    figures: list[weakref.ref] = []
    alive: list[int] = []
    save = gpcbench.report.save_figure

    def tracked_save(fig, path):
        alive.append(sum(ref() is not None for ref in figures))
        figures.append(weakref.ref(fig))
        return save(fig, path)

    monkeypatch.setattr(gpcbench.report, "save_figure", tracked_save)
    report = gpcbench.report.write_report([run.run_dir], out=tmp_path / "report")
    assert len(report.figures) >= 2 and len(alive) == len(report.figures)
    assert alive == [0] * len(alive)  # no earlier figure alive when the next one is saved
    assert all(ref() is None for ref in figures)


def test_the_metrics_accumulator_keeps_packed_float64() -> None:
    loop = experiment.ClosedLoop(gpcbench.load_config(SHORT))
    loop.run()
    acc: MetricsAccumulator = loop.metrics
    n = acc.steps
    assert n == 30
    for name, width in (("_pos", 1), ("_rot", 1), ("_step", 1), ("_internal", 1), ("_estimate", 1),
                        ("_err_xz", 2), ("_force", 4)):
        values = getattr(acc, name)
        assert isinstance(values, array.array) and values.typecode == "d"
        assert len(values) == width * n, name
    # The packed forces are the loop's applied forces, row by row.
    sim = loop.result("completed", None)
    assert list(acc._force) == sim.inputs.ravel().tolist()
