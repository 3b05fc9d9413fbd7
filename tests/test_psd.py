"""Tests of gpcbench.control.psd: the per-drive PSD baseline."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gpcbench.control.psd import PSDController, PSDStep, default_psd_gains

DT = 0.02


def _steps(ctrl: PSDController, errors: np.ndarray) -> list[PSDStep]:
    """Feed a sequence of errors (k, n) as q_ref = e, q_meas = 0."""
    return [ctrl.step(e, np.zeros(ctrl.n)) for e in errors]


def test_proportional_only() -> None:
    gains = np.array([1.0e3, 2.0e3, 5.0e3, 8.0e3])
    ctrl = PSDController(DT, gain=gains, integral_time=None, derivative_time=0.0)
    rng = np.random.default_rng(1)
    for _ in range(20):
        q_ref, q_meas = rng.uniform(-0.01, 0.01, 4), rng.uniform(-0.01, 0.01, 4)
        out = ctrl.step(q_ref, q_meas)
        np.testing.assert_allclose(out.force, gains * (q_ref - q_meas), rtol=1e-15)
        np.testing.assert_array_equal(out.integral, 0.0)
        assert not out.saturated.any()


def test_integral_accumulates() -> None:
    kp, ti = 5.0e3, 0.16
    ctrl = PSDController(DT, gain=kp, integral_time=ti, derivative_time=0.0, n=2)
    rng = np.random.default_rng(2)
    errors = rng.uniform(-0.005, 0.005, (30, 2))
    outs = _steps(ctrl, errors)
    # I(k) = K_p T/T_i Σ_{j<=k} e(j); u(k) = K_p e(k) + I(k)
    expected_i = kp * DT / ti * np.cumsum(errors, axis=0)
    np.testing.assert_allclose([o.integral for o in outs], expected_i, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose([o.force for o in outs], kp * errors + expected_i, rtol=1e-12,
                               atol=1e-12)
    # a constant error ramps the output by K_p T/T_i e per sample
    ctrl.reset()
    forces = [o.force[0] for o in _steps(ctrl, np.full((5, 2), 1e-3))]
    np.testing.assert_allclose(np.diff(forces), kp * DT / ti * 1e-3, rtol=1e-12)
    np.testing.assert_array_equal(PSDController(DT, integral_time=math.inf).step(
        np.ones(4) * 1e-3, np.zeros(4)).integral, 0.0)


@pytest.mark.parametrize("nf", [5.0, 10.0, 20.0])
def test_derivative_filter_step_response(nf: float) -> None:
    kp, td = 5.0e3, 0.064
    ctrl = PSDController(DT, gain=kp, integral_time=None, derivative_time=td,
                         derivative_filter=nf, max_force=math.inf, n=1)
    e = np.r_[0.0, np.full(40, 1e-3)]
    outs = _steps(ctrl, e[:, None])
    d = np.array([o.force[0] for o in outs]) - kp * e
    np.testing.assert_allclose(d, [o.derivative[0] for o in outs], rtol=1e-12, atol=1e-12)
    # closed form: D(k) = b a^(k−1) Δe for k >= 1, a = T_d/(T_d + N_f T), b = K_p T_d N_f/(…)
    a = td / (td + nf * DT)
    b = kp * td * nf / (td + nf * DT)
    k = np.arange(1, 41)
    np.testing.assert_allclose(d[1:], b * a ** (k - 1) * 1e-3, rtol=1e-9, atol=1e-12 * b * 1e-3)
    assert d[0] == 0.0
    # the filter converges to the continuous K_p T_d s/(1 + T_d s/N_f) as T → 0: first
    # sample K_p N_f Δe·(1 + N_f T/T_d)⁻¹ below the continuous peak K_p N_f Δe
    assert d[1] < kp * nf * 1e-3


def test_unfiltered_derivative_is_a_difference() -> None:
    ctrl = PSDController(DT, gain=1.0e3, integral_time=None, derivative_time=0.05,
                         derivative_filter=math.inf, max_force=math.inf, n=1)
    outs = _steps(ctrl, np.array([[0.0], [1e-3], [1e-3], [3e-3]]))
    np.testing.assert_allclose([o.derivative[0] for o in outs],
                               [0.0, 1e3 * 0.05 / DT * 1e-3, 0.0, 1e3 * 0.05 / DT * 2e-3],
                               rtol=1e-12)


def test_no_derivative_kick_on_first_step() -> None:
    ctrl = PSDController(DT, integral_time=None, max_force=math.inf)
    e = np.array([0.01, -0.02, 0.005, 0.0])
    first = ctrl.step(e, np.zeros(4))
    np.testing.assert_array_equal(first.derivative, 0.0)
    np.testing.assert_allclose(first.force, 5.0e3 * e)
    # a changed error then does produce a derivative term, and reset() re-arms the rule
    assert np.all(ctrl.step(2 * e, np.zeros(4)).derivative[e != 0] != 0.0)
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.step(3 * e, np.zeros(4)).derivative, 0.0)


def _long_saturation(anti_windup: bool) -> np.ndarray:
    """Integral sums under 500 samples of a constant error whose P term alone exceeds F_max."""
    ctrl = PSDController(DT, n=1, anti_windup=anti_windup)
    outs = _steps(ctrl, np.full((500, 1), 0.05))
    assert all(o.force[0] == 160.0 and o.saturated[0] for o in outs)
    return np.array([o.integral[0] for o in outs])


def test_anti_windup_keeps_the_integral_bounded() -> None:
    with_aw, without = _long_saturation(True), _long_saturation(False)
    # back-calculation holds P + I + D on the limit: I = F_max − K_p e, however long it lasts
    np.testing.assert_allclose(with_aw[1:], 160.0 - 5.0e3 * 0.05, rtol=1e-9)
    # without it, I grows by K_p T/T_i e every sample
    np.testing.assert_allclose(without, 5.0e3 * DT / 0.16 * 0.05 * np.arange(1, 501), rtol=1e-12)


def _samples_until_negative_after_reversal(anti_windup: bool) -> tuple[int, int]:
    """Saturate for 2 s, then let the error fall through zero as a closed loop would.

    Returns the samples from the start of the fall until the output leaves +F_max, and
    from the sign change of the error until the output is negative.
    """
    ctrl = PSDController(DT, n=1, anti_windup=anti_windup)
    errors = np.r_[np.full(100, 0.05), np.arange(0.0475, -0.01, -0.0025), np.full(400, -0.01)]
    force = np.array([o.force[0] for o in _steps(ctrl, errors[:, None])])
    crossing = int(np.nonzero(errors < 0)[0][0])
    below = np.nonzero(force[100:] < 160.0)[0]
    negative = np.nonzero(force[crossing:] < 0.0)[0]
    return (int(below[0]) if below.size else 10**9, int(negative[0]) if negative.size else 10**9)


def test_anti_windup_recovers_quickly_after_the_error_changes_sign() -> None:
    leave_aw, negative_aw = _samples_until_negative_after_reversal(True)
    leave, negative = _samples_until_negative_after_reversal(False)
    # with anti-windup the output follows the falling error at once and turns negative a
    # few integral times (T_i = 8 samples) after the error does
    assert leave_aw == 0 and negative_aw <= 25
    # without it the wound-up integral (3125 N) keeps the output at +F_max
    assert leave > 400 and negative > 400


@pytest.mark.parametrize(("anti_windup", "max_overshoot"), [(True, 0.05), (False, None)])
def test_anti_windup_in_a_saturating_closed_loop(anti_windup: bool, max_overshoot) -> None:
    # 8 kg mass, 0.1 m step: K_p e = 500 N saturates the 160 N drive
    ctrl = PSDController(DT, n=1, anti_windup=anti_windup)
    x = v = 0.0
    positions = []
    for _ in range(250):
        acc = ctrl.step([0.1], [x]).force[0] / 8.0
        x, v = x + v * DT + 0.5 * acc * DT**2, v + acc * DT
        positions.append(x)
    overshoot = (max(positions) - 0.1) / 0.1
    if max_overshoot is not None:
        assert overshoot < max_overshoot
        assert abs(positions[-1] - 0.1) < 1e-6
    else:
        assert overshoot > 0.3


def test_step_reports_saturation() -> None:
    ctrl = PSDController(DT, integral_time=None, derivative_time=0.0,
                         max_force=[10.0, 20.0, 30.0, 40.0])
    out = ctrl.step([0.001, 0.01, -0.01, 0.0], np.zeros(4))
    np.testing.assert_allclose(out.unclamped, [5.0, 50.0, -50.0, 0.0])
    np.testing.assert_allclose(out.force, [5.0, 20.0, -30.0, 0.0])
    np.testing.assert_array_equal(out.saturated, [False, True, True, False])


def test_feedforward_is_added_before_the_clamp() -> None:
    ctrl = PSDController(DT, integral_time=None, derivative_time=0.0, n=2, feedforward=[5.0, 150.0])
    out = ctrl.step([0.001, 0.004], [0.0, 0.0], feedforward=[1.0, 1.0])
    np.testing.assert_allclose(out.unclamped, [5.0 + 5.0 + 1.0, 20.0 + 150.0 + 1.0])
    np.testing.assert_allclose(out.force, [11.0, 160.0])


def _closed_loop_matrix(kp: float, ti: float, td: float, nf: float, m: float) -> np.ndarray:
    """One sample of PSD + ZOH double integrator, state [x, v, I(k−1), D(k−1), e(k−1)], r = 0."""
    a = td / (td + nf * DT)
    b = kp * td * nf / (td + nf * DT)
    ki = kp * DT / ti
    # e = −x; I = I⁻ + ki e; D = a D⁻ + b (e − e⁻); u = kp e + I + D
    e = np.array([-1.0, 0, 0, 0, 0])
    i_new = np.array([0, 0, 1.0, 0, 0]) + ki * e
    d_new = np.array([0, 0, 0, a, 0]) + b * (e - np.array([0, 0, 0, 0, 1.0]))
    u = kp * e + i_new + d_new
    x_new = np.array([1.0, DT, 0, 0, 0]) + DT**2 / (2 * m) * u
    v_new = np.array([0, 1.0, 0, 0, 0]) + DT / m * u
    return np.vstack([x_new, v_new, i_new, d_new, e])


def test_closed_loop_mass_with_constant_disturbance() -> None:
    mass, disturbance, reference = 8.0, 20.0, 0.01
    gains = default_psd_gains(effective_mass=mass)
    ctrl = PSDController(DT, n=1, **gains)
    # exact ZOH of m ẍ = F + d over one sample
    x = v = 0.0
    errors, forces = [], []
    for _ in range(400):
        out = ctrl.step([reference], [x])
        acc = (out.force[0] + disturbance) / mass
        x, v = x + v * DT + 0.5 * acc * DT**2, v + acc * DT
        errors.append(reference - x)
        forces.append(out.force[0])
    errors = np.abs(np.array(errors))
    # stays in the linear range, settles to zero error; the integral takes up the load
    assert max(np.abs(forces)) < 160.0
    assert errors[-50:].max() < 1e-12
    np.testing.assert_allclose(ctrl.integral, -disturbance, rtol=1e-9)
    # stable: spectral radius of the linear closed loop below 1
    rho = np.abs(np.linalg.eigvals(_closed_loop_matrix(gains["gain"], gains["integral_time"],
                                                        gains["derivative_time"], 10.0,
                                                        mass))).max()
    assert rho < 0.95


def test_closed_loop_without_integral_keeps_an_offset() -> None:
    mass, disturbance = 8.0, 20.0
    ctrl = PSDController(DT, n=1, integral_time=None)
    x = v = 0.0
    for _ in range(400):
        acc = (ctrl.step([0.0], [x]).force[0] + disturbance) / mass
        x, v = x + v * DT + 0.5 * acc * DT**2, v + acc * DT
    np.testing.assert_allclose(x, disturbance / 5.0e3, rtol=1e-9)


def test_default_gains_match_gpc_md() -> None:
    gains = default_psd_gains()
    omega = 2 * math.pi * 4.0
    assert gains == pytest.approx({"gain": 8.0 * omega**2, "integral_time": 4 / omega,
                                   "derivative_time": 1.6 / omega}, rel=1e-15)
    # the controller defaults are these values rounded (gpc.md §7)
    assert gains == pytest.approx({"gain": 5.0e3, "integral_time": 0.16,
                                   "derivative_time": 0.064}, rel=0.011)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dt": 0.0}, "dt must"),
        ({"dt": -0.02}, "dt must"),
        ({"dt": math.nan}, "dt must"),
        ({"gain": -1.0}, "gain must be finite and > 0"),
        ({"gain": 0.0}, "gain must"),
        ({"gain": [1.0, 2.0, 3.0]}, r"gain: expected a scalar or \(4,\), got \(3,\)"),
        ({"gain": np.ones((4, 1))}, "gain: expected"),
        ({"integral_time": 0.0}, "integral_time must be > 0, or None/inf"),
        ({"integral_time": [0.1, -0.1, 0.1, 0.1]}, "integral_time"),
        ({"derivative_time": -0.01}, "derivative_time must"),
        ({"derivative_time": math.inf}, "derivative_time must"),
        ({"derivative_filter": 0.0}, "derivative_filter must"),
        ({"max_force": 0.0}, "max_force must"),
        ({"max_force": math.nan}, "max_force must"),
        ({"n": 0}, "n must be an integer >= 1"),
        ({"n": 2.0}, "n must be an integer"),
        ({"feedforward": [1.0, 2.0]}, "feedforward: expected"),
    ],
)
def test_bad_parameters_raise(kwargs: dict, match: str) -> None:
    args = {"dt": DT} | kwargs
    dt = args.pop("dt")
    with pytest.raises(ValueError, match=match):
        PSDController(dt, **args)


@pytest.mark.parametrize(
    ("q_ref", "q_meas", "match"),
    [
        (np.zeros(3), np.zeros(4), r"q_ref: expected \(4,\), got \(3,\)"),
        (np.zeros(4), np.zeros((4, 1)), "q_meas: expected"),
        (np.zeros(4), [0.0, math.nan, 0.0, 0.0], "q_meas must be finite"),
    ],
)
def test_bad_step_inputs_raise(q_ref, q_meas, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PSDController(DT).step(q_ref, q_meas)


@pytest.mark.parametrize("kwargs", [{"effective_mass": 0.0}, {"bandwidth_hz": -1.0},
                                    {"damping": math.nan}])
def test_default_gains_reject_bad_arguments(kwargs: dict) -> None:
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        default_psd_gains(**kwargs)


def test_per_drive_parameters_mix_disabled_terms() -> None:
    # T_d = 0 with N_f = inf and T_i = inf on some drives must not produce NaN or warnings
    ctrl = PSDController(DT, gain=[1e3, 2e3, 3e3, 4e3], integral_time=[math.inf, 0.1, 0.2, 0.4],
                         derivative_time=[0.0, 0.05, 0.0, 0.1],
                         derivative_filter=[math.inf, math.inf, 10.0, 5.0], max_force=math.inf)
    ctrl.step(np.full(4, 0.01), np.zeros(4))
    out = ctrl.step(np.full(4, 0.02), np.zeros(4))
    ki = np.array([0.0, 2e3 * DT / 0.1, 3e3 * DT / 0.2, 4e3 * DT / 0.4])
    d = np.array([0.0, 2e3 * 0.05 / DT, 0.0, 4e3 * 0.1 * 5 / (0.1 + 5 * DT)]) * 0.01
    np.testing.assert_allclose(out.integral, ki * 0.03, rtol=1e-12)
    np.testing.assert_allclose(out.derivative, d, rtol=1e-12)
    np.testing.assert_allclose(out.force, np.array([1e3, 2e3, 3e3, 4e3]) * 0.02 + ki * 0.03 + d,
                               rtol=1e-12)
