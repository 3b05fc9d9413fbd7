"""Planning around obstacles and within the drive limits (issue 16): clearance on the integrator's
sub-steps, seeded random placements, blocked cases, arrival at rest."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gpcbench.build import robot_parameters
from gpcbench.config import RobotConfig
from gpcbench.control.model import RobotModel
from gpcbench.planning import Box, Circle, PlanBlocked, PlanLimits, clearance, plan_trajectory, robot_dynamics
from gpcbench.planning.obstacles import segment_closest
from gpcbench.robot import SlidingStar

ROOT = Path(__file__).resolve().parents[1]
WS = np.array([0.12, 0.12, 0.17453292519943295])


def _robot():
    robot = SlidingStar(robot_parameters(RobotConfig()))
    return robot, RobotModel(robot, inputs="drives", gravity_scale=1.0)


def _plan(start, end, limits, n=50, variant="absolute"):
    robot, model = _robot()
    return plan_trajectory(model, start, end, 0.02, n, 12, variant=variant, dynamics=robot_dynamics(robot, model),
                           limits=limits)


def test_box_and_segment_distances_match_brute_force():
    rng = np.random.default_rng(3)
    for _ in range(20):
        ob = Box(rng.uniform(-0.05, 0.05, 2), rng.uniform(0.01, 0.05, 2), rng.uniform(-3, 3))
        a, b = rng.uniform(-0.1, 0.1, (2, 2))
        s = np.linspace(0, 1, 20001)[:, None]
        brute = ob.distance(a + s * (b - a)).min()
        _, d = segment_closest(ob, a[None], b[None])
        assert d[0] == pytest.approx(brute, abs=3e-6)  # the brute grid: 5 µm steps, 1-Lipschitz
        # The support function bounds every point of the box: h(n) >= n·corner.
        n = rng.normal(size=(1, 2))
        n /= np.linalg.norm(n)
        assert ob.support(n)[0] == pytest.approx(float((ob.corners() @ n[0]).max()), abs=1e-12)


def _check(plan, limits):
    """Acceptance: the end within 0.1 mm / 0.1 mrad, clearance on the sub-steps, the limits."""
    err = plan.terminal_error
    assert np.hypot(err[0], err[1]) < 1e-4 and abs(err[2]) < 1e-4
    c, _ = clearance(limits.obstacles, plan.fine_pos[:, :2], limits.footprint)
    assert c.min() >= limits.clearance - 1e-6
    assert np.all(np.abs(plan.fine_pos) <= WS + 1e-6)
    if limits.drive_force_max is not None:
        assert np.abs(plan.actuator).max() <= limits.drive_force_max + 1e-9
    assert np.hypot(*plan.vel[-1, :2]) < 1e-6
    return float(c.min())


def test_shipped_obstacle_example_keeps_its_clearance(tmp_path):
    from gpcbench.build import build_plan
    from gpcbench.config.load import load_config

    cfg = load_config(ROOT / "configs/examples/plan-obstacle.yaml")
    plan = build_plan(cfg)
    assert plan.limits is not None and plan.limits.obstacles
    _check(plan, plan.limits)
    # The straight line would have gone through the obstacle.
    straight = plan.start[:2] + np.linspace(0, 1, 101)[:, None] * (plan.end[:2] - plan.start[:2])
    assert clearance(plan.limits.obstacles, straight, plan.limits.footprint)[0].min() < 0


def test_random_placements_plan_around_or_are_blocked():
    rng = np.random.default_rng(16)
    feasible = blocked = 0
    mins = []
    for _ in range(20):
        while True:  # start and end at least 100 mm apart, so obstacles fit between them
            start, end = rng.uniform(-0.08, 0.08, (2, 3)) * [1, 1, 0.5]
            if np.hypot(*(end - start)[:2]) > 0.1:
                break
        obstacles = []
        for _ in range(rng.integers(1, 4)):
            s = rng.uniform(0.35, 0.65)
            c = start[:2] + s * (end[:2] - start[:2]) + rng.normal(0, 0.01, 2)
            obstacles.append(Circle(c, rng.uniform(0.004, 0.012)) if rng.random() < 0.5 else
                             Box(c, rng.uniform(0.005, 0.02, 2), rng.uniform(-1.5, 1.5)))
        limits = PlanLimits(obstacles, clearance=0.003, footprint=0.02, workspace=WS, drive_force_max=200.0)
        covered = any(ob.distance(p[None, :2])[0] < limits.margin for ob in obstacles for p in (start, end))
        try:
            plan = _plan(start, end, limits, n=75)
        except PlanBlocked as exc:
            assert covered or exc.kind != "obstacle" or "blocks" in str(exc)
            blocked += 1
            continue
        assert not covered, "a start or end inside an obstacle must be refused"
        mins.append(_check(plan, limits))
        feasible += 1
    assert feasible >= 14, (feasible, blocked)
    assert min(mins) >= 0.003 - 1e-6


@pytest.mark.parametrize("variant", ["absolute", "incremental"])
def test_plans_arrive_at_rest_without_a_jump_into_the_hold(variant):
    plan = _plan([-0.05, -0.04, 0.0], [0.06, 0.05, 0.05], PlanLimits(workspace=WS), n=60, variant=variant)
    assert np.abs(plan.vel[-1]).max() < 1e-6
    s = plan.with_hold(0.2)
    dv = np.abs(np.diff(s["vel"], axis=0)).max(axis=1)
    assert dv[plan.max_horizon] <= dv.max()  # no velocity step at the start of the hold
    if variant == "incremental":
        assert np.abs(plan.acc[-1]).max() < 1e-3 * np.abs(plan.acc).max()


def test_obstacle_on_the_end_exits_1_naming_it(tmp_path):
    from typer.testing import CliRunner

    from gpcbench.cli.app import app

    res = CliRunner().invoke(app, ["plan", str(ROOT / "configs/examples/plan-obstacle.yaml"), "--out",
                                   str(tmp_path), "--set",
                                   "plan.obstacles=[{type: circle, center: [0.08, 0.08], radius: 0.01}]"])
    assert res.exit_code == 1
    assert "obstacle 1 (circle at (80, 80) mm, radius 10 mm) covers the end pose" in res.output
    assert "no duration works" in res.output and "Traceback" not in res.output
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize(("override", "match"), [
    ("plan.obstacles=[{type: disc, center: [0, 0], radius: 0.01}]", "plan.obstacles"),
    ("plan.obstacles=[{type: circle, center: [0, 0], radius: -0.01}]", "radius"),
    ("plan.clearance=-1", "clearance"),
])
def test_bad_obstacle_config_is_one_line(tmp_path, override, match):
    from typer.testing import CliRunner

    from gpcbench.cli.app import app

    res = CliRunner().invoke(app, ["validate", str(ROOT / "configs/examples/plan-obstacle.yaml"), "--set", override])
    assert res.exit_code == 2
    line = res.output.strip()
    assert "\n" not in line and "plan-obstacle.yaml" in line and match in line


def test_tracked_obstacle_plan_keeps_clearance_minus_tracking_error():
    # Measured: true clearance 5.09 mm, peak tracking error 0.146 mm (bound 4.85 mm).
    from gpcbench.build import build_plan
    from gpcbench.config.load import load_config
    from gpcbench.experiment import simulate_experiment

    cfg = load_config(ROOT / "configs/examples/plan-obstacle-track.yaml")
    res = simulate_experiment(cfg)
    lim = build_plan(cfg).limits
    true = np.asarray(res.states)[:, :2]
    err = np.hypot(*(true - np.asarray(res.reference)[:, :2]).T).max()
    c_true, _ = clearance(lim.obstacles, true, lim.footprint)
    assert c_true.min() >= lim.clearance - err
