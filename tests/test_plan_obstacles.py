"""Planning around obstacles and within the drive limits (issue 16): clearance on the integrator's
sub-steps, seeded random placements, blocked cases, arrival at rest."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gpcbench.build import robot_parameters
from gpcbench.config import RobotConfig
from gpcbench.control.model import RobotModel
from gpcbench.planning import Box, Circle, PlanLimits, clearance, plan_trajectory, robot_dynamics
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
    # Circles and boxes (closed forms; the ternary search where a segment enters a box), long,
    # short and zero-length segments, thin boxes: against 20001 points of each segment.
    rng = np.random.default_rng(3)
    for i in range(200):
        ob = (Box(rng.uniform(-0.05, 0.05, 2), rng.uniform(0.002, 0.08, 2), rng.uniform(-3, 3)) if i % 2 else
              Circle(rng.uniform(-0.05, 0.05, 2), rng.uniform(0.002, 0.05)))
        a, b = rng.uniform(-0.1, 0.1, (2, 2))
        if i % 10 == 0:
            b = a.copy()
        s = np.linspace(0, 1, 20001)[:, None]
        brute = ob.distance(a + s * (b - a)).min()
        p, d = segment_closest(ob, a[None], b[None])
        assert d[0] == pytest.approx(brute, abs=4e-6)  # the brute grid: < 7.1 µm steps, 1-Lipschitz
        assert ob.distance(p)[0] == pytest.approx(d[0], abs=1e-12)  # the point has that distance
        if d[0] > 0:
            assert d[0] <= brute + 1e-12  # exact where the segment misses the obstacle
        # The support function bounds every point of the box: h(n) >= n·corner.
        n = rng.normal(size=(1, 2))
        n /= np.linalg.norm(n)
        if isinstance(ob, Box):
            assert ob.support(n)[0] == pytest.approx(float((ob.corners() @ n[0]).max()), abs=1e-12)


def _forces_with_holds(plan, robot):
    """Planned drive forces with the rest hold before the start and the hold after the end, (n+3, 4)."""
    return np.vstack([robot.gravity_drive_forces(plan.start), plan.with_hold(2 * plan.dt)["actuator"]])


def _check(plan, limits, robot=None):
    """Acceptance: the end within 0.1 mm / 0.1 mrad, clearance between the sub-steps, the limits.

    The clearance is measured on the integrator's 10 sub-steps per sample (the model's own
    motion, 10x finer than the plan) and on the straight segments between them: the path's bow
    between two sub-steps is |a| (δ/10)²/8 < 1 m/s² · (2 ms)² / 8 = 5e-7 m, inside the 1e-6 m
    allowance. Forces and rates are the planned ones with the holds before and after.
    """
    err = plan.terminal_error
    assert np.hypot(err[0], err[1]) < 1e-4 and abs(err[2]) < 1e-4
    assert plan.fine_pos.shape[0] == 10 * plan.max_horizon + 1
    xz = plan.fine_pos[:, :2]
    seg = min(float(segment_closest(ob, xz[:-1], xz[1:])[1].min()) for ob in limits.obstacles) - limits.footprint
    c, _ = clearance(limits.obstacles, xz, limits.footprint)
    assert seg <= c.min() + 1e-12
    assert seg >= limits.clearance - 1e-6
    assert np.all(np.abs(plan.fine_pos) <= WS + 1e-6)
    if robot is not None:
        F = _forces_with_holds(plan, robot)
        if limits.drive_force_max is not None:
            assert np.abs(F).max() <= limits.drive_force_max + 1e-9
        if limits.drive_force_rate_max is not None:
            assert (np.abs(np.diff(F, axis=0)) / plan.dt).max() <= limits.drive_force_rate_max + 1e-9
    assert np.hypot(*plan.vel[-1, :2]) < 1e-6
    return seg


def test_shipped_obstacle_example_keeps_its_clearance(tmp_path):
    from gpcbench.build import build_plan
    from gpcbench.config.load import load_config

    cfg = load_config(ROOT / "configs/examples/plan-obstacle.yaml")
    plan = build_plan(cfg)
    assert plan.limits is not None and plan.limits.obstacles
    _check(plan, plan.limits, _robot()[0])
    # The straight line would have gone through the obstacle.
    straight = plan.start[:2] + np.linspace(0, 1, 101)[:, None] * (plan.end[:2] - plan.start[:2])
    assert clearance(plan.limits.obstacles, straight, plan.limits.footprint)[0].min() < 0


FOOT, CLEAR, SLACK = 0.02, 0.003, 0.005


def placements(seed, count):
    """Random start/end poses with 1-3 circles and boxes across the straight line, each with a way past.

    Start and end in |x|, |z| <= 85 mm, 100 mm apart at least, ψ within ±0.1 rad. Every obstacle
    crosses the straight line (its centre on it at 35-65 % of the way, shifted up to 10 mm to one
    side). A witness path proves a way exists: the detour start → 15 % → 85 % → end offset to the
    other side by the obstacles' reach + footprint + clearance + 5 mm, every segment of it
    footprint + clearance + 5 mm clear of every obstacle (so start and end are too, and the
    passage is wider than 2 (footprint + clearance)) and 5 mm inside the workspace; placements
    without one are drawn again (not planned, so the planner cannot select them). Duration:
    the quintic over the witness length with a peak acceleration of 0.7 m/s², at least 1 s.
    """
    rng = np.random.default_rng(seed)
    m = FOOT + CLEAR
    made = 0
    while made < count:
        start, end = np.zeros(3), np.zeros(3)
        start[:2], end[:2] = rng.uniform(-0.085, 0.085, (2, 2))
        start[2], end[2] = rng.uniform(-0.1, 0.1, 2)
        d = end[:2] - start[:2]
        length = float(np.hypot(*d))
        if length < 0.1:
            continue
        e = d / length
        side = rng.choice([-1.0, 1.0]) * np.array([-e[1], e[0]])
        obstacles = []
        for _ in range(rng.integers(1, 4)):
            c = start[:2] + rng.uniform(0.35, 0.65) * d - side * rng.uniform(0.0, 0.01)
            obstacles.append(Circle(c, rng.uniform(0.006, 0.02)) if rng.random() < 0.5 else
                             Box(c, rng.uniform(0.008, 0.035, 2), rng.uniform(-np.pi, np.pi)))
        if any(segment_closest(ob, start[None, :2], end[None, :2])[1][0] > 0 for ob in obstacles):
            continue
        h = max(float(ob.support(side[None])[0] - start[:2] @ side) for ob in obstacles) + m + SLACK
        way = np.array([start[:2], start[:2] + 0.15 * d + h * side, start[:2] + 0.85 * d + h * side, end[:2]])
        if np.any(np.abs(way) > WS[:2] - SLACK):
            continue
        if any(segment_closest(ob, way[:-1], way[1:])[1].min() < m + SLACK for ob in obstacles):
            continue
        witness = float(np.hypot(*np.diff(way, axis=0).T).sum())
        made += 1
        yield start, end, obstacles, int(np.ceil(max(1.0, np.sqrt(5.77 * witness / 0.7)) / 0.02))


@pytest.mark.slow
def test_random_placements_with_a_way_past_all_plan():
    # 20 seeded placements (10 per variant), none filtered by the planner: every one must plan,
    # clear of the obstacles between the samples, within the drive limits, at rest at the end.
    robot, model = _robot()
    mins, obstacle_counts = [], []
    for j, (start, end, obstacles, n) in enumerate(placements(16, 20)):
        limits = PlanLimits(obstacles, clearance=CLEAR, footprint=FOOT, workspace=WS, drive_force_max=60.0,
                            drive_force_rate_max=3000.0)
        plan = plan_trajectory(model, start, end, 0.02, n, 12, variant=("absolute", "incremental")[j % 2],
                               dynamics=robot_dynamics(robot, model), limits=limits)
        mins.append(_check(plan, limits, robot))
        obstacle_counts.append(len(obstacles))
    assert len(mins) == 20 and set(obstacle_counts) == {1, 2, 3}
    assert min(mins) >= CLEAR - 1e-6


def test_the_detour_goes_round_the_side_a_group_reaches_less_far():
    # Two boxes 30 mm apart across the line: a 20 + 3 mm footprint cannot pass between them
    # (the gap is under 2 x 23 mm), so they are passed on one side, the one they reach less into.
    from gpcbench.planning.detour import detour_sides, gap, push_out

    a, b = Box((-0.01, -0.01), (0.02, 0.02)), Box((0.03, 0.005), (0.02, 0.06))
    assert gap(a, b) == pytest.approx(0.02, abs=1e-6)
    sides, wall = detour_sides([a, b], [-0.1, 0.0], [0.1, 0.0], 0.023, WS[:2])
    assert wall is None
    # b reaches 35 mm above the line, 25 mm below; a 20 mm below: both are passed below.
    np.testing.assert_allclose(sides, [[0.0, -1.0], [0.0, -1.0]], atol=1e-12)
    line = np.column_stack([np.linspace(-0.1, 0.1, 41), np.zeros(41)])
    pushed = push_out([a, b], line, sides, 0.023)
    assert min(ob.distance(pushed).min() for ob in (a, b)) >= 0.023 - 1e-9
    assert np.all(pushed[:, 1] <= 1e-12) and np.all(pushed[:, 0] == line[:, 0])
    # Far apart, each obstacle is passed on its own shorter side.
    far, _ = detour_sides([Circle((-0.05, 0.005), 0.01), Circle((0.05, -0.005), 0.01)], [-0.1, 0.0], [0.1, 0.0],
                          0.01)
    np.testing.assert_allclose(far, [[0.0, -1.0], [0.0, 1.0]], atol=1e-12)


@pytest.mark.parametrize("variant", ["absolute", "incremental"])
def test_active_force_and_rate_limits_hold_exactly(variant):
    # Limits below what the free plan needs: 30 % of its dynamic force peak (above the gravity
    # hold) and 25 % of its peak rate taken off. The plan must use them (active rows), keep every
    # planned force and every change between samples (the holds before and after included)
    # within them to 1e-9, and still arrive.
    robot, model = _robot()
    start, end = [-0.08, -0.08, 0.0], [0.08, 0.08, 0.087266]
    free = _plan(start, end, PlanLimits(workspace=WS), n=60, variant=variant)
    F = _forces_with_holds(free, robot)
    hold = max(np.abs(robot.gravity_drive_forces(p)).max() for p in free.pos)
    peak, rate = np.abs(F).max(), (np.abs(np.diff(F, axis=0)) / free.dt).max()
    limits = PlanLimits(workspace=WS, drive_force_max=peak - 0.3 * (peak - hold), drive_force_rate_max=0.75 * rate)
    plan = _plan(start, end, limits, n=60, variant=variant)
    assert plan.active_rows[:, -1].sum() > 0 and plan.active_rows[:, -2].sum() == 0
    G = _forces_with_holds(plan, robot)
    assert np.abs(G).max() <= limits.drive_force_max + 1e-9
    assert (np.abs(np.diff(G, axis=0)) / plan.dt).max() <= limits.drive_force_rate_max + 1e-9
    err = plan.terminal_error
    assert np.hypot(err[0], err[1]) < 1e-4 and abs(err[2]) < 1e-4
    assert np.abs(plan.vel[-1]).max() < 1e-6


@pytest.mark.parametrize("variant", ["absolute", "incremental"])
def test_plans_arrive_at_rest_without_a_jump_into_the_hold(variant):
    # On the columns the trajectory file gets (PlanResult.with_hold): the velocity at the end is
    # below 1e-6 m/s, so the hold's zero continues it; the acceleration's step into the hold is
    # no larger than half the plan's own largest sample-to-sample change, and it shrinks with δ
    # (O(δ): continuous in the limit). The paper's constant weight leaves a step that does not.
    jumps = {}
    for arrival in ("smooth", "paper"):
        for n in (50, 100):
            robot, model = _robot()
            plan = plan_trajectory(model, [-0.05, -0.04, 0.0], [0.06, 0.05, 0.05], 2.0 / n, n, 12, variant=variant,
                                   dynamics=robot_dynamics(robot, model), limits=PlanLimits(workspace=WS),
                                   arrival=arrival)
            s = plan.with_hold(0.2)
            assert np.abs(s["vel"][n]).max() < 1e-6 and not s["vel"][n + 1 :].any()
            da = np.abs(np.diff(s["acc"], axis=0)).max(axis=1)
            jumps[arrival, n] = (da[n], da[:n].max())
    for n in (50, 100):
        into, inside = jumps["smooth", n]
        assert into <= 0.5 * inside
    assert jumps["smooth", 100][0] <= 0.6 * jumps["smooth", 50][0]
    if variant == "absolute":
        assert jumps["paper", 100][0] >= 0.9 * jumps["paper", 100][1]  # the paper's step, as large as any
    else:
        assert jumps["smooth", 100][0] < 1e-6 * jumps["smooth", 100][1]  # ÿ itself is continuous


@pytest.mark.parametrize(("obstacles", "message"), [
    ("[{type: circle, center: [0.08, 0.08], radius: 0.01}]",
     "obstacle 1 (circle at (80, 80) mm, radius 10 mm) covers the end pose"),
    # A 500 mm bar across the line reaches past the workspace on both sides: no way round.
    ("[{type: box, center: [0.0, 0.0], size: [0.5, 0.02], angle: -0.785398}]",
     "obstacle 1 (box at (0, 0) mm, 500 x 20 mm, -45 deg) reaches across the workspace"),
])
def test_blocked_plan_exits_1_naming_the_obstacle(tmp_path, obstacles, message):
    from typer.testing import CliRunner

    from gpcbench.cli.app import app

    res = CliRunner().invoke(app, ["plan", str(ROOT / "configs/examples/plan-obstacle.yaml"), "--out",
                                   str(tmp_path), "--set", f"plan.obstacles={obstacles}"])
    assert res.exit_code == 1
    assert message in res.output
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
    # Incremental GPC on the mismatched plant (gravity model 10 % low, viscous friction) tracking
    # the obstacle plan. The true platform's clearance is taken on the straight segments between
    # its samples less their bow max|a| δ²/8 (a from the true velocities): it must stay at least
    # the clearance minus the peak tracking error. Measured: 5.19 mm true (5.10 mm planned),
    # peak tracking error 0.121 mm, bound 4.88 mm.
    from gpcbench.build import build_plan
    from gpcbench.config.load import load_config
    from gpcbench.experiment import simulate_experiment

    cfg = load_config(ROOT / "configs/examples/plan-obstacle-track.yaml")
    res = simulate_experiment(cfg)
    lim = build_plan(cfg).limits
    states = np.asarray(res.states)
    true = states[:, :2]
    err = np.hypot(*(true - np.asarray(res.reference)[:, :2]).T).max()
    dt = cfg.simulation.sample_time
    bow = np.abs(np.diff(states[:, 3:5], axis=0)).max() / dt * dt * dt / 8.0
    c_true = min(float(segment_closest(ob, true[:-1], true[1:])[1].min()) for ob in lim.obstacles)
    c_true -= lim.footprint + bow
    assert c_true >= lim.clearance - err
    assert 0.0 < err < lim.clearance  # a real tracking error, and the bound means something
