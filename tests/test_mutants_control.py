"""Known-answer tests of the control/ modules that mutation testing showed missing (README "Hardening")."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from gpcbench.control.ldp import DAQPLeastDistance
from gpcbench.control.margins import InputMargins, loop_margins, loop_response
from gpcbench.control.observer import TripleIntegratorObserver, TrueStateObserver
from gpcbench.control.psd import PSDController, default_psd_gains
from gpcbench.control.working_set import WorkingSet, trsolve
from gpcbench.errors import DimensionError


def test_psd_proportional_only_loop_is_gain_times_error_and_clamps_with_the_excess_in_the_integral() -> None:
    ctrl = PSDController(0.02, gain=1000.0, integral_time=None, derivative_time=0.0, max_force=5.0, n=2)
    out = ctrl.step([0.002, 0.01], [0.0, 0.0])  # errors 2 mm and 10 mm
    np.testing.assert_allclose(out.unclamped, [2.0, 10.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.force, [2.0, 5.0], rtol=0, atol=1e-12)
    assert out.saturated.tolist() == [False, True]
    np.testing.assert_allclose(out.integral, [0.0, -5.0], rtol=0, atol=1e-12)  # back-calculation



def test_psd_step_reports_the_error_and_names_a_feedforward_of_the_wrong_shape() -> None:
    ctrl = PSDController(0.02)
    out = ctrl.step([0.01, 0.02, -0.01, 0.0], [0.0, 0.005, 0.0, 0.001])
    np.testing.assert_allclose(out.error, [0.01, 0.015, -0.01, -0.001], rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match=r"^feedforward: expected \(4,\), got \(3,\)"):
        ctrl.step(np.zeros(4), np.zeros(4), feedforward=np.zeros(3))


def test_psd_parameters_that_are_not_numbers_are_a_value_error_naming_the_parameter() -> None:
    # A missing per-drive entry (None, e.g. an empty YAML list item) is a bad value, not a crash.
    with pytest.raises(ValueError, match=r"^gain must be finite and > 0, got \[1000\.0, nan, 1000\.0, 1000\.0\]$"):
        PSDController(0.02, gain=[1e3, None, 1e3, 1e3])
    ctrl = PSDController(0.02, gain=[1000, 2000, 3000, 4000], max_force=100)  # integers are numbers
    assert ctrl.gain.dtype == np.float64 and ctrl.max_force.dtype == np.float64


@pytest.mark.parametrize("name", ["effective_mass", "bandwidth_hz", "damping"])
def test_default_psd_gains_name_the_bad_argument(name: str) -> None:
    with pytest.raises(ValueError, match=rf"^{name} must be a finite number > 0, got 0\.0$"):
        default_psd_gains(**{name: 0.0})


def test_psd_repr_shows_every_setting_scalar_or_per_drive() -> None:
    assert repr(PSDController(0.02)) == (
        "PSDController(dt=0.02, gain=5000.0, integral_time=0.16, derivative_time=0.064, "
        "derivative_filter=10.0, max_force=160.0, n=4, anti_windup=True)"
    )
    text = repr(PSDController(0.01, gain=[1.0, 2.0], integral_time=None, derivative_time=0.0,
                              derivative_filter=math.inf, max_force=[5.0, 6.0], n=2, anti_windup=False))
    assert text == (
        "PSDController(dt=0.01, gain=[1.0, 2.0], integral_time=inf, derivative_time=0.0, "
        "derivative_filter=inf, max_force=[5.0, 6.0], n=2, anti_windup=False)"
    )
    assert repr(PSDController(0.02, gain=7.0, n=1)).startswith("PSDController(dt=0.02, gain=7.0, integral_time=0.16")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"gain": math.inf}, "gain must be finite and > 0, got [inf, inf]"),
        ({"derivative_time": -0.01},
         "derivative_time must be finite and >= 0 (0 disables the D term), got [-0.01, -0.01]"),
        ({"derivative_filter": 0.0}, "derivative_filter must be > 0 (inf for no filter), got [0.0, 0.0]"),
        ({"max_force": [1.0, 0.0]}, "max_force must be > 0 (inf for no limit), got [1.0, 0.0]"),
        ({"feedforward": [0.0, math.inf]}, "feedforward must be finite, got [0.0, inf]"),
    ],
)
def test_psd_range_errors_state_the_rule_and_the_values(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError) as excinfo:
        PSDController(0.02, n=2, **kwargs)
    assert str(excinfo.value) == message


def test_psd_accepts_small_positive_limits_and_filter_ratios() -> None:
    # Every value above 0 is a valid limit or filter ratio, also below 1 (0.5 N, N_f = 0.5).
    ctrl = PSDController(0.02, gain=100.0, integral_time=None, derivative_time=0.0, derivative_filter=0.5,
                         max_force=0.5, n=1)
    out = ctrl.step([0.01], [0.0])  # P = 1 N, clamped to 0.5 N
    assert out.force.tolist() == [0.5] and out.saturated.tolist() == [True]


def test_psd_names_a_bad_sample_time_with_its_unit() -> None:
    with pytest.raises(ValueError, match=r"^dt must be a finite number > 0 \[s\], got 0\.0$"):
        PSDController(0.0)


# ---------------------------------------------------------------- control/observer.py
def test_true_state_observer_gives_the_truth_and_the_mean_acceleration_of_the_last_sample() -> None:
    states = iter([([0.1, 0.2], [1.0, -2.0]), ([0.12, 0.16], [1.5, -2.5]), ([0.15, 0.11], [1.5, -2.0])])
    obs = TrueStateObserver(2, 0.1, lambda: next(states))  # a new observer needs no reset
    np.testing.assert_allclose(obs.step([0.0, 0.0]), [0.1, 0.2, 1.0, -2.0, 0.0, 0.0])  # no previous velocity
    np.testing.assert_allclose(obs.step([0.0, 0.0]), [0.12, 0.16, 1.5, -2.5, 5.0, -5.0], rtol=1e-12)
    np.testing.assert_allclose(obs.step([0.0, 0.0]), [0.15, 0.11, 1.5, -2.0, 0.0, 5.0], rtol=1e-12, atol=1e-12)


def test_true_state_observer_checks_its_arguments_and_the_truth_it_reads() -> None:
    def truth() -> tuple:
        return np.zeros(1), np.zeros(1)

    assert TrueStateObserver(1, 0.02, truth).ny == 1
    with pytest.raises(ValueError, match=r"^ny must be an integer >= 1, got 0$"):
        TrueStateObserver(0, 0.02, truth)
    with pytest.raises(ValueError, match=r"^dt must be a finite number > 0 \[s\], got 0\.0$"):
        TrueStateObserver(1, 0.0, truth)
    with pytest.raises(ValueError, match=r"^y: expected \(2,\), got \(1,\)"):
        TrueStateObserver(2, 0.02, truth).step(np.zeros(2))
    with pytest.raises(ValueError, match=r"^ydot: expected \(1,\), got \(2,\)"):
        TrueStateObserver(1, 0.02, lambda: (np.zeros(1), np.zeros(2))).step(np.zeros(1))
    with pytest.raises(ValueError):  # a truth of three arrays is not (y, ydot)
        TrueStateObserver(1, 0.02, lambda: (np.zeros(1), np.zeros(1), np.zeros(1))).step(np.zeros(1))


def test_triple_integrator_observer_restored_from_its_prediction_continues_identically() -> None:
    obs = TripleIntegratorObserver(2, 0.02)
    obs.reset([0.0, 0.1])
    t = 0.02 * np.arange(30)
    meas = np.stack([0.5 * 2.0 * t**2, 0.1 + 0.3 * t], axis=1)
    for y in meas[:10]:
        obs.step(y)
    memory = obs.prediction
    copy = TripleIntegratorObserver(2, 0.02)
    copy.restore(memory)
    np.testing.assert_array_equal(copy.prediction, memory)
    for y in meas[10:]:
        np.testing.assert_array_equal(copy.step(y), obs.step(y))
    with pytest.raises(ValueError, match=r"^memory: expected \(6,\), got \(3,\)"):
        copy.restore(np.zeros(3))


# ---------------------------------------------------------------- control/ldp.py
def test_daqp_least_distance_with_paired_rows_and_a_warm_start_gives_the_box_projection() -> None:
    # min |U - (2, -3)|^2 s.t. |U_i| <= 1 as paired rows (upper 0, 1; lower 2, 3): U = (1, -1) with
    # rows 0 and 3 active and multipliers 2 (U* - U) = (2, 4), cold and warm started alike.
    R1 = np.asfortranarray(np.eye(2))
    C = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    pairs = (np.array([0, 1]), np.array([2, 3]))
    solver = DAQPLeastDistance()
    u_star, d = np.array([2.0, -3.0]), np.ones(4)
    B, hi, lo = C[pairs[0]], d[pairs[0]], -d[pairs[1]]  # the two-sided form lo <= B U <= hi
    for warm in (np.zeros(0, np.intp), np.array([0, 3]), np.array([3])):
        result = solver.solve(R1, u_star, B, hi, lo, B @ u_star, 1e-12, warm, pairs)
        assert result is not None
        U, z, active, multipliers, _ = result
        np.testing.assert_allclose(U, [1.0, -1.0], atol=1e-12)
        np.testing.assert_allclose(z, [-1.0, 2.0], atol=1e-12)
        assert active.tolist() == [0, 3]
        np.testing.assert_allclose(multipliers, [2.0, 4.0], atol=1e-12)

# ---------------------------------------------------------------- control/margins.py: loop_response
T = 0.02


def _static(gain: np.ndarray) -> tuple:
    """A static controller u = gain @ y as (A, B, C, D)."""
    gain = np.atleast_2d(gain)
    m, p = gain.shape
    return np.zeros((0, 0)), np.zeros((0, p)), np.zeros((m, 0)), gain


def test_loop_response_of_a_sampled_integrator_is_kT_over_z_minus_1_on_the_documented_grid() -> None:
    # P = T/(z - 1), u = -k y: L = -K P = kT/(z - 1) at z = exp(j w T).
    k = 25.0
    r = loop_response(([[1.0]], [[T]], [[1.0]], [[0.0]]), _static([[-k]]), T, n=50, lowest=1e-3)
    nyquist = math.pi / T
    assert r.omega.shape == (50,)
    np.testing.assert_allclose(r.omega[[0, -1]], [1e-3 * nyquist, nyquist * (1 - 1e-9)], rtol=1e-12)
    np.testing.assert_allclose(np.diff(np.log(r.omega)), np.log(1e3 * (1 - 1e-9)) / 49, rtol=1e-9)
    expected = k * T / (np.exp(1j * r.omega * T) - 1.0)
    np.testing.assert_allclose(r.loop_at_a_time, expected[None, :], rtol=1e-10)
    np.testing.assert_allclose(r.eigenvalues, expected[:, None], rtol=1e-10)
    assert r.loop_at_a_time.dtype == np.complex128 and r.eigenvalues.dtype == np.complex128


def test_loop_response_of_two_decoupled_loops_closes_the_other_and_sorts_the_loci_by_modulus() -> None:
    # Two decoupled integrators with gains 10 and 40: the loop at a time of input i is its own
    # k_i T/(z - 1) (closing the other changes nothing), and the loci are the two, smaller first.
    gains = np.array([10.0, 40.0])
    plant = (np.eye(2), T * np.eye(2), np.eye(2), np.zeros((2, 2)))
    r = loop_response(plant, _static(-np.diag(gains)), T, n=30)
    z1 = np.exp(1j * r.omega * T) - 1.0
    each = gains[:, None] * T / z1[None, :]
    np.testing.assert_allclose(r.loop_at_a_time, each, rtol=1e-9)
    np.testing.assert_allclose(r.eigenvalues, each.T, rtol=1e-9)
    assert np.all(np.diff(np.abs(r.eigenvalues), axis=1) >= 0)
    np.testing.assert_allclose(r.omega[0], 1e-4 * math.pi / T, rtol=1e-12)  # the default lowest
    assert loop_response(plant, _static(-np.diag(gains)), T).omega.shape == (600,)  # the default n


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"dt": 0.0}, ValueError, r"^dt must be a finite number > 0 \[s\], got 0\.0$"),
        ({"n": 1}, ValueError, r"^n must be an integer >= 2"),
        ({"lowest": 0.0}, ValueError, r"^lowest must"),
        ({"lowest": 1.0}, ValueError, r"^lowest must be below 1 \(a fraction of the Nyquist frequency\), got 1\.0$"),
        ({"controller": _static(np.ones((2, 1)))}, DimensionError,
         r"^controller: expected 1 inputs and 1 outputs, got 1 and 2$"),
        ({"plant": ([[1.0]], [[T]], [[1.0, 0.0]], [[0.0]])}, DimensionError, r"^plant C: expected"),
        ({"controller": (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[1.0, 2.0]])}, DimensionError,
         r"^controller D: expected \(1, 1\)"),
    ],
)
def test_loop_response_names_what_is_wrong(kwargs: dict, error: type, message: str) -> None:
    args = {"plant": ([[1.0]], [[T]], [[1.0]], [[0.0]]), "controller": _static([[-25.0]]), "dt": T} | kwargs
    with pytest.raises(error, match=message):
        loop_response(**args)


# ---------------------------------------------------------------- control/margins.py: loop_margins
def _delayed_integrator() -> tuple:
    """P = T / (z (z - 1)): a sampled integrator behind a one-sample input delay."""
    return np.array([[0.0, 0.0], [T, 1.0]]), np.array([[1.0], [0.0]]), np.array([[0.0, 1.0]]), np.zeros((1, 1))


@pytest.mark.parametrize("kT", [0.019, 0.2, 0.45])  # 0.019: the crossover below 1 rad/s
def test_margins_of_a_delayed_integrator_match_the_closed_form(kT: float) -> None:
    # L = kT / (z (z - 1)) has angle -(3 wT/2 + pi/2): the phase crosses -180 deg inside the band, at
    # wT = pi/3 where |L| = kT (gain margin 1/kT); |L| = 1 at w_c T = 2 asin(kT/2), phase margin
    # pi/2 - 3 w_c T / 2 and delay margin PM / w_c; closed-loop poles are the roots of z^2 - z + kT.
    m = loop_margins(_delayed_integrator(), _static([[-kT / T]]), T)
    theta = 2.0 * math.asin(kT / 2.0)
    pm = math.pi / 2.0 - 1.5 * theta
    assert m.spectral_radius == pytest.approx(max(abs(np.roots([1.0, -1.0, kT]))), rel=1e-12)
    assert m.stable
    assert m.gain_margin_dB == pytest.approx(-20.0 * math.log10(kT), rel=1e-9)
    assert m.phase_margin_deg == pytest.approx(math.degrees(pm), rel=1e-9)
    (one,) = m.inputs
    assert (one.gain_margin_dB, one.phase_margin_deg) == (m.gain_margin_dB, m.phase_margin_deg)
    # (the crossover frequency is found to ~1e-8 relative at the lowest one, 0.95 rad/s)
    assert one.delay_margin_s == pytest.approx(pm / (theta / T), rel=1e-7)
    assert m.delay_margin_s == pytest.approx(pm / (theta / T), rel=1e-7)
    # Balanced disk margin alpha = 2 / max |(1 - L)/(1 + L)| (independently, on a dense grid), and the
    # simultaneous gain and phase variations it guarantees.
    w = np.geomspace(1e-4 * math.pi / T, math.pi / T * (1 - 1e-9), 200_001)
    z = np.exp(1j * w * T)
    loop = kT / (z * (z - 1.0))
    alpha = 2.0 / np.max(np.abs((1.0 - loop) / (1.0 + loop)))
    assert m.disk_margin == pytest.approx(alpha, rel=1e-5)
    assert m.disk_gain_margin_dB == pytest.approx(20.0 * math.log10((2.0 + alpha) / (2.0 - alpha)), rel=1e-5)
    assert m.disk_phase_margin_deg == pytest.approx(math.degrees(2.0 * math.atan(alpha / 2.0)), rel=1e-5)


def test_a_loop_whose_phase_never_reaches_minus_180_has_an_infinite_gain_margin() -> None:
    # Backward-Euler integrator P = T z / (z - 1) under u = -k y: L(-1) = kT/2 > 0 is real but on the
    # positive side, so it is no phase crossover; the closed-loop pole is 1 / (1 + kT).
    k = 25.0
    m = loop_margins(([[1.0]], [[T]], [[1.0]], [[T]]), _static([[-k]]), T)
    assert m.gain_margin_dB == math.inf
    assert m.spectral_radius == pytest.approx(1.0 / (1.0 + k * T), rel=1e-12)


def test_a_marginally_stable_loop_is_not_stable_and_has_no_delay_margin() -> None:
    # Integrator under kT = 2: the closed-loop pole 1 - kT = -1 sits on the unit circle.
    m = loop_margins((np.eye(1), T * np.eye(1), np.eye(1), np.zeros((1, 1))), _static([[-2.0 / T]]), T)
    assert m.spectral_radius == pytest.approx(1.0, abs=1e-15) and not m.stable
    assert m.delay_margin_s == 0.0


def test_a_static_loop_has_no_poles_and_is_stable() -> None:
    m = loop_margins((np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[0.5]]), _static([[-1.0]]), T)
    assert m.spectral_radius == 0.0 and m.stable
    # |L| = 1/2 at every frequency: no crossover of either kind, so no margin is finite.
    assert m.inputs[0] == InputMargins(gain_margin_dB=math.inf, phase_margin_deg=math.inf, delay_margin_s=math.inf)


def test_loop_margins_of_a_pi_controller_on_an_integrator_warn_of_nothing() -> None:
    # The integrator's pole at z = 1 is where python-control evaluates the loop: no warning may leak
    # (pytest turns warnings into errors here).
    ctrl = (np.array([[1.0]]), np.array([[-1.0]]), np.array([[50.0 * T]]), np.array([[-20.0]]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = loop_margins((np.eye(1), T * np.eye(1), np.eye(1), np.zeros((1, 1))), ctrl, T)
    assert m.stable and math.isfinite(m.gain_margin_dB)


INTEGRATOR = (np.eye(1), T * np.eye(1), np.eye(1), np.zeros((1, 1)))


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"dt": 0.0}, ValueError, r"^dt must be a finite number > 0 \[s\], got 0\.0$"),
        ({"plant": (5.0, [[T]], [[1.0]], [[0.0]])}, DimensionError, r"^plant A: expected \(0, 0\), got \(\)"),
        ({"plant": (np.zeros((1, 2)), [[T]], [[1.0]], [[0.0]])}, DimensionError,
         r"^plant A: expected \(1, 1\), got \(1, 2\)"),
        ({"controller": (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[1.0, 2.0]])}, DimensionError,
         r"^controller D: expected \(1, 1\)"),
        ({"omega": [1.0]}, ValueError, r"^omega must hold >= 2 frequencies in \(0, pi/dt\) = \(0, 157\.08\) rad/s$"),
        ({"omega": [0.0, 1.0]}, ValueError, r"^omega must hold >= 2"),
        ({"omega": [1.0, math.pi / T]}, ValueError, r"^omega must hold >= 2"),
        ({"omega": [[1.0, 2.0]]}, DimensionError, r"^omega: expected \(n,\), got \(1, 2\)"),
    ],
)
def test_loop_margins_names_what_is_wrong(kwargs: dict, error: type, message: str) -> None:
    args = {"plant": INTEGRATOR, "controller": _static([[-25.0]]), "dt": T} | kwargs
    with pytest.raises(error, match=message):
        loop_margins(**args)


def test_loop_margins_accepts_any_two_frequencies_inside_the_band() -> None:
    # Two frequencies are enough, and below 1 rad/s as well as just under Nyquist.
    m = loop_margins(INTEGRATOR, _static([[-25.0]]), T, omega=[0.5, math.pi / T * (1 - 1e-6)])
    assert m.stable and 0.0 < m.disk_margin


def test_daqp_least_distance_workspace_reused_across_problems_gives_each_problems_answer() -> None:
    # One workspace, a sequence of different problems (new data, then another size, then two-sided
    # rows, then the first again): every answer is that of its own problem, checked by hand.
    solver = DAQPLeastDistance()
    R1 = np.asfortranarray(np.eye(2))
    none = np.zeros(0, np.intp)
    half = np.array([[1.0, 1.0]])  # U1 + U2 <= d
    cases = [
        (np.array([1.0, 2.0]), half, np.array([1.0]), None, [0.0, 1.0], [0], [2.0]),
        (np.array([3.0, 1.0]), half, np.array([2.0]), None, [2.0, 0.0], [0], [2.0]),
        (np.array([3.0, 1.0]), np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([1.0, 5.0]), None,
         [1.0, 1.0], [0], [4.0]),
        (np.array([2.0, -3.0]), np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]]), np.ones(4),
         (np.array([0, 1]), np.array([2, 3])), [1.0, -1.0], [0, 3], [2.0, 4.0]),
        (np.array([1.0, 2.0]), half, np.array([1.0]), None, [0.0, 1.0], [0], [2.0]),
    ]
    for u_star, C, d, pairs, U_expected, active_expected, mult_expected in cases:
        # The two-sided form lo <= B U <= hi of C U <= d (one-sided rows: lo = -inf).
        B, hi, lo = (C, d, np.full(d.size, -np.inf)) if pairs is None else (C[pairs[0]], d[pairs[0]], -d[pairs[1]])
        result = solver.solve(R1, u_star, B, hi, lo, B @ u_star, 1e-12, none, pairs)
        assert result is not None
        U, z, active, multipliers, _ = result
        np.testing.assert_allclose(U, U_expected, atol=1e-12)
        np.testing.assert_allclose(z, U - u_star, atol=1e-12)
        assert active.tolist() == active_expected
        np.testing.assert_allclose(multipliers, mult_expected, atol=1e-12)


# ---------------------------------------------------------------- control/working_set.py
def test_a_singular_triangular_factor_is_a_linalg_error_that_says_so() -> None:
    R = np.asfortranarray(np.array([[1.0, 2.0], [0.0, 0.0]]))
    with pytest.raises(np.linalg.LinAlgError, match=r"^constrained solve: the triangular factor R1 is singular$"):
        trsolve(R, np.ones(2))


def test_an_empty_working_set_is_the_unconstrained_optimum() -> None:
    R1 = np.asfortranarray(np.eye(2))
    u_star, C, d = np.array([1.0, 2.0]), np.array([[1.0, 1.0], [1.0, 0.0]]), np.array([1.0, 5.0])
    ws = WorkingSet(R1, u_star, C, d, np.full(2, 1e-12), [])
    np.testing.assert_array_equal(ws.U, u_star)
    np.testing.assert_array_equal(ws.z, np.zeros(2))
    assert ws.A.shape == (2, 0) and ws.lam.size == 0 and ws.dependent == -1
    np.testing.assert_array_equal(ws.viol, [2.0, -4.0])  # C u* - d


@pytest.mark.parametrize(("a", "kT", "factor"), [(1.1, 0.3, 0.1 / 0.3), (1.2, 0.5, 1.0 / 0.5)])
def test_a_conditionally_stable_loop_reports_the_nearer_of_its_two_gain_margins(a: float, kT: float,
                                                                                 factor: float) -> None:
    # Unstable plant T / (z (z - a)), a > 1, under u = -k y: z^2 - a z + kT is stable for kT in (a - 1, 1).
    # Lowering the gain by (a - 1)/kT (phase -180 deg at w = 0) or raising it by 1/kT (a pole pair
    # reaching the unit circle) destabilizes it; the margin is the factor nearer 1, in dB (negative
    # for a decrease).
    plant = (np.array([[0.0, 0.0], [T, a]]), np.array([[1.0], [0.0]]), np.array([[0.0, 1.0]]), np.zeros((1, 1)))
    m = loop_margins(plant, _static([[-kT / T]]), T)
    assert m.stable and m.spectral_radius == pytest.approx(max(abs(np.roots([1.0, -a, kT]))), rel=1e-12)
    assert m.gain_margin_dB == pytest.approx(20.0 * math.log10(factor), rel=1e-9)
