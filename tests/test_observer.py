"""Kalman observer of [y, ẏ, ÿ] on the per-axis triple integrator (gpc.md §5.4)."""

from __future__ import annotations

import control
import numpy as np
import pytest

from gpcbench.control.observer import KalmanObserver, triple_integrator

DT = 0.02


def test_converges_on_a_constant_acceleration_trajectory():
    y0, v0, acc = np.array([0.01, -0.02, 0.1]), np.array([0.05, 0.0, -0.3]), np.array([2, -1, 0.5])
    obs = KalmanObserver(3, DT, measurement_std=[1.5e-6, 1.5e-6, 1e-5], jerk_std=[1e3, 1e3, 1e2])
    obs.reset(np.zeros(3))  # wrong initial position, velocity and acceleration
    for k in range(150):
        t = k * DT
        x_hat = obs.step(y0 + v0 * t + 0.5 * acc * t**2)
    truth = np.r_[y0 + v0 * t + 0.5 * acc * t**2, v0 + acc * t, acc]
    np.testing.assert_allclose(x_hat, truth, rtol=1e-9, atol=1e-9)


def test_acceleration_estimate_goes_to_zero_at_rest():
    obs = KalmanObserver(2, DT)
    obs.reset([0.1, 0.2], ydot0=[0.5, -0.5])  # believes it is moving
    for _ in range(100):
        x_hat = obs.step([0.1, 0.2])
    np.testing.assert_allclose(x_hat, [0.1, 0.2, 0, 0, 0, 0], atol=1e-10)
    np.testing.assert_allclose(obs.state, x_hat)


def test_first_step_returns_the_filtered_estimate():
    obs = KalmanObserver(1, DT)
    obs.reset([0.0])
    x_hat = obs.step([1e-3])
    K = obs.gain[:, 0]
    np.testing.assert_allclose(x_hat, K * 1e-3, rtol=1e-14)


def test_gain_solves_the_riccati_equation_and_matches_dlqe():
    sm, sj = 1.5e-6, 1e3
    obs = KalmanObserver(1, DT, measurement_std=sm, jerk_std=sj)
    A, gamma, H = triple_integrator(DT)
    P = obs.covariance[0]
    Q, R = sj**2 * np.outer(gamma, gamma), sm**2
    # DARE for the a-priori covariance: P = A (P - P Hᵀ (H P Hᵀ + R)⁻¹ H P) Aᵀ + Q.
    S = (H @ P @ H.T)[0, 0] + R
    residual = A @ (P - np.outer(P @ H.T, H @ P) / S) @ A.T + Q - P
    assert np.abs(residual).max() <= 1e-9 * np.abs(P).max()
    np.testing.assert_allclose(obs.gain[:, 0], (P @ H.T)[:, 0] / S, rtol=1e-12)
    # python-control's predictor gain L = A K (estimator x[n+1] = A x + L (y - C x)).
    L, _, _ = control.dlqe(A, gamma[:, None], H, [[sj**2]], [[sm**2]])
    np.testing.assert_allclose(np.ravel(L), A @ obs.gain[:, 0], rtol=1e-6)
    # Stable error dynamics.
    assert max(abs(np.linalg.eigvals(A - np.outer(A @ obs.gain[:, 0], H)))) < 1.0


def test_per_axis_parameters_give_per_axis_gains():
    obs = KalmanObserver(3, DT, measurement_std=[1.5e-6, 1.5e-6, 1e-5], jerk_std=1e3)
    assert obs.gain.shape == (3, 3)
    np.testing.assert_array_equal(obs.gain[:, 0], obs.gain[:, 1])
    assert not np.allclose(obs.gain[:, 0], obs.gain[:, 2])


def test_error_covariance_matches_theory_on_the_noise_model():
    """Truth = triple integrator driven by the assumed jerk noise, noisy measurements:
    the empirical error std of the filtered estimate matches P+ = (I - K H) P."""
    rng = np.random.default_rng(0)
    sm, sj = 1.5e-6, 1e3
    obs = KalmanObserver(1, DT, measurement_std=sm, jerk_std=sj)
    A, gamma, H = triple_integrator(DT)
    x = np.zeros(3)
    obs.reset([0.0])
    errors = []
    for k in range(6000):
        x_hat = obs.step(x[:1] + rng.normal(scale=sm, size=1))
        if k >= 500:
            errors.append(x_hat - x)
        x = A @ x + gamma * rng.normal(scale=sj)
    K = obs.gain[:, 0]
    P_post = (np.eye(3) - np.outer(K, H[0])) @ obs.covariance[0]
    np.testing.assert_allclose(np.std(errors, axis=0), np.sqrt(np.diag(P_post)), rtol=0.1)
    assert np.sqrt(P_post[0, 0]) < sm  # filtering beats the raw measurement


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        ((0, DT), {}, r"ny must be an integer >= 1, got 0"),
        ((3, 0.0), {}, r"dt must be a finite number > 0"),
        ((3, DT), {"measurement_std": 0.0}, r"measurement_std must be > 0"),
        ((3, DT), {"jerk_std": [1e3, -1.0, 1e3]}, r"jerk_std must be > 0"),
        ((3, DT), {"jerk_std": [1e3, 1e3]}, r"jerk_std: expected \(3,\), got \(2,\)"),
        ((3, DT), {"measurement_std": np.nan}, r"measurement_std must be finite"),
    ],
)
def test_invalid_arguments(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        KalmanObserver(*args, **kwargs)


def test_invalid_measurements():
    obs = KalmanObserver(3, DT)
    with pytest.raises(ValueError, match=r"y_meas: expected \(3,\), got \(2,\)"):
        obs.step([0.0, 0.0])
    with pytest.raises(ValueError, match=r"y_meas must be finite"):
        obs.step([0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match=r"y0: expected \(3,\), got \(1,\)"):
        obs.reset([0.0])
    with pytest.raises(ValueError, match=r"ydot0: expected \(3,\)"):
        obs.reset([0.0, 0.0, 0.0], ydot0=[1.0])
