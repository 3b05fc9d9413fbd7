"""Tests of gpcbench.plant: integrator invariants, sensors, drives, friction, error paths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gpcbench.errors import SimulationError
from gpcbench.plant import (
    DriveParameters,
    EncoderParameters,
    FrictionParameters,
    Plant,
    friction_force,
)
from gpcbench.robot import RobotParameters, SlidingStar

DT = 0.02  # the paper's sample time [s]
VERTICAL = SlidingStar()
HORIZONTAL = SlidingStar(RobotParameters(vertical=False))
Y0 = np.array([0.03, -0.02, math.radians(3.0)])


def smooth_forces(robot: SlidingStar, plant: Plant, k: int) -> np.ndarray:
    """Gravity hold plus a smooth, non-internal excitation of a few N (ZOH per sample)."""
    t = k * DT
    wiggle = np.array(
        [6.0 * math.sin(2.1 * t), -4.0 * math.sin(1.3 * t + 0.4), 5.0 * math.sin(3.0 * t), 2.0]
    )
    return robot.gravity_drive_forces(plant.y) + wiggle


def run(plant: Plant, robot: SlidingStar, steps: int) -> np.ndarray:
    """Poses after each of ``steps`` samples under :func:`smooth_forces`, shape (steps, 3)."""
    poses = np.empty((steps, 3))
    for k in range(steps):
        plant.step(smooth_forces(robot, plant, k))
        poses[k] = plant.y
    return poses


# ---------------------------------------------------------------- integrator invariants
def test_kinetic_energy_is_conserved_without_input_friction_or_gravity() -> None:
    plant = Plant(HORIZONTAL, DT, substeps=10)
    plant.reset(Y0, ydot0=np.array([0.05, -0.04, 0.3]))
    energy0 = HORIZONTAL.kinetic_energy(plant.y, plant.ydot)
    drift = 0.0
    for _ in range(50):  # 1 s
        plant.step(np.zeros(4))
        energy = HORIZONTAL.kinetic_energy(plant.y, plant.ydot)
        drift = max(drift, abs(energy - energy0) / energy0)
    assert drift < 1e-8
    assert plant.t == pytest.approx(1.0, abs=1e-12)
    assert np.linalg.norm(plant.y - Y0) > 0.01  # it really moved


@pytest.mark.parametrize("y0", [np.zeros(3), Y0, np.array([-0.1, 0.11, -math.radians(9.0)])])
def test_vertical_plant_held_by_gravity_forces_stays_at_rest(y0: np.ndarray) -> None:
    plant = Plant(VERTICAL, DT)
    plant.reset(y0)
    hold = VERTICAL.gravity_drive_forces(y0)
    for _ in range(50):
        plant.step(hold)
    assert np.max(np.abs(plant.y - y0)) < 1e-12
    assert np.max(np.abs(plant.ydot)) < 1e-11


def test_vertical_plant_without_support_falls_with_gravity() -> None:
    plant = Plant(VERTICAL, DT)
    plant.reset(np.zeros(3))
    plant.step(np.zeros(4))
    # At the home pose the only force is the weight: z'' = -G_z / M_zz.
    expected = -0.5 * 45.126 / 16.0487 * DT**2
    assert plant.y[1] == pytest.approx(expected, rel=1e-4)


def test_gravity_has_no_effect_in_the_horizontal_configuration() -> None:
    weightless = SlidingStar(RobotParameters(vertical=False, gravity=0.0))
    plants = [Plant(HORIZONTAL, DT), Plant(weightless, DT)]
    for plant in plants:
        plant.reset(Y0)
    for k in range(20):
        cmd = np.array([3.0 * math.sin(0.3 * k), -2.0, 1.0, 0.5])
        for plant in plants:
            plant.step(cmd)
    np.testing.assert_array_equal(plants[0].y, plants[1].y)
    at_rest = Plant(HORIZONTAL, DT)
    at_rest.reset(Y0)
    for _ in range(20):
        at_rest.step(np.zeros(4))
    np.testing.assert_array_equal(at_rest.y, Y0)


@pytest.mark.parametrize(
    "options",
    [
        {},
        {
            "friction": FrictionParameters(coulomb=3.0, viscous=20.0, stiction=4.0),
            "drives": DriveParameters(current_lag=1e-3),
            "external_force": (2.0, -5.0, 0.3),
        },
    ],
    ids=["ideal", "friction-lag-load"],
)
def test_rk4_agrees_with_solve_ivp(options: dict) -> None:
    """2 s of motion: RK4 (10 sub-steps, refined for stiff friction) vs DOP853 at rtol 1e-10."""
    rk4 = Plant(VERTICAL, DT, integrator="rk4", substeps=10, **options)
    ref = Plant(VERTICAL, DT, integrator="solve_ivp", **options)
    for plant in (rk4, ref):
        plant.reset(Y0, drive_force=VERTICAL.gravity_drive_forces(Y0))
    poses_rk4 = run(rk4, VERTICAL, 100)
    poses_ref = run(ref, VERTICAL, 100)
    assert np.ptp(poses_ref[:, :2], axis=0).min() > 1e-3  # a real motion, not a hold
    np.testing.assert_allclose(poses_rk4, poses_ref, rtol=0, atol=1e-6)
    np.testing.assert_allclose(rk4.drive_force, ref.drive_force, rtol=0, atol=1e-6)


def test_rk4_with_fast_current_lag_agrees_with_solve_ivp_under_force_steps() -> None:
    """tau = h/2: sampling the lag at the RK4 stage times would be ~3e-6 m off here."""
    lag = DriveParameters(current_lag=1e-3)
    rk4 = Plant(HORIZONTAL, DT, drives=lag, integrator="rk4", substeps=10)
    ref = Plant(HORIZONTAL, DT, drives=lag, integrator="solve_ivp")
    for k in range(50):
        sign = 1.0 if (k // 5) % 2 == 0 else -1.0  # square wave: a force step every 0.1 s
        cmd = np.array([10.0 * sign, -10.0 * sign, 8.0 * sign, 5.0])
        rk4.step(cmd)
        ref.step(cmd)
        np.testing.assert_allclose(rk4.y, ref.y, rtol=0, atol=1e-7)
    np.testing.assert_allclose(rk4.drive_force, ref.drive_force, rtol=0, atol=1e-8)


def test_stiff_friction_raises_the_rk4_step_count_unless_disabled() -> None:
    stiff = FrictionParameters(coulomb=3.0, smoothing_velocity=1e-4)
    assert Plant(VERTICAL, DT, friction=stiff).rk4_substeps > 10
    assert Plant(VERTICAL, DT, friction=stiff, resolve_friction=False).rk4_substeps == 10
    assert Plant(VERTICAL, DT, friction=FrictionParameters(viscous=20.0)).rk4_substeps == 10
    assert Plant(VERTICAL, DT).rk4_substeps == 10
    with pytest.raises(ValueError, match="smoothing_velocity"):
        Plant(VERTICAL, DT, friction=FrictionParameters(coulomb=3.0, smoothing_velocity=1e-9))


def test_derivative_matches_the_robot_dynamics_with_friction_and_load() -> None:
    fric = FrictionParameters(coulomb=2.0, viscous=15.0, stiction=3.0)
    load = np.array([1.0, -3.0, 0.2])
    plant = Plant(VERTICAL, DT, friction=fric, external_force=load)
    y, ydot, f = Y0, np.array([0.01, -0.02, 0.05]), np.array([20.0, 25.0, -3.0, 4.0])
    dstate = plant.derivative(np.concatenate([y, ydot]), f)
    f_fric = friction_force(VERTICAL.drive_velocity(y, ydot), fric)
    np.testing.assert_array_equal(dstate[:3], ydot)
    np.testing.assert_allclose(
        dstate[3:], VERTICAL.acceleration(y, ydot, f + f_fric, load), rtol=1e-13, atol=1e-13
    )
    lagged = Plant(VERTICAL, DT, drives=DriveParameters(current_lag=2e-3))
    dstate = lagged.derivative(np.concatenate([y, ydot, np.zeros(4)]), f)
    np.testing.assert_allclose(dstate[6:], f / 2e-3)
    with pytest.raises(ValueError, match=r"state: expected \(10,\), got \(6,\)"):
        lagged.derivative(np.concatenate([y, ydot]), f)


# ---------------------------------------------------------------- encoders
def test_encoder_resolution_and_quantization() -> None:
    offsets = (5e-4, -2e-4, 0.0, 3.3e-6)
    plant = Plant(VERTICAL, DT, encoders=EncoderParameters(zero_offsets=offsets))
    res = plant.resolution
    assert res == pytest.approx(0.010 / (3.0 * 2000))  # 1.67 um at the carriage
    rng = np.random.default_rng(1)
    for _ in range(50):
        y = rng.uniform([-0.12, -0.12, -0.17], [0.12, 0.12, 0.17])
        plant.reset(y)
        meas = plant.measure()
        counts = meas / res
        np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)
        truth = plant.true_drive_positions() + np.array(offsets)
        assert np.max(np.abs(meas - truth)) <= 0.5 * res * (1 + 1e-9)
    np.testing.assert_array_equal(plant.true_drive_positions(), VERTICAL.inverse_kinematics(y))


def test_zero_offsets_shift_the_measurement_and_break_consistency() -> None:
    plain = Plant(VERTICAL, DT)
    shifted = Plant(VERTICAL, DT, encoders=EncoderParameters(zero_offsets=(5e-4, 0, 0, -1e-4)))
    for plant in (plain, shifted):
        plant.reset(Y0)
    difference = shifted.measure() - plain.measure()
    np.testing.assert_allclose(difference, [5e-4, 0.0, 0.0, -1e-4], atol=plain.resolution)
    assert abs(VERTICAL.consistency_residual(shifted.measure())) > 5e-4


def test_encoder_noise_is_reproducible_per_seed() -> None:
    def readings(seed: int, n: int = 200) -> np.ndarray:
        plant = Plant(VERTICAL, DT, encoders=EncoderParameters(noise=3.0), seed=seed)
        plant.reset(Y0)
        return np.array([plant.measure() for _ in range(n)])

    first = readings(7)
    np.testing.assert_array_equal(first, readings(7))
    assert not np.array_equal(first, readings(8))
    # reset re-seeds: a reset plant repeats its noise.
    plant = Plant(VERTICAL, DT, encoders=EncoderParameters(noise=3.0), seed=7)
    plant.reset(Y0)
    plant.measure()
    plant.reset(Y0)
    np.testing.assert_array_equal(plant.measure(), first[0])
    # Noise std in counts, plus the 1/12 count^2 of quantization.
    errors = (readings(3, 2000) - plant.true_drive_positions()) / plant.resolution
    assert np.std(errors) == pytest.approx(math.sqrt(9.0 + 1.0 / 12.0), rel=0.05)


# ---------------------------------------------------------------- drives
def test_saturation_clips_and_flags() -> None:
    plant = Plant(HORIZONTAL, DT, drives=DriveParameters(max_force=160.0))
    clipped = Plant(HORIZONTAL, DT)
    info = plant.step(np.array([200.0, -300.0, 10.0, 160.0]))
    clipped.step(np.array([160.0, -160.0, 10.0, 160.0]))
    np.testing.assert_array_equal(info.saturated, [True, True, False, False])
    np.testing.assert_array_equal(info.applied, [160.0, -160.0, 10.0, 160.0])
    np.testing.assert_array_equal(plant.drive_force, [160.0, -160.0, 10.0, 160.0])
    np.testing.assert_array_equal(plant.y, clipped.y)


def test_current_lag_gives_a_first_order_force_response() -> None:
    tau = 0.01
    plant = Plant(HORIZONTAL, DT, drives=DriveParameters(current_lag=tau))
    u = np.array([10.0, -20.0, 5.0, 0.0])
    f_prev = np.zeros(4)
    for k in range(1, 6):
        info = plant.step(u)
        t = k * DT
        np.testing.assert_allclose(plant.drive_force, u * (1 - math.exp(-t / tau)), atol=1e-12)
        # Mean over the step of u + (F_prev - u) exp(-s/tau).
        mean = u + (f_prev - u) * tau / DT * (1 - math.exp(-DT / tau))
        np.testing.assert_allclose(info.applied, mean, atol=1e-12)
        f_prev = plant.drive_force
    # The lag delays the motion: less displacement after one sample than an ideal drive.
    ideal, lagged = Plant(HORIZONTAL, DT), Plant(HORIZONTAL, DT, drives=DriveParameters(tau))
    ideal.step(u)
    lagged.step(u)
    assert 0 < np.linalg.norm(lagged.y) < 0.7 * np.linalg.norm(ideal.y)


# ---------------------------------------------------------------- friction
def test_friction_law_opposes_velocity_and_shows_stiction() -> None:
    params = FrictionParameters(coulomb=3.0, viscous=20.0, stiction=5.0)
    v = np.linspace(-0.1, 0.1, 2001)
    f = friction_force(v, params)
    assert np.all(f * v <= 0)
    assert np.all(f[v != 0] != 0)
    assert friction_force(0.0, params) == 0.0
    # Peak (breakaway) near v_s / 10 ... v_s, then decays to Coulomb + viscous.
    assert np.max(np.abs(f[np.abs(v) < 2e-3])) == pytest.approx(5.0, rel=0.05)
    assert friction_force(0.05, params) == pytest.approx(-3.0 - 20.0 * 0.05, rel=1e-9)
    plant = Plant(HORIZONTAL, DT, friction=params)
    np.testing.assert_array_equal(plant.friction_force(v[:4]), friction_force(v[:4], params))


def test_friction_removes_energy() -> None:
    params = FrictionParameters(coulomb=3.0, viscous=20.0)
    plant = Plant(HORIZONTAL, DT, friction=params)
    plant.reset(Y0, ydot0=np.array([0.1, -0.05, 0.2]))
    energies = [HORIZONTAL.kinetic_energy(plant.y, plant.ydot)]
    for _ in range(25):
        plant.step(np.zeros(4))
        energies.append(HORIZONTAL.kinetic_energy(plant.y, plant.ydot))
    assert np.all(np.diff(energies) <= 1e-15)
    assert energies[-1] < 1e-3 * energies[0]


# ---------------------------------------------------------------- state and error paths
def test_reset_sets_state_time_and_force() -> None:
    plant = Plant(VERTICAL, DT)
    for _ in range(3):
        plant.step(np.ones(4))
    assert plant.t == pytest.approx(3 * DT)
    plant.reset(Y0, ydot0=[0.0, 0.1, 0.0], drive_force=[1.0, 2.0, 3.0, 4.0])
    assert plant.t == 0.0
    np.testing.assert_array_equal(plant.y, Y0)
    np.testing.assert_array_equal(plant.ydot, [0.0, 0.1, 0.0])
    np.testing.assert_array_equal(plant.drive_force, [1.0, 2.0, 3.0, 4.0])
    y = plant.y
    y[0] = 99.0  # a copy, not a view of the state
    assert plant.y[0] == Y0[0]


def test_external_force_can_change_between_steps() -> None:
    plant = Plant(HORIZONTAL, DT)
    plant.external_force = (0.0, 0.0, 0.5)
    plant.step(np.zeros(4))
    assert plant.y[2] > 0
    np.testing.assert_array_equal(plant.external_force, [0.0, 0.0, 0.5])


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: Plant(VERTICAL, 0.0), "dt must be"),
        (lambda: Plant(VERTICAL, DT, integrator="euler"), "integrator must be one of"),
        (lambda: Plant(VERTICAL, DT, substeps=0), "substeps must be an integer >= 1, got 0"),
        (lambda: Plant(VERTICAL, DT, seed=-1), "seed"),
        (lambda: Plant(VERTICAL, DT, external_force=(1.0, 2.0)), r"external_force: expected \(3,\), got \(2,\)"),
        (lambda: Plant(RobotParameters(), DT), "robot must be a SlidingStar"),
        (lambda: Plant(VERTICAL, DT, friction=DriveParameters()), "friction must be a Friction"),
        (
            lambda: FrictionParameters(coulomb=3.0, stiction=2.0),
            r"stiction \(2.0\) must be 0 or >=",
        ),
        (lambda: FrictionParameters(viscous=-1.0), "viscous must be a finite number >= 0"),
        (lambda: FrictionParameters(smoothing_velocity=0.0), "smoothing_velocity must be a finite number > 0"),
        (lambda: EncoderParameters(zero_offsets=(0.0, 0.0, 0.0)), "zero_offsets"),
        (lambda: EncoderParameters(counts_per_rev=0), "counts_per_rev"),
        (lambda: EncoderParameters(noise=-1.0), "noise"),
        (lambda: DriveParameters(max_force=0.0), "max_force must be a finite number > 0"),
        (lambda: DriveParameters(current_lag=-1e-3), "current_lag"),
    ],
)
def test_bad_construction_raises_value_error_naming_the_argument(build, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        build()


def test_bad_step_and_reset_arguments_raise() -> None:
    plant = Plant(VERTICAL, DT)
    with pytest.raises(ValueError, match=r"drive_force_cmd: expected \(4,\), got \(3,\)"):
        plant.step(np.zeros(3))
    with pytest.raises(ValueError, match="drive_force_cmd must be finite"):
        plant.step([0.0, np.inf, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"y0: expected \(3,\), got \(2,\)"):
        plant.reset(np.zeros(2))
    with pytest.raises(ValueError, match="ydot0"):
        plant.reset(np.zeros(3), ydot0=np.zeros(4))


def test_diverging_state_raises_simulation_error() -> None:
    plant = Plant(HORIZONTAL, DT)
    plant.reset(np.zeros(3), ydot0=np.array([0.0, 0.0, 1e3]))  # spins through psi = 90 deg
    with pytest.raises(SimulationError, match="plant"):
        for _ in range(10):
            plant.step(np.zeros(4))


def test_rk4_is_the_fourth_order_taylor_step_on_a_linear_system() -> None:
    """Known answer: one classical RK4 step on s' = A s + B u (u held) equals the degree-4 Taylor
    polynomial of the exact solution, and the ramped input of the planner is integrated exactly
    for a double integrator (RK4 is exact for polynomials of degree <= 3 in time)."""
    from gpcbench.integrate import rk4

    a = np.array([[0.0, 1.0], [-4.0, -0.3]])
    b = np.array([0.0, 2.0])
    h, u = 0.05, 1.5

    def f(s, uu):
        return (a @ np.array(s) + b * uu).tolist()

    s0 = np.array([0.2, -0.1])
    got = np.array(rk4(f, s0.tolist(), h, [(u, u, u)]))
    ah = a * h
    taylor = sum(np.linalg.matrix_power(ah, k) / math.factorial(k) for k in range(5))
    forced = sum(np.linalg.matrix_power(ah, k) / math.factorial(k + 1) for k in range(4)) @ (b * h * u)
    np.testing.assert_allclose(got, taylor @ s0 + forced, rtol=1e-14, atol=1e-16)
    # y'' = u0 + tau du over 1 s in 10 steps: y = u0/2 + du/6, v = u0 + du/2.
    steps = [(1.0 + 0.1 * i * 3.0, 1.0 + (0.1 * i + 0.05) * 3.0, 1.0 + (0.1 * i + 0.1) * 3.0) for i in range(10)]
    y, v = rk4(lambda s, uu: [s[1], uu], [0.0, 0.0], 0.1, steps)
    assert y == pytest.approx(0.5 + 3.0 / 6.0, rel=1e-13) and v == pytest.approx(1.0 + 1.5, rel=1e-13)


def test_plant_steps_are_rk4_on_the_robot_dynamics() -> None:
    """The plant integrates exactly robot.accelerations (with its load and friction) by integrate.rk4."""
    from gpcbench.drives import friction_law
    from gpcbench.integrate import rk4

    fric = FrictionParameters(coulomb=1.0, viscous=5.0)
    plant = Plant(VERTICAL, DT, friction=fric, external_force=(1.0, -2.0, 0.3), resolve_friction=False)
    law = friction_law(fric)
    y0, v0 = np.array([0.01, -0.03, 0.02]), np.array([0.1, -0.2, 0.3])
    plant.reset(y0, v0)
    u = [30.0, 10.0, -5.0, 2.0]
    plant.step(u)

    def f(s, force):
        return [*s[3:], *VERTICAL.accelerations(*s, force, (1.0, -2.0, 0.3), law)]

    want = rk4(f, [*y0.tolist(), *v0.tolist()], DT / plant.rk4_substeps, [(u, u, u)] * plant.rk4_substeps)
    np.testing.assert_array_equal(np.concatenate([plant.y, plant.ydot]), want)
