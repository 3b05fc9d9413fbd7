"""The compiled model stages (control/sample_kernel.py) against the same functions uncompiled."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from gpcbench.control import GPCController, sample_model
from gpcbench.control.discretize import SeriesEvaluator, discrete_increment, series_sum
from gpcbench.control.linearize import difference_coefficients, evaluator
from gpcbench.control.model import RobotModel
from gpcbench.control.predict import Predictor
from gpcbench.robot import SlidingStar


@pytest.fixture(scope="module")
def kern():
    sample_model.compile_kernel()  # loads numba's cache (compiles once per installation)
    mod = sample_model.kernel()
    assert mod is not None
    return mod


def _states(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xa = rng.normal(size=(n, 9)) * np.array([0.05, 0.05, 0.1, 0.5, 0.5, 1.0, 5.0, 5.0, 5.0])
    return xa


def test_linearization_is_the_numpy_path_bit_for_bit(kern):
    robot = SlidingStar()
    model = RobotModel(robot)
    geom = np.array([robot._a, robot._b, robot._mp, robot._ir, robot._md])
    fe = evaluator(model.drift, 3, finite=False)
    a2, g = np.empty((3, 3)), np.empty((3, 4))
    for xa in _states(300):
        assert kern.linearization(geom, xa, 1e-8, a2, g)
        a1_ref, a2_ref = difference_coefficients(model.drift_batch, fe, xa[:3].copy(), xa[3:6].copy(), 1e-8)
        assert not a1_ref.any()
        np.testing.assert_array_equal(a2, a2_ref)
        np.testing.assert_array_equal(g, model.input_matrix(xa[:3].copy()))


def test_linearization_leaves_the_zero_rule_to_the_numpy_path(kern):
    robot = SlidingStar()
    geom = np.array([robot._a, robot._b, robot._mp, robot._ir, robot._md])
    a2, g = np.full((3, 3), 7.0), np.full((3, 4), 7.0)
    for v in ([0.0, 0.1, 0.2], [0.1, 1e-9, 0.2], [0.1, 0.2, -0.0]):
        assert not kern.linearization(geom, np.array([0.0, 0.0, 0.0, *v]), 1e-8, a2, g)
    assert (a2 == 7.0).all() and (g == 7.0).all()  # nothing written


def test_series_increment_and_markov_table_equal_the_plain_functions(kern):
    rng = np.random.default_rng(1)
    for incremental, n_x, n_u in ((False, 6, 4), (True, 9, 4), (False, 6, 3)):
        se = SeriesEvaluator(n_x, n_u, 12)
        aug = np.zeros((n_x + n_u, n_x + n_u))
        aug[:n_x] = rng.normal(size=(n_x, n_x + n_u))
        P2, s2 = se.powers.copy(), np.empty_like(se._sum)
        series_sum(se.powers, se.coef, aug, 0.02, se._power, se._sum)
        kern.series_sum(P2, se.coef, aug, 0.02, np.empty_like(se._power), s2)
        np.testing.assert_allclose(s2, se._sum, rtol=1e-14, atol=1e-15)
        A, B = rng.normal(size=(n_x, n_x)) * 0.3, rng.normal(size=(n_x, n_u))
        C = rng.normal(size=(3, n_x))
        for N, No, Nu in ((10, 0, 10), (10, 1, 9), (50, 0, 7), (1, 0, 1)):
            ref = Predictor(N, No, Nu, incremental, n_x, 3, n_u)
            fast = Predictor(N, No, Nu, incremental, n_x, 3, n_u)
            fast.kernel = kern.markov_table
            F1, G1 = ref.build(A, B, C)
            F2, G2 = fast.build(A[:, :], B, C)
            scale = np.abs(G1).max()
            np.testing.assert_allclose(F2, F1, rtol=1e-12, atol=1e-12 * np.abs(F1).max())
            np.testing.assert_allclose(G2, G1, rtol=1e-12, atol=1e-12 * scale)
    E = rng.normal(size=(9, 9))
    a12, g = rng.normal(size=(3, 6)), rng.normal(size=(3, 4))
    for ref, got in zip(discrete_increment(E[:6, :6], E[:6, 6:], a12, g, 0.02),
                        kern.discrete_increment(E[:6, :6], E[:6, 6:], a12, g, 0.02), strict=True):
        np.testing.assert_allclose(got, ref, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("variant, increment", [("absolute", "continuous"), ("incremental", "continuous"),
                                                ("incremental", "discrete")])
def test_the_controller_gives_the_same_step_with_and_without_the_kernels(kern, monkeypatch, variant, increment):
    model = RobotModel(SlidingStar())
    fast = GPCController(model, 0.02, prediction_horizon=10, control_horizon=9, variant=variant, increment=increment,
                         compiled="always")
    monkeypatch.setattr(sample_model.KERNELS, "loaded", False)  # as with no cache: the plain functions
    plain = GPCController(model, 0.02, prediction_horizon=10, control_horizon=9, variant=variant, increment=increment)
    assert fast._sample.kernels is not None and plain._sample.kernels is None
    w = np.tile([0.01, -0.02, 0.03], (10, 1))
    states = _states(40, 2)
    states[0, 3:6] = 0.0  # at rest: the zero rule, the numpy linearization in both
    for xa in states:
        s1, s2 = fast.step(xa, w), plain.step(xa, w)
        np.testing.assert_allclose(s1.u, s2.u, rtol=1e-9, atol=1e-9 * np.abs(s2.u).max())
        assert s1.cost == pytest.approx(s2.cost, rel=1e-9)
        for (a, b) in zip(fast.linearized(), plain.linearized(), strict=True):
            if a is not None:
                np.testing.assert_array_equal(a, b)


def test_a_cache_older_than_a_source_is_not_used(kern, monkeypatch, tmp_path):
    newer = tmp_path / "dynamics.py"
    newer.write_text("")
    future = time.time() + 3600
    os.utime(newer, (future, future))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    assert sample_model.KERNELS.state() is True
    monkeypatch.setattr(sample_model.KERNELS, "sources", (*sample_model.KERNELS.sources, newer))
    assert sample_model.KERNELS.state() is None  # stale: kernel() would not load it


def test_the_loaded_kernels_never_compile(kern):
    with pytest.raises(TypeError):  # another argument type: no compile inside a run
        kern.markov_table(np.eye(2, dtype=np.float32), np.ones((2, 1)), np.ones((1, 2)),
                          np.empty((2, 1, 2)), np.empty((1, 2, 2)), np.empty((3, 1, 1)))


def test_auto_compiles_the_model_stages_only_where_numba_is_loaded_anyway(kern):
    from gpcbench.control.constrained import DriveConstraints

    model = RobotModel(SlidingStar())
    short = GPCController(model, 0.02, prediction_horizon=10, control_horizon=9, variant="incremental")
    assert short._sample.kernels is None  # the default run: no numba for a 10-sample window
    long = GPCController(model, 0.02, prediction_horizon=50, variant="absolute")  # a Riccati window
    assert long._sample.kernels is not None
    limited = GPCController(model, 0.02, prediction_horizon=10, variant="absolute",
                            constraints=DriveConstraints(n_act=4, nu=4, control_horizon=10, incremental=False, dt=0.02,
                                                         lower=[-32.0] * 4, upper=[32.0] * 4))
    assert limited._sample.kernels is not None
    never = GPCController(model, 0.02, prediction_horizon=50, variant="absolute", compiled="never")
    assert never._sample.kernels is None
    with pytest.raises(ValueError, match="compiled"):
        GPCController(model, 0.02, compiled="yes")


def test_the_default_run_does_not_import_numba(tmp_path):
    import subprocess
    import sys

    code = ("import sys, gpcbench\n"
            "sim = gpcbench.simulate_experiment(gpcbench.load_config({}))\n"
            "assert sim.status == 'completed', sim.status\n"
            "print('numba' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=tmp_path)
    assert out.stdout.strip() == "False"  # its cold start and memory do not pay for numba


def test_the_config_switch_reaches_the_controller(kern):
    import gpcbench
    from gpcbench.build import build_experiment
    from gpcbench.errors import ConfigError

    base = gpcbench.load_config({})
    for value, compiled in (("always", True), ("never", False), ("auto", False)):
        experiment = build_experiment(gpcbench.replace(base, **{"controller.compiled": value}))
        assert (experiment.policy.controller._sample.kernels is not None) is compiled, value
    with pytest.raises(ConfigError, match="controller.compiled: expected 'auto', 'always' or 'never'"):
        gpcbench.replace(base, **{"controller.compiled": "yes"})
