"""Every text of every figure gpcbench draws lies inside the figure: plans and sweeps (reports: test_report.py)."""

from __future__ import annotations

import numpy as np
import pytest
from support.figures import text_outside

from gpcbench import config as C
from gpcbench.control.model import RobotModel
from gpcbench.plan.figures import plan_title, plot_differences, plot_path
from gpcbench.planning import plan_trajectory, robot_dynamics
from gpcbench.robot import SlidingStar
from gpcbench.sweep.figures import sweep_figure

LONG_NAME = "a-rather-long-descriptive-sweep-name-as-users-write-them"


@pytest.fixture(scope="module")
def plan():
    robot = SlidingStar()
    model = RobotModel(robot)
    return plan_trajectory(model, (-0.10, -0.10, -0.15708), (0.10, 0.10, 0.15708), 0.02, 40, 12,
                           dynamics=robot_dynamics(robot, model), input_weight=C.PlanConfig().input_weight)


def test_plan_figures_keep_their_text_inside(plan) -> None:
    title = plan_title("incremental", 3, "40 → 39 → 38 → … → 12 (shrinking, then held)", 0.02) + " " + LONG_NAME
    figs = [plot_differences(plan.t, plan.pos, plan.start, plan.end, plan.duration, 3, title, miss=(1e-6, 2e-6)),
            plot_path(plan.t, plan.pos, plan.actuator, plan.start, plan.end, workspace=C.GeometryConfig().workspace,
                      max_force=160.0, duration=plan.duration, title=title, steps=True)]
    for fig in figs:
        assert not text_outside(fig), text_outside(fig)


@pytest.mark.parametrize("n_series", [1, 3, 8])
def test_sweep_figures_keep_their_text_inside(n_series) -> None:
    rows = []
    for i in range(n_series * 4):
        rows.append({"index": i, "name": f"v{i}", "status": "completed" if i != 1 else "safety_stop",
                     "controller.prediction_horizon": 10 * (1 + i % 4),
                     "controller.observer.jerk_std_with_a_long_field_name": f"value-{i // 4}-{LONG_NAME}",
                     "tracking.steady_state_position_mm": 1e-3 * (1 + i) ** 2})
    varied = ["controller.prediction_horizon", "controller.observer.jerk_std_with_a_long_field_name"]
    gates = [{"label": "g", "check": "tracking.steady_state_position_mm < 0.01",
              "when": {"controller.observer.jerk_std_with_a_long_field_name": f"value-0-{LONG_NAME}"}}]
    for field in varied:
        fig = sweep_figure(rows if n_series > 1 else rows[:4], "tracking.steady_state_position_mm", field,
                           varied if n_series > 1 else varied[:1], gates, title=LONG_NAME)
        assert not text_outside(fig), (field, text_outside(fig))
        assert np.isfinite(fig.get_size_inches()).all()


def test_a_stopped_variant_is_crossed_out_where_its_marker_is() -> None:
    rows = [{"index": i, "name": f"v{i}", "status": "safety_stop" if i == 3 else "completed",
             "controller.variant": ("absolute", "incremental")[i % 2],
             "controller.prediction_horizon": 10 + 10 * (i // 2),
             "tracking.position_max_mm": 0.1 * (i + 1)} for i in range(4)]
    fig = sweep_figure(rows, "tracking.position_max_mm", "controller.variant",
                       ["controller.variant", "controller.prediction_horizon"])
    lines = fig.axes[0].get_lines()
    cross = next(ln for ln in lines if ln.get_marker() == "x")
    marked = [(x, y) for ln in lines if ln.get_marker() != "x"
              for x, y in zip(ln.get_xdata(), ln.get_ydata(), strict=True)]
    assert (cross.get_xdata()[0], cross.get_ydata()[0]) in marked  # on the series' offset, not the category centre


def test_sweep_legends_give_the_input_weight_its_unit():
    # λu is 1/N for the absolute GPC and s/N for the incremental one: a legend says which.
    from gpcbench.sweep.figures import _field_text

    assert _field_text("controller.input_weight", {"controller": "gpc-absolute",
                                                   "controller.input_weight": 3e-5}) == "3e-5 1/N"
    assert _field_text("controller.input_weight", {"controller": "gpc-incremental",
                                                   "controller.input_weight": 1e-4}) == "1e-4 s/N"
    assert _field_text("controller.prediction_horizon", {"controller": "gpc-absolute",
                                                         "controller.prediction_horizon": 10}) == "10"
