"""Stability margins of sampled loops: known answers, and the delay margin against delayed loops."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from gpcbench.control.margins import loop_margins
from gpcbench.errors import DimensionError

T = 0.02


def _static(gain: np.ndarray) -> tuple:
    """A static controller u = gain @ y as (A, B, C, D)."""
    gain = np.atleast_2d(gain)
    m, p = gain.shape
    return np.zeros((0, 0)), np.zeros((0, p)), np.zeros((m, 0)), gain


def _integrators(n: int) -> tuple:
    """n sampled integrators y(k+1) = y(k) + T u(k)."""
    return np.eye(n), T * np.eye(n), np.eye(n), np.zeros((n, n))


def _delayed_radius(plant: tuple, gain: np.ndarray, d: int) -> float:
    """Closed-loop spectral radius with a d-sample delay on every plant input (exact, augmented)."""
    A, B, C, _ = (np.asarray(x, dtype=float) for x in plant)
    n, m = B.shape
    # states: plant x, then the d delayed commands u(k-1) .. u(k-d)
    size = n + d * m
    Acl = np.zeros((size, size))
    Acl[:n, :n] = A
    if d == 0:
        Acl[:n, :n] += B @ gain @ C
    else:
        Acl[:n, n + (d - 1) * m:] = B
        Acl[n:n + m, :n] = gain @ C
        for j in range(1, d):
            Acl[n + j * m:n + (j + 1) * m, n + (j - 1) * m:n + j * m] = np.eye(m)
    return float(np.max(np.abs(np.linalg.eigvals(Acl))))


@pytest.mark.parametrize("kT", [0.2, 0.5, 1.0, 1.5])
def test_sampled_integrator_matches_the_closed_form(kT: float) -> None:
    # L = kT/(z - 1): pole 1 - kT, phase -180 deg at Nyquist where |L| = kT/2, and
    # |L| = 1 at w_c T = 2 asin(kT/2) with phase -(pi/2 + w_c T/2).
    m = loop_margins(_integrators(1), _static(np.array([[-kT / T]])), T)
    wc = 2.0 * math.asin(kT / 2.0) / T
    pm = math.pi / 2.0 - wc * T / 2.0
    assert m.spectral_radius == pytest.approx(abs(1.0 - kT), abs=1e-12)
    assert m.gain_margin_dB == pytest.approx(20 * math.log10(2.0 / kT), abs=1e-6)
    assert m.phase_margin_deg == pytest.approx(math.degrees(pm), abs=1e-6)
    assert m.delay_margin_s == pytest.approx(pm / wc, rel=1e-6)
    assert m.stable and len(m.inputs) == 1


@pytest.mark.parametrize("kT", [0.2, 0.5, 1.0])
def test_the_delay_margin_separates_stable_from_unstable_delays(kT: float) -> None:
    # An input delay of whole samples is exact in discrete time: the largest stable one is below
    # the margin, the next one above it is unstable.
    gain = np.array([[-kT / T]])
    tau = loop_margins(_integrators(1), _static(gain), T).delay_margin_s
    below, above = math.floor(tau / T), math.ceil(tau / T)
    assert below < tau / T < above
    assert _delayed_radius(_integrators(1), gain, below) < 1.0
    assert _delayed_radius(_integrators(1), gain, above) > 1.0


def test_mimo_loops_give_the_worst_input_and_the_common_delay() -> None:
    gains = np.diag([-0.3 / T, -1.2 / T])
    m = loop_margins(_integrators(2), _static(gains), T)
    one = [loop_margins(_integrators(1), _static(np.array([[g]])), T) for g in np.diag(gains)]
    assert m.gain_margin_dB == pytest.approx(min(x.gain_margin_dB for x in one), abs=1e-6)
    assert m.phase_margin_deg == pytest.approx(min(x.phase_margin_deg for x in one), abs=1e-6)
    assert m.delay_margin_s == pytest.approx(min(x.delay_margin_s for x in one), rel=1e-4)
    assert [x.phase_margin_deg for x in m.inputs] == pytest.approx([x.phase_margin_deg for x in one], abs=1e-6)


def test_coupled_loop_delay_margin_brackets_the_delayed_simulation_and_disk_margin_is_python_controls() -> None:
    # A rotation couples the two integrators: loop-at-a-time margins and the disk margin differ.
    angle = 0.6
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    plant = (np.eye(2), T * rot, np.eye(2), np.zeros((2, 2)))
    gain = -0.8 / T * np.eye(2)
    m = loop_margins(plant, _static(gain), T)
    assert m.stable
    below, above = math.floor(m.delay_margin_s / T), math.ceil(m.delay_margin_s / T)
    assert _delayed_radius(plant, gain, below) < 1.0 < _delayed_radius(plant, gain, above)
    loop = -control.ss(*_static(gain), T) * control.ss(*plant, T)
    grid = np.logspace(math.log10(1e-4 * math.pi / T), math.log10(math.pi / T * (1 - 1e-9)), 2000)
    # loop_margins refines the grid around the worst frequency: never above python-control's
    # value on the plain grid, and close to it (the minimum moves only between grid points)
    on_grid = float(control.disk_margins(loop, grid)[0])
    assert m.disk_margin <= on_grid + 1e-12
    assert m.disk_margin == pytest.approx(on_grid, rel=1e-4)
    assert 0.0 < m.disk_margin < 2.0


def test_dynamic_controller_pi_on_an_integrator() -> None:
    # PI controller x(k+1) = x(k) + e(k), u = ki T x + kp e with e = -y; against a direct build.
    kp, ki = 20.0, 50.0
    ctrl = (np.array([[1.0]]), np.array([[-1.0]]), np.array([[ki * T]]), np.array([[-kp]]))
    m = loop_margins(_integrators(1), ctrl, T)
    closed = control.feedback(control.ss(*_integrators(1), T), control.ss(*ctrl, T), sign=1)
    assert m.spectral_radius == pytest.approx(float(np.max(np.abs(closed.poles()))), abs=1e-12)
    below = math.floor(m.delay_margin_s / T)
    assert _delayed_radius_dynamic(ctrl, below) < 1.0 < _delayed_radius_dynamic(ctrl, below + 1)


def _delayed_radius_dynamic(ctrl: tuple, d: int) -> float:
    """Integrator plant, dynamic controller, d-sample input delay: closed-loop spectral radius."""
    Ak, Bk, Ck, Dk = (np.asarray(x, dtype=float) for x in ctrl)
    # states [y, xk, u(k-1..k-d)]; u(k) = Ck xk - Dk... with y the measurement
    n = 2 + d
    A = np.zeros((n, n))
    A[0, 0] = 1.0
    A[1, 0], A[1, 1] = Bk[0, 0], Ak[0, 0]
    if d == 0:
        A[0, 0] += T * Dk[0, 0]
        A[0, 1] = T * Ck[0, 0]
    else:
        A[0, n - 1] = T
        A[2, 0], A[2, 1] = Dk[0, 0], Ck[0, 0]
        for j in range(3, n):
            A[j, j - 1] = 1.0
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def test_unstable_loop_has_no_delay_margin() -> None:
    m = loop_margins(_integrators(1), _static(np.array([[-2.5 / T]])), T)
    assert not m.stable and m.spectral_radius == pytest.approx(1.5)
    assert m.delay_margin_s == 0.0


def test_shapes_are_checked_python_control_style() -> None:
    with pytest.raises(DimensionError, match=r"controller: expected 1 inputs and 1 outputs"):
        loop_margins(_integrators(1), _static(np.zeros((2, 1))), T)
    with pytest.raises(DimensionError, match=r"plant B: expected \(1, n\), got \(2, 1\)"):
        loop_margins((np.eye(1), np.zeros((2, 1)), np.eye(1), np.zeros((1, 1))), _static(np.zeros((1, 1))), T)
    with pytest.raises(ValueError, match="omega"):
        loop_margins(_integrators(1), _static(np.array([[-10.0]])), T, omega=[1.0, 1e6])
