"""Tests of gpcbench.trajectory: analytic generators, the hold, previews and CSV files."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gpcbench.trajectory import (
    Circle,
    FileTrajectory,
    Line,
    Point,
    SCurve,
    Trajectory,
    write_trajectory_csv,
)

EPS = np.finfo(float).eps


def _timing_law_trajectories() -> dict[str, Trajectory]:
    return {
        "scurve": SCurve(),
        "scurve-shifted": SCurve(duration=2.5, amplitude=-0.05, z_start=0.02, height=-0.07,
                                 x_center=0.01, rotation_amplitude=-0.1),
        "line": Line([0.01, -0.05, 0.02], [-0.06, 0.08, -0.1], duration=1.5),
        "point": Point([0.05, 0.03, math.radians(4.0)]),
        "circle": Circle(center=(0.01, -0.02), radius=0.04, revolutions=1.25, start_angle=0.3,
                         rotation_amplitude=0.05, duration=3.0),
    }


def _file_trajectories() -> dict[str, FileTrajectory]:
    # S-curve samples at the GPC rate, with every interpolation variant
    t, pos, vel, acc = SCurve().sample(0.02, 4.0)
    return {
        "file-quintic": FileTrajectory(t, pos, vel, acc),
        "file-cubic-hermite": FileTrajectory(t, pos, vel),
        "file-cubic-spline": FileTrajectory(t, pos),
    }


TIMING = _timing_law_trajectories()
FILES = _file_trajectories()
ALL = {**TIMING, **FILES}


def _interior_times(traj: Trajectory, h: float) -> np.ndarray:
    """Test times away from the ends (and, for files, away from the knots)."""
    if isinstance(traj, FileTrajectory):
        knots = traj.t
        mid = 0.5 * (knots[:-1] + knots[1:])
        return np.concatenate([mid, mid + 0.3 * np.diff(knots)])
    return np.linspace(2 * h, traj.duration - 2 * h, 97)


def _central_difference(f, t: np.ndarray, h: float) -> np.ndarray:
    return (f(t + h) - f(t - h)) / (2 * h)


@pytest.mark.parametrize("name", ALL)
def test_derivatives_equal_finite_differences(name: str) -> None:
    traj = ALL[name]
    h = 1e-4
    t = _interior_times(traj, h)
    pos, vel, acc = traj.evaluate(t)
    jerk = traj.jerk(t)

    def position(s):
        return traj.evaluate(s)[0]

    def velocity(s):
        return traj.evaluate(s)[1]

    def acceleration(s):
        return traj.evaluate(s)[2]

    # Central differences err by h²/6·sup|f'''| plus rounding of about eps·sup|f|/h.
    # sup|f'''| for the velocity check is the jerk (evaluated on a fine grid); for the
    # acceleration check it is the snap, bounded by finite differences of the jerk (x2 margin).
    grid = np.linspace(0.0, traj.duration, 4001)
    jerk_sup = np.abs(traj.jerk(grid)).max(axis=0)
    snap_sup = 2 * np.abs(np.diff(traj.jerk(grid), axis=0)).max(axis=0) / (grid[1] - grid[0])

    def tol(bound, f_sup):
        return h**2 / 6 * bound + 8 * EPS * f_sup / h + 1e-15

    p_sup = np.abs(pos).max(axis=0)
    v_sup = np.abs(vel).max(axis=0)
    a_sup = np.abs(acc).max(axis=0)
    assert np.all(np.abs(_central_difference(position, t, h) - vel) <= tol(jerk_sup, p_sup))
    assert np.all(np.abs(_central_difference(velocity, t, h) - acc) <= tol(snap_sup, v_sup))
    # jerk: no bound on the 5th derivative at hand, use a relative tolerance instead
    j_fd = _central_difference(acceleration, t, h)
    assert np.allclose(j_fd, jerk, rtol=1e-5, atol=1e-6 * np.abs(jerk).max() + 8 * EPS * a_sup / h)


@pytest.mark.parametrize("name", TIMING)
def test_timing_law_starts_and_ends_at_rest(name: str) -> None:
    traj = TIMING[name]
    for t in (0.0, traj.duration):
        _, vel, acc = traj.evaluate(t)
        assert np.all(np.abs(vel) < 1e-14)
        assert np.all(np.abs(acc) < 1e-14)


@pytest.mark.parametrize("name", ALL)
def test_hold_before_start_and_after_end(name: str) -> None:
    traj = ALL[name]
    t = np.array([-5.0, -1e-9, traj.duration + 1e-9, traj.duration + 0.5, traj.duration + 100])
    pos, vel, acc = traj.evaluate(t)
    np.testing.assert_array_equal(pos[:2], np.tile(traj.start, (2, 1)))
    np.testing.assert_array_equal(pos[2:], np.tile(traj.end, (3, 1)))
    np.testing.assert_array_equal(vel, 0.0)
    np.testing.assert_array_equal(acc, 0.0)
    np.testing.assert_array_equal(traj.jerk(t), 0.0)
    # the hold joins the motion continuously
    np.testing.assert_allclose(traj.evaluate(traj.duration - 1e-9)[0], traj.end, atol=1e-9)


def test_scalar_time_gives_vectors() -> None:
    pos, vel, acc = SCurve().evaluate(1.0)
    assert pos.shape == vel.shape == acc.shape == (3,)
    pos, vel, acc = SCurve().evaluate([1.0])
    assert pos.shape == (1, 3)


def _s_formula(t: float) -> np.ndarray:
    """plant.md §9.7 written out independently of the implementation."""
    tau = min(max(t / 4.0, 0.0), 1.0)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    return np.array([
        0.08 * math.sin(math.pi * (s - 0.5)),
        -0.10 + 0.20 * s,
        math.radians(5.0) * math.sin(math.pi * s),
    ])


@pytest.mark.parametrize("t", [0.0, 0.37, 1.0, 2.0, 2.9, 4.0, 5.5])
def test_scurve_matches_plant_md_formulas(t: float) -> None:
    np.testing.assert_allclose(SCurve().evaluate(t)[0], _s_formula(t), rtol=0, atol=1e-15)


def test_scurve_known_points_and_workspace() -> None:
    traj = SCurve()
    np.testing.assert_allclose(traj.start, [-0.08, -0.10, 0.0], atol=1e-15)
    np.testing.assert_allclose(traj.end, [0.08, 0.10, 0.0], atol=1e-15)
    # mid-motion: centre of the S, peak rotation, peak speed 15/8 of the mean speed in z
    pos, vel, _ = traj.evaluate(2.0)
    np.testing.assert_allclose(pos, [0.0, 0.0, math.radians(5.0)], atol=1e-15)
    np.testing.assert_allclose(vel[1], 15 / 8 * 0.20 / 4.0, rtol=1e-14)
    lower, upper = traj.bounds()
    np.testing.assert_allclose(lower, [-0.08, -0.10, 0.0], atol=1e-15)
    np.testing.assert_allclose(upper, [0.08, 0.10, math.radians(5.0)], atol=1e-15)
    assert np.all(np.abs(lower[:2]) <= 0.12) and np.all(np.abs(upper[:2]) <= 0.12)
    assert max(abs(lower[2]), abs(upper[2])) <= math.radians(10.0)


def test_preview_shape_and_values() -> None:
    traj = SCurve(hold=2.0)
    w = traj.preview(1.0, 0.02, 10)
    assert w.shape == (10, 3)
    np.testing.assert_array_equal(w, traj.evaluate(1.0 + 0.02 * np.arange(1, 11))[0])
    # running into the hold gives the end pose
    np.testing.assert_array_equal(traj.preview(3.99, 0.02, 5)[1:], np.tile(traj.end, (4, 1)))
    assert traj.preview(0.0, 0.02, 1).shape == (1, 3)


@pytest.mark.parametrize(
    ("args", "match"),
    [((0.0, 0.0, 10), "dt"), ((0.0, -0.02, 10), "dt"), ((0.0, 0.02, 0), "n must"),
     ((0.0, 0.02, 2.5), "n must"), ((math.nan, 0.02, 3), "t0")],
)
def test_preview_rejects_bad_arguments(args: tuple, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SCurve().preview(*args)


def test_sample_grid_includes_t_end() -> None:
    traj = SCurve(hold=2.0)
    t, pos, vel, acc = traj.sample(0.02)
    assert t[0] == 0.0 and t[-1] == 6.0 and t.size == 301
    assert pos.shape == vel.shape == acc.shape == (301, 3)
    t, *_ = traj.sample(0.3, 1.0)
    np.testing.assert_allclose(t, [0.0, 0.3, 0.6, 0.9, 1.0])
    with pytest.raises(ValueError, match="dt"):
        traj.sample(0.0)
    with pytest.raises(ValueError, match="t_end"):
        traj.sample(0.01, -1.0)


def test_circle_geometry() -> None:
    traj = TIMING["circle"]
    assert isinstance(traj, Circle)
    t = np.linspace(0.0, traj.duration, 301)
    pos, _, _ = traj.evaluate(t)
    np.testing.assert_allclose(np.hypot(pos[:, 0] - 0.01, pos[:, 1] + 0.02), 0.04, rtol=1e-14)
    end_angle = 0.3 + 2 * math.pi * 1.25
    np.testing.assert_allclose(traj.start[:2], [0.01 + 0.04 * math.cos(0.3),
                                                -0.02 + 0.04 * math.sin(0.3)], atol=1e-16)
    np.testing.assert_allclose(traj.end[:2], [0.01 + 0.04 * math.cos(end_angle),
                                              -0.02 + 0.04 * math.sin(end_angle)], atol=1e-16)
    np.testing.assert_allclose([traj.start[2], traj.end[2]], 0.0, atol=1e-16)


def test_point_is_a_line_from_home() -> None:
    target = [0.05, 0.03, 0.07]
    point, line = Point(target, duration=1.2), Line([0, 0, 0], target, duration=1.2)
    t = np.linspace(-0.1, 1.3, 29)
    for a, b in zip(point.evaluate(t), line.evaluate(t), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(point.target, target)
    np.testing.assert_array_equal(Point(target, start=[0.01, 0, 0]).start, [0.01, 0, 0])


workspace = st.floats(-0.12, 0.12)
pose = st.tuples(workspace, workspace, st.floats(-0.17, 0.17)).map(np.array)


@settings(max_examples=60, deadline=None)
@given(start=pose, end=pose, duration=st.floats(0.1, 20.0))
def test_line_properties(start: np.ndarray, end: np.ndarray, duration: float) -> None:
    traj = Line(start, end, duration)
    np.testing.assert_allclose(traj.start, start, rtol=0, atol=1e-15)
    np.testing.assert_allclose(traj.end, end, rtol=0, atol=1e-15)
    t = np.linspace(0.0, duration, 51)
    pos, vel, acc = traj.evaluate(t)
    delta = end - start
    # straight, monotone progress along the segment, peak speed 15/8 of the mean
    k = int(np.argmax(np.abs(delta)))
    if abs(delta[k]) > 1e-9:
        s = (pos[:, k] - start[k]) / delta[k]
        np.testing.assert_allclose(pos, start + s[:, None] * delta, atol=1e-15)
        assert np.all(np.diff(s) >= -1e-12) and -1e-12 <= s.min() and s.max() <= 1 + 1e-12
    np.testing.assert_allclose(traj.evaluate(duration / 2)[1], 15 / 8 * delta / duration,
                               rtol=1e-12, atol=1e-16)
    np.testing.assert_allclose(vel[[0, -1]], 0.0, atol=1e-15)
    np.testing.assert_allclose(acc[[0, -1]], 0.0, atol=1e-15)
    # bounds of a straight segment are its end points
    lower, upper = traj.bounds(duration / 10)
    np.testing.assert_allclose(lower, np.minimum(start, end), atol=1e-15)
    np.testing.assert_allclose(upper, np.maximum(start, end), atol=1e-15)


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: SCurve(duration=0.0), "duration"),
        (lambda: SCurve(duration=math.inf), "duration"),
        (lambda: SCurve(amplitude=math.nan), "amplitude"),
        (lambda: SCurve(hold=-1.0), "hold"),
        (lambda: Line([0, 0], [0, 0, 0]), r"start: expected \(3,\), got \(2,\)"),
        (lambda: Line([0, 0, 0], [0, math.nan, 0]), "end must be finite"),
        (lambda: Point([1, 2]), "target"),
        (lambda: Circle(radius=-0.01), "radius"),
        (lambda: Circle(center=(0, 0, 0)), "center"),
        (lambda: SCurve().evaluate(math.nan), "t must be finite"),
        (lambda: SCurve().evaluate(np.zeros((2, 2))), "t: expected"),
        (lambda: SCurve().bounds(0.0), "dt"),
    ],
)
def test_bad_arguments_raise(factory, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        factory()


# --- CSV files ----------------------------------------------------------------------------


def test_csv_round_trip(tmp_path: Path) -> None:
    ref = SCurve()
    t, pos, vel, acc = ref.sample(0.02, 4.0)
    q = np.column_stack([np.sin(t + i) for i in range(4)])
    extra = {f"q{i + 1}": q[:, i] for i in range(4)} | {"F1": np.cos(t)}
    path = tmp_path / "plan.csv"
    write_trajectory_csv(path, t, pos, vel, acc, extra=extra)
    header = path.read_text().splitlines()[0]
    assert header == "t,x,z,psi,vx,vz,omega,ax,az,alpha,q1,q2,q3,q4,F1"

    traj = FileTrajectory.from_csv(path, hold=2.0)
    assert traj.interpolation == "quintic-hermite" and traj.duration == 4.0 and traj.hold == 2.0
    got_pos, got_vel, got_acc = traj.evaluate(t)
    np.testing.assert_allclose(got_pos, pos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got_vel, vel, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got_acc, acc, rtol=0, atol=1e-9)
    assert list(traj.extra) == ["q1", "q2", "q3", "q4", "F1"]
    np.testing.assert_allclose(traj.extra["q3"], q[:, 2], rtol=1e-11)
    # between the samples the interpolant follows the smooth original closely
    mid = t[:-1] + 0.01
    exact_pos, exact_vel, _ = ref.evaluate(mid)
    between_pos, between_vel, _ = traj.evaluate(mid)
    np.testing.assert_allclose(between_pos, exact_pos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(between_vel, exact_vel, rtol=0, atol=1e-7)


@pytest.mark.parametrize("columns", ["pos", "pos+vel"])
def test_csv_round_trip_without_derivatives(tmp_path: Path, columns: str) -> None:
    ref = SCurve()
    t, pos, vel, _ = ref.sample(0.02, 4.0)
    path = tmp_path / "plan.csv"
    write_trajectory_csv(path, t, pos, vel if columns == "pos+vel" else None)
    traj = FileTrajectory.from_csv(path)
    np.testing.assert_allclose(traj.evaluate(t)[0], pos, rtol=0, atol=1e-9)
    # cubic interpolation error is O(h⁴ sup|w''''|): about 5/384·h⁴·sup|w''''| < 1e-8 here
    mid = t[:-1] + 0.01
    np.testing.assert_allclose(traj.evaluate(mid)[0], ref.evaluate(mid)[0], rtol=0, atol=1e-8)


def test_csv_late_start_and_comments(tmp_path: Path) -> None:
    path = tmp_path / "late.csv"
    path.write_text("# planned by hand\nt, x, z, psi\n\n1.0, 0.03, 0, 0\n2.0, 0.01, 0.02, 0.0\n")
    traj = FileTrajectory.from_csv(path)
    assert traj.interpolation == "cubic-spline" and traj.duration == 2.0
    # times are absolute: the first pose is held at rest before the first sample
    pos, vel, acc = traj.evaluate([0.0, 0.5, 1.0, 1.5, 2.0, 3.0])
    np.testing.assert_allclose(pos[:3], np.tile([0.03, 0.0, 0.0], (3, 1)))
    np.testing.assert_allclose(pos[3], [0.02, 0.01, 0.0])
    np.testing.assert_allclose(pos[4:], np.tile([0.01, 0.02, 0.0], (2, 1)))
    np.testing.assert_array_equal(vel[:2], 0.0)
    np.testing.assert_array_equal(acc[:2], 0.0)
    np.testing.assert_array_equal(traj.start, [0.03, 0.0, 0.0])


HEADER = "t,x,z,psi"


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("", "file is empty"),
        ("\n# only a comment\n", "file is empty"),
        ("t,x,z\n0,0,0\n1,0,0\n", "column 'psi' missing"),
        ("t,x,x,z,psi\n0,0,0,0,0\n1,0,0,0,0\n", "column 'x' appears twice"),
        (f"{HEADER}\n", "needs at least 2 data rows, found 0"),
        (f"{HEADER}\n0,0,0,0\n", "needs at least 2 data rows, found 1"),
        (f"{HEADER}\n0,0,0,0\n0.2,0,0,0\n0.1,0,0,0\n", "column 't' is not strictly increasing"),
        (f"{HEADER}\n0,0,0,0\n0,0,0,0\n", "column 't' is not strictly increasing at line 3"),
        (f"{HEADER}\n0,0,0,0\n1,nan,0,0\n", "line 3, column 'x' is not finite"),
        (f"{HEADER}\n0,0,0,0\n1,0,inf,0\n", "column 'z' is not finite"),
        (f"{HEADER}\n0,0,0,0\n1,0,abc,0\n", "line 3, column 'z': cannot parse 'abc'"),
        (f"{HEADER}\n0,0,0,0\n1,0,0\n", "line 3 has 3 fields, expected 4"),
        (f"{HEADER},vx,vz\n0,0,0,0,0,0\n1,0,0,0,0,0\n", "column 'omega' missing"),
        (f"{HEADER},ax,az,alpha\n0,0,0,0,0,0,0\n1,0,0,0,0,0,0\n", "need vx, vz, omega"),
    ],
)
def test_bad_csv_raises(tmp_path: Path, text: str, problem: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=re.escape(str(path)) + ".*" + re.escape(problem)):
        FileTrajectory.from_csv(path)


def test_missing_file_raises(tmp_path: Path) -> None:
    path = tmp_path / "nope.csv"
    with pytest.raises(ValueError, match=re.escape(str(path)) + ": no such file"):
        FileTrajectory.from_csv(path)


def test_nan_in_extra_column_is_kept(tmp_path: Path) -> None:
    path = tmp_path / "extra.csv"
    path.write_text(f"{HEADER},F1\n0,0,0,0,nan\n1,0,0,0,2\n")
    traj = FileTrajectory.from_csv(path)
    assert math.isnan(traj.extra["F1"][0]) and traj.extra["F1"][1] == 2.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"t": [0.0], "pos": np.zeros((1, 3))}, "m >= 2"),
        ({"t": [0.0, 1.0], "pos": np.zeros((2, 2))}, r"pos: expected \(2, 3\)"),
        ({"t": [0.0, 0.0], "pos": np.zeros((2, 3))}, "strictly increasing"),
        ({"t": [0.0, math.nan], "pos": np.zeros((2, 3))}, "t must be finite"),
        ({"t": [-1.0, 1.0], "pos": np.zeros((2, 3))}, "t must start at >= 0"),
        ({"t": [0.0, 1.0], "pos": np.zeros((2, 3)), "acc": np.zeros((2, 3))}, "acc needs vel"),
        ({"t": [0.0, 1.0], "pos": np.zeros((2, 3)), "extra": {"x": [1.0, 2.0]}}, "clashes"),
        ({"t": [0.0, 1.0], "pos": np.zeros((2, 3)), "extra": {"a,b": [1.0, 2.0]}}, "commas"),
        ({"t": [0.0, 1.0], "pos": np.zeros((2, 3)), "extra": {"q1": [1.0]}}, r"extra\['q1'\]"),
    ],
)
def test_write_rejects_bad_arrays(tmp_path: Path, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        write_trajectory_csv(tmp_path / "out.csv", **kwargs)
    assert not (tmp_path / "out.csv").exists()
