"""Known-answer tests of the control/ modules that mutation testing showed missing (README "Hardening")."""

from __future__ import annotations

import numpy as np

from gpcbench.control.psd import PSDController


def test_psd_proportional_only_loop_is_gain_times_error_and_clamps_with_the_excess_in_the_integral() -> None:
    ctrl = PSDController(0.02, gain=1000.0, integral_time=None, derivative_time=0.0, max_force=5.0, n=2)
    out = ctrl.step([0.002, 0.01], [0.0, 0.0])  # errors 2 mm and 10 mm
    np.testing.assert_allclose(out.unclamped, [2.0, 10.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.force, [2.0, 5.0], rtol=0, atol=1e-12)
    assert out.saturated.tolist() == [False, True]
    np.testing.assert_allclose(out.integral, [0.0, -5.0], rtol=0, atol=1e-12)  # back-calculation
