"""Quadratically-optimal trajectory planning (paper §3.3, eqs. 31-32; gpc.md §6).

Known answers on integrator chains (the exact discrete minimum-norm solution, and its
approach to 3s² − 2s³ / 10s³ − 15s⁴ + 6s⁵), behaviour on the robot (end reached, monotone
progress, forces within the limit, shrinking horizon against one shot), property tests over
start/end pairs, the `gpcbench plan` command and its error paths, and plot structure.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from gpcbench import config as C
from gpcbench.build import build_plan, build_robot, build_trajectory
from gpcbench.cli import app
from gpcbench.control.model import RobotModel
from gpcbench.errors import ConfigError, DimensionError
from gpcbench.plan.progress import progress, reference_progress
from gpcbench.plan.run import PLAN_TOPICS
from gpcbench.planning import (
    drive_columns,
    model_order,
    plan_schedule,
    plan_trajectory,
    robot_dynamics,
)
from gpcbench.robot import SlidingStar

ROOT = Path(__file__).resolve().parents[1]
DT = 0.02


class Chain:
    """ÿ = u on ny independent axes: a double integrator (absolute) or, with the
    incremental model's input ũ = u̇, a triple integrator."""

    def __init__(self, ny: int = 1) -> None:
        self.ny = self.nu = ny

    def drift(self, y, ydot):
        return np.zeros(self.ny)

    def input_matrix(self, y):
        return np.eye(self.ny)

    def to_actuator(self, u, y):
        return np.asarray(u, dtype=float)


def exact_min_norm(N: int, order: int, distance: float, smooth: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Hard-constrained discrete minimum-energy plan of a unit integrator chain, by hand.

    Minimise Σ u_i² (`smooth`, k = 2: Σ u_i²/φ_i with φ_i = 4 s_i (1 − s_i), s_i = (i + ½)/N,
    the smooth arrival's weighting) subject to the state at N being at rest at `distance` (eq. 31's k terminal
    quantities: y(N) = distance, ẏ(N) = 0 and, k = 3, ÿ(N) = 0; λu → 0), from rest at 0, with
    the input held (k = 2) or its rate held (k = 3) over each sample. The pulse responses are
    written out (not taken from gpcbench): a held input over [iδ, (i+1)δ] moves y(jδ) by
    δ²(j − i − ½) and ẏ by δ (k = 2); a held rate moves y by δ³((j − i)³ − (j − i − 1)³)/6,
    ẏ by δ²((j − i)² − (j − i − 1)²)/2 and ÿ by δ (k = 3). Returns the inputs (N,) and the
    positions y(0..N) (N+1,).
    """
    j = np.arange(N + 1)[:, None]
    i = np.arange(N)[None, :]
    lag = (j - i).astype(float)
    on = lag >= 1
    if order == 2:
        P = np.where(on, DT**2 * (lag - 0.5), 0.0)
        rows = [P[N], np.full(N, DT)]
    else:
        P = np.where(on, DT**3 * (lag**3 - (lag - 1) ** 3) / 6.0, 0.0)
        last = lag[N]
        rows = [P[N], DT**2 * (last**2 - (last - 1) ** 2) / 2.0, np.full(N, DT)]
    G = np.array(rows)
    s = (np.arange(N) + 0.5) / N
    phi = 4.0 * s * (1.0 - s) if smooth and order == 2 else np.ones(N)
    # min Σ u²/φ s.t. G u = r: u = Φ Gᵀ (G Φ Gᵀ)⁻¹ r.
    u = phi * (G.T @ np.linalg.solve((G * phi) @ G.T, np.r_[distance, np.zeros(order - 1)]))
    return u, P @ u


def rel(a, b) -> float:
    """Largest difference relative to the largest |b|."""
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b)))


# --------------------------------------------------------------------------- schedule


@pytest.mark.parametrize("order", [2, 3])
@pytest.mark.parametrize(("n_max", "n_min"), [(100, 12), (20, 20), (30, 4)])
def test_schedule_keeps_the_end_window_at_n_max(order, n_max, n_min):
    if n_min <= order:
        pytest.skip("N_min must exceed k")
    N, No, last = plan_schedule(n_max, n_min, order)
    i = np.arange(n_max)
    # eq. (32): N shrinks by one per sample down to N_min and then stays there.
    assert N.tolist() == np.maximum(n_max - i, n_min).tolist()
    # The window ends at the absolute time N_max for every solve, k rows while they fit.
    assert np.all(i + last == n_max)
    assert np.all(No == np.maximum(last - order, 0))
    assert np.all((No < last) & (last <= N))
    one, no_one, last_one = plan_schedule(n_max, n_min, order, shrinking=False)
    assert (one.tolist(), no_one.tolist(), last_one.tolist()) == ([n_max], [n_max - order], [n_max])


def test_schedule_rejects_bad_horizons():
    with pytest.raises(ValueError, match="min_horizon.*> k = 2"):
        plan_schedule(50, 2, 2)
    with pytest.raises(ValueError, match="max_horizon.*>= min_horizon"):
        plan_schedule(10, 12, 2)
    with pytest.raises(ValueError, match="variant"):
        model_order("relative")


# --------------------------------------------------------------------------- known answers


@pytest.mark.parametrize("arrival", ["smooth", "paper"])
@pytest.mark.parametrize("variant", ["absolute", "incremental"])
@pytest.mark.parametrize("shrinking", [True, False])
def test_chain_plan_equals_exact_discrete_min_norm(variant, shrinking, arrival):
    # λu = 1e-9 against λy = 1 leaves a soft-constraint deviation of ~(λu/λy)²/σmin(G)² ~ 1e-12
    # relative, and the QR rounding ~cond·eps ~ 1e-8; 1e-6 relative is the acceptance bound.
    N, k = 100, model_order(variant)
    start, end = np.array([0.05, -0.02, 0.1]), np.array([-0.03, 0.06, -0.05])
    plan = plan_trajectory(Chain(3), start, end, DT, N, 12, variant=variant,
                           shrinking=shrinking, input_weight=1e-9, arrival=arrival)
    for axis in range(3):
        u, y = exact_min_norm(N, k, end[axis] - start[axis], smooth=arrival == "smooth")
        assert rel(plan.pos[:, axis] - start[axis], y) < 1e-6
        moves = plan.du[:, axis] if variant == "incremental" else plan.u[:N, axis]
        assert rel(moves, u) < 1e-6
    assert np.max(np.abs(plan.terminal_error)) < 1e-9


def test_double_integrator_input_is_linear_in_time():
    # Terminal rows y(N) = 1, ẏ(N) = 0 are linear in the move index, so the minimum-norm input
    # is linear in time over the whole motion, and the plan ends at rest.
    # (The paper's arrival; the smooth one divides the input by φ_j = 4 s_j (1 − s_j) first.)
    N = 100
    s = (np.arange(N) + 0.5) / N
    for arrival, phi in (("paper", np.ones(N)), ("smooth", 4.0 * s * (1.0 - s))):
        plan = plan_trajectory(Chain(), [0.0], [1.0], DT, N, 12, input_weight=1e-9, arrival=arrival)
        u = plan.u[:N, 0] / phi
        assert np.max(np.abs(np.diff(u, 2))) < 1e-9 * np.max(np.abs(u))
        assert abs(plan.vel[-1, 0]) < 1e-9


@pytest.mark.parametrize(("variant", "arrival", "constant"), [
    ("absolute", "paper", 0.0962), ("absolute", "smooth", 0.605), ("incremental", "smooth", 0.2695)])
def test_chain_plan_approaches_the_continuous_polynomial(variant, arrival, constant):
    # The terminal state at N is the continuous problem's; the held input (or rate) leaves an
    # O(δ²) deviation from 3s² − 2s³ (k = 2, paper) or 10s³ − 15s⁴ + 6s⁵ (k = 3, and k = 2 with
    # the smooth arrival's weights), s = t / (N δ): constant / N² (it was 0.67 / N and 1.34 / N
    # with the rows y(N-k+1..N)).
    devs = []
    for N in (25, 50, 100, 200):
        plan = plan_trajectory(Chain(), [0.0], [1.0], DT, N, 12, variant=variant,
                               input_weight=1e-9, arrival=arrival)
        s = plan.t / plan.duration
        devs.append(np.max(np.abs(plan.pos[:, 0] - reference_progress(s, plan.reference_order))))
    devs = np.array(devs)
    assert np.all(np.diff(devs) < 0)
    np.testing.assert_allclose(devs * np.array([25, 50, 100, 200]) ** 2, constant, rtol=0.05)
    assert devs[-1] < 0.01


def test_shrinking_equals_one_shot_on_a_linear_model():
    for variant in ("absolute", "incremental"):
        a = plan_trajectory(Chain(2), [0.0, 0.0], [0.1, -0.2], DT, 60, 8, variant=variant,
                            input_weight=1e-6)
        b = plan_trajectory(Chain(2), [0.0, 0.0], [0.1, -0.2], DT, 60, 8, variant=variant,
                            input_weight=1e-6, shrinking=False)
        assert a.horizons.size == 60 and b.horizons.size == 1
        assert rel(a.pos, b.pos) < 1e-9
        assert rel(a.u, b.u) < 1e-7


def test_reference_progress_polynomials():
    s = np.linspace(0, 1, 11)
    np.testing.assert_allclose(reference_progress(s, 2), 3 * s**2 - 2 * s**3)
    np.testing.assert_allclose(reference_progress(s, 3), 10 * s**3 - 15 * s**4 + 6 * s**5)
    assert np.isnan(progress(np.zeros((3, 2)), [0.1, 0.1], [0.1, 0.1])).all()


# --------------------------------------------------------------------------- robot

#: A long move with a large rotation (−9° to +9°) where the nonlinearity matters.
LONG = ((-0.10, -0.10, -0.15708), (0.10, 0.10, 0.15708))


def robot_plan(start, end, **kw):
    robot = SlidingStar()
    model = RobotModel(robot)
    kw.setdefault("input_weight", C.PlanConfig().input_weight)
    return plan_trajectory(model, start, end, DT, kw.pop("n_max", 100), kw.pop("n_min", 12),
                           dynamics=robot_dynamics(robot, model), **kw)


@pytest.mark.parametrize(("arrival", "order", "bound"), [("paper", 2, 0.013), ("smooth", 3, 0.003)])
def test_default_plan_reaches_the_end_with_its_reference_profile(arrival, order, bound):
    # gpc.md §6 (paper's arrival): within 1.3 % of 3s² − 2s³; the smooth arrival (default)
    # follows 10s³ − 15s⁴ + 6s⁵ (measured 0.23 % on the rotation, 0.008 % on the position).
    cfg = C.ExperimentConfig(plan=C.PlanConfig(arrival=arrival))
    plan = build_plan(cfg)
    defaults = C.PlanConfig()
    assert plan.reference_order == order and plan.arrival == arrival
    assert plan.max_horizon == 100 and plan.variant == "absolute" and plan.shrinking
    err = plan.terminal_error
    assert np.hypot(err[0], err[1]) < 1e-4  # 0.1 mm
    assert abs(err[2]) < 1e-4  # 0.1 mrad
    np.testing.assert_array_equal(plan.start, defaults.start)
    ref = reference_progress(plan.t / plan.duration, order)
    for cols in (slice(0, 2), slice(2, 3)):
        p = progress(plan.pos[:, cols], plan.start[cols], plan.end[cols])
        assert np.min(np.diff(p)) > -1e-6  # monotone (the window's y(N-1) = y(N) is flat)
        assert np.max(np.abs(p - ref)) < bound
    assert np.max(np.abs(plan.actuator)) <= cfg.simulation.safety.max_drive_force
    robot = build_robot(cfg)
    internal = [robot.internal_force(y, f) for y, f in zip(plan.pos, plan.actuator, strict=True)]
    assert np.max(np.abs(internal)) < 1e-6  # min-norm inputs: no drive fighting
    # The plan simulates M ÿ + c + G = Jᵀ F: at rest at the end F holds the weight.
    np.testing.assert_allclose(robot.gravity_drive_forces(plan.pos[-1]), plan.hold_actuator)


def test_shrinking_horizon_handles_the_nonlinearity():
    shrink = robot_plan(*LONG)
    once = robot_plan(*LONG, shrinking=False)
    miss_shrink = np.hypot(*shrink.terminal_error[:2])
    miss_once = np.hypot(*once.terminal_error[:2])
    assert miss_shrink < 1e-4 and abs(shrink.terminal_error[2]) < 1e-4
    # The one-shot sequence is designed on g(y) frozen at the start and misses by centimetres.
    assert miss_once > 0.02
    assert miss_once > 1e3 * miss_shrink
    assert once.horizons.tolist() == [100]


def test_incremental_plan_on_the_robot():
    plan = robot_plan(*LONG, variant="incremental")
    assert np.hypot(*plan.terminal_error[:2]) < 1e-4 and abs(plan.terminal_error[2]) < 1e-4
    ref = reference_progress(plan.t / plan.duration, 3)
    p = progress(plan.pos[:, :2], plan.start[:2], plan.end[:2])
    assert np.max(np.abs(p - ref)) < 0.02
    assert np.min(np.diff(p)) > -1e-5
    # The input is integrated: the planned forces are continuous (no jump at t = 0 either).
    assert np.max(np.abs(np.diff(plan.actuator, axis=0))) < 0.5
    np.testing.assert_allclose(plan.actuator[0], SlidingStar().gravity_drive_forces(plan.pos[0]))
    assert plan.du is not None and plan.du.shape == (100, 4)


WS = C.GeometryConfig().workspace
pose = st.tuples(st.floats(-WS[0], WS[0]), st.floats(-WS[1], WS[1]), st.floats(-WS[2], WS[2]))


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(start=pose, end=pose, variant=st.sampled_from(["absolute", "incremental"]))
def test_plans_between_any_two_workspace_poses(start, end, variant):
    robot = SlidingStar()
    stroke = C.GeometryConfig().stroke
    for y in (start, end):
        # Corners of the workspace box with a large rotation put a drive off its stroke;
        # check_experiment refuses those poses.
        assume(np.max(np.abs(robot.inverse_kinematics(np.array(y)))) <= stroke)
    plan = robot_plan(start, end, n_max=50, n_min=12, variant=variant)
    assert np.all(np.isfinite(plan.pos)) and np.all(np.isfinite(plan.actuator))
    assert np.hypot(*plan.terminal_error[:2]) < 1e-4 and abs(plan.terminal_error[2]) < 1e-4
    assert np.max(np.abs(plan.actuator)) <= 160.0
    if np.hypot(end[0] - start[0], end[1] - start[1]) > 1e-3:
        p = progress(plan.pos[:, :2], plan.start[:2], plan.end[:2])
        assert np.min(np.diff(p)) > -1e-4


def test_plan_argument_errors():
    with pytest.raises(DimensionError, match=r"start: expected \(3,\), got \(2,\)"):
        plan_trajectory(Chain(3), [0.0, 0.0], [0.0, 0.0, 0.0], DT, 20, 5)
    with pytest.raises(ValueError, match="input_weight"):
        plan_trajectory(Chain(1), [0.0], [1.0], DT, 20, 5, input_weight=-1.0)
    with pytest.raises(ValueError, match="min_horizon"):
        plan_trajectory(Chain(1), [0.0], [1.0], DT, 20, 3, variant="incremental")


# --------------------------------------------------------------------------- config / build


def _config(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "plan.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def test_planned_trajectory_type_builds_the_plan():
    cfg = C.load_config(ROOT / "configs/examples/plan-and-track.yaml")
    ref = build_trajectory(cfg.trajectory, cfg)
    plan = build_plan(cfg)
    samples = plan.with_hold(cfg.plan.hold)
    pos, vel, _ = ref.evaluate(samples["t"])
    np.testing.assert_allclose(pos, samples["pos"], atol=1e-15)
    # The velocity is the derivative of the quintic Hermite interpolant of poses ~0.1 m: at a
    # knot it carries a rounding of ~|pos| eps / δ ≈ 1e-15 m/s; 1e-14 m/s is ten times that.
    np.testing.assert_allclose(vel, samples["vel"], atol=1e-14)
    assert ref.extra.keys() == {"q1", "q2", "q3", "q4", "F1", "F2", "F3", "F4"}
    np.testing.assert_allclose(ref.end, plan.pos[-1])
    assert cfg.total_time == pytest.approx(plan.duration + cfg.trajectory.hold)
    with pytest.raises(ConfigError, match="planned"):
        build_trajectory(cfg.trajectory)


@pytest.mark.parametrize(("override", "match"), [
    ("plan.end=[0.15, 0.0, 0.0]", r"plan\.end: pose outside the workspace: \|x\| = 150\.00 mm"),
    ("plan.start=[0.0, 0.0, 0.3]", r"plan\.start: pose outside the workspace: \|psi\|"),
    ("plan.end=[0.12, 0.12, 0.17]", r"plan\.end: drive 4 outside its stroke"),
    ("plan.min_horizon=2", r"plan: min_horizon \(2\) must exceed the model order k = 2"),
    ("plan.min_horizon=50", r"plan\.min_horizon \(50\) must not exceed plan\.max_horizon \(25"),
])
def test_bad_plan_configs(tmp_path, override, match):
    path = _config(tmp_path, "plan: {duration: 0.5}\n")
    with pytest.raises(ConfigError, match=match) as info:
        C.load_config(path, [override])
    assert str(info.value).startswith(str(path))


# --------------------------------------------------------------------------- CLI

runner = CliRunner()


def test_plan_command_writes_a_plan_directory(tmp_path):
    res = runner.invoke(app, ["plan", str(ROOT / "configs/examples/plan-and-track.yaml"),
                              "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    dirs = list(tmp_path.iterdir())
    assert len(dirs) == 1 and dirs[0].name.endswith("_plan-and-track-plan_" + dirs[0].name[-8:])
    run = dirs[0]
    assert f"plan directory: {run}" in res.stdout
    assert {p.name for p in run.iterdir()} == {"trajectory.csv", "plan.mcap", "config.yaml",
                                               "plan.json", "figures"}
    assert {p.name for p in (run / "figures").iterdir()} == {
        "differences.png", "differences.svg", "path.png", "path.svg"}
    summary = json.loads((run / "plan.json").read_text())
    assert summary["terminal"]["position_miss_mm"] < 0.1
    assert summary["terminal"]["rotation_miss_mrad"] < 0.1
    assert summary["effort"]["within_limit"] and summary["progress"]["position_monotone"]
    assert summary["horizons"]["schedule"] == "100 -> 12 (89 solves), then 12 (11 solves)"
    assert summary["horizons"]["N"][:3] == [100, 99, 98]

    # trajectory.csv holds the same samples as the `planned` trajectory type.
    from gpcbench.trajectory import FileTrajectory

    traj = FileTrajectory.from_csv(run / "trajectory.csv")
    cfg = C.load_config(ROOT / "configs/examples/plan-and-track.yaml")
    s = build_plan(cfg).with_hold(cfg.plan.hold)
    np.testing.assert_allclose(traj.pos, s["pos"], rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(np.column_stack([traj.extra[f"F{j}"] for j in range(1, 5)]),
                               s["actuator"], rtol=1e-11)
    cols = drive_columns(build_robot(cfg), s["pos"], s["actuator"])
    np.testing.assert_allclose(traj.extra["q3"], cols["q3"], rtol=1e-11, atol=1e-14)

    from gpcbench.log import read_run

    data = read_run(run / "plan.mcap")
    assert {"/reference", "/state", "/control/drive_force"} <= data.topics.keys()
    np.testing.assert_allclose(data.topics["/reference"]["x"], s["pos"][:, 0])
    np.testing.assert_allclose(data.topics["/control/drive_force"]["applied"], s["actuator"])
    assert data.attachments["config.yaml"].decode() == cfg.to_yaml()
    assert any("N_min" in e["message"] for e in data.events)

    # The file works as a `file` trajectory in `gpcbench run`'s config.
    file_cfg = C.load_config(ROOT / "configs/paper/incremental.yaml",
                             [f"trajectory={{type: file, path: {run / 'trajectory.csv'}}}"])
    ref = build_trajectory(file_cfg.trajectory, file_cfg)
    np.testing.assert_allclose(ref.evaluate(s["t"])[0], s["pos"], rtol=1e-11, atol=1e-14)


def test_plan_command_default_and_overrides(tmp_path):
    res = runner.invoke(app, ["plan", "--out", str(tmp_path), "--set", "plan.duration=1.0",
                              "--set", "plan.variant=incremental"])
    assert res.exit_code == 0, res.output
    summary = json.loads(next(tmp_path.glob("*_default-plan_*/plan.json")).read_text())
    assert summary["max_horizon"] == 50 and summary["model_order"] == 3
    assert summary["progress"]["reference"] == "10s^3 - 15s^4 + 6s^5"


@pytest.mark.parametrize(("args", "match"), [
    (["--set", "plan.end=[0.0, 0.2, 0.0]"], "plan.end: pose outside the workspace"),
    (["--set", "plan.min_horizon=2"], "min_horizon (2) must exceed the model order k = 2"),
    (["--set", "plan.variant=incremental", "--set", "plan.min_horizon=3"],
     "min_horizon (3) must exceed the model order k = 3"),
    (["--set", "plan.duration=0.2"], "plan.min_horizon (12) must not exceed plan.max_horizon (10"),
])
def test_plan_command_bad_input_exits_2(tmp_path, args, match):
    path = _config(tmp_path, "name: bad\nplan: {duration: 1.0}\n")
    res = runner.invoke(app, ["plan", str(path), "--out", str(tmp_path / "out"), *args])
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"gpcbench: error: {path}: ")
    assert match in lines[0]
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_plan_command_without_plan_section_exits_2(tmp_path):
    path = ROOT / "configs/paper/incremental.yaml"
    res = runner.invoke(app, ["plan", str(path), "--out", str(tmp_path)])
    assert res.exit_code == 2
    assert res.stderr.strip() == res.stderr.strip().splitlines()[0]
    assert f"{path}: no plan section" in res.stderr
    # the suggested section is YAML that loads as a plan
    suggestion = res.stderr.strip().split("(add e.g. ", 1)[1].removesuffix(")")
    assert C.load_config(path, ["trajectory={type: planned}", suggestion.replace(": ", "=", 1)]).plan is not None


def test_plan_and_track_example_runs(tmp_path):
    res = runner.invoke(app, ["run", str(ROOT / "configs/examples/plan-and-track.yaml"),
                              "--out", str(tmp_path), "--quiet", "--no-report"])
    assert res.exit_code == 0, res.output
    metrics = json.loads(next(tmp_path.glob("*/metrics.json")).read_text())
    assert metrics["status"] == "completed"
    assert metrics["tracking"]["position_max_mm"] < 2.0
    assert metrics["tracking"]["steady_state_position_mm"] < 0.01


# --------------------------------------------------------------------------- plots


def test_plan_figures_structure():
    from gpcbench.plan.figures import plot_differences, plot_path

    plan = robot_plan(*LONG, n_max=40)
    fig = plot_differences(plan.t, plan.pos, plan.start, plan.end, plan.duration, 2, "title")
    axes = fig.axes
    assert len(axes) == 3
    assert [ax.get_ylabel() for ax in axes] == [
        "position difference [mm]", "rotation difference [mrad]", "normalised progress [-]"]
    assert axes[-1].get_xlabel() == "time t [s]"
    assert len(axes[0].get_lines()) == 3 and len(axes[2].get_lines()) == 4  # + the N_max marker
    np.testing.assert_allclose(axes[0].get_lines()[0].get_ydata(), (plan.pos - plan.end)[:, 0] * 1e3)
    fig = plot_path(plan.t, plan.pos, plan.actuator, plan.start, plan.end,
                    workspace=WS, max_force=160.0, duration=plan.duration, steps=True)
    ax_path, ax_force = fig.axes
    assert (ax_path.get_xlabel(), ax_path.get_ylabel()) == ("x [mm]", "z [mm]")
    assert (ax_force.get_xlabel(), ax_force.get_ylabel()) == ("time t [s]", "drive force [N]")
    labels = [line.get_label() for line in ax_force.get_lines()]
    assert labels[:4] == ["F1", "F2", "F3", "F4"]
    assert "limit 160 N" in ax_force.get_title()
    assert "start" in " ".join(t.get_text() for t in ax_path.get_legend().get_texts())


def test_every_channel_of_plan_mcap_has_messages(tmp_path: Path) -> None:
    # A plan has no measurement, estimate or tracking error: plan.mcap declares only what it logs.
    from mcap.reader import make_reader

    res = CliRunner().invoke(app, ["plan", str(ROOT / "configs/examples/plan.yaml"), "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    plan_mcap = next(tmp_path.glob("*/plan.mcap"))
    with open(plan_mcap, "rb") as handle:
        summary = make_reader(handle).get_summary()
    assert summary is not None and summary.statistics is not None
    counts = summary.statistics.channel_message_counts
    assert {ch.topic for ch in summary.channels.values()} == set(PLAN_TOPICS)
    assert all(counts.get(channel_id, 0) > 0 for channel_id in summary.channels)


def test_plan_mcap_log_times_are_wall_clock(tmp_path: Path) -> None:
    # As a run's: log times start at the plan's wall-clock start (plan.json), one sample apart.
    import json
    import time

    from mcap.reader import make_reader

    before = time.time_ns()
    res = CliRunner().invoke(app, ["plan", str(ROOT / "configs/examples/plan.yaml"), "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    plan_dir = next(tmp_path.glob("*-plan_*"))
    start = json.loads((plan_dir / "plan.json").read_text())["log_time_start_ns"]
    assert before <= start <= time.time_ns()
    with open(plan_dir / "plan.mcap", "rb") as handle:
        reader = make_reader(handle)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        times = [m.log_time for _, _, m in reader.iter_messages(topics=["/state"])]
    assert meta["gpcbench.run"]["log_time_start_ns"] == str(start)
    dt_ns = int(meta["gpcbench.run"]["sample_time_ns"])
    assert times == [start + k * dt_ns for k in range(len(times))]


def test_report_of_a_plan_directory_redraws_the_plan_figures(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["plan", str(ROOT / "configs/examples/plan.yaml"), "--out", str(tmp_path / "p")])
    assert res.exit_code == 0, res.output
    plan_dir = next((tmp_path / "p").glob("*-plan_*"))
    res = CliRunner().invoke(app, ["report", str(plan_dir), "--out", str(tmp_path / "again")])
    assert res.exit_code == 0, res.output
    assert "plan report:" in res.stdout and "path.png" in res.stdout
    redrawn = {p.name for p in (tmp_path / "again").glob("*.png")}
    assert redrawn == {p.name for p in (plan_dir / "figures").glob("*.png")}
