"""The structured planning solve (gpcbench.planning.window) against exact and dense references."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from gpcbench.control.predict import Predictor
from gpcbench.control.qp import solve_constrained
from gpcbench.errors import DimensionError
from gpcbench.planning.window import PlanWindow, row_keys


def _model(rng: np.random.Generator, ny: int = 2, nu: int = 3, dt: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """A perturbed double integrator of ny coordinates (state [y, ẏ]) with nu coupled inputs."""
    nx = 2 * ny
    A = np.eye(nx)
    A[:ny, ny:] = dt * np.eye(ny)
    A += 1e-3 * rng.standard_normal((nx, nx))
    g = rng.uniform(0.5, 2.0, (ny, nu))
    B = np.vstack([0.5 * dt * dt * g, dt * g])
    return A, B


def _exact_unconstrained(win: PlanWindow) -> np.ndarray:
    """U of min ‖Qt (Aʳx + Γ U − t)‖² + ‖Qu U‖² in exact rational arithmetic on the window's own Γ.

    U = Qu⁻² Γᵀ Qt z with (Qt Γ Qu⁻² Γᵀ Qt + I) z = Qt (t − Aʳ x), solved by Gaussian elimination.
    """
    r, nx, nu = win.markov.shape
    gamma = [[Fraction(float(win.markov[r - 1 - i, a, c])) for i in range(r) for c in range(nu)]
             for a in range(nx)]
    q = [Fraction(float(v)) for v in win.q_term]
    w = [Fraction(float(v)) ** -2 for v in np.tile(win.qu, r)]
    b = [q[a] * (Fraction(float(win.target[a])) - Fraction(float(win.free[r, a]))) for a in range(nx)]
    K = [[q[a] * q[c] * sum(gamma[a][j] * w[j] * gamma[c][j] for j in range(r * nu)) + (a == c)
          for c in range(nx)] + [b[a]] for a in range(nx)]
    for p in range(nx):  # no pivoting needed: K is symmetric positive definite
        for row in range(p + 1, nx):
            f = K[row][p] / K[p][p]
            K[row] = [x - f * y for x, y in zip(K[row], K[p], strict=True)]
    z = [Fraction(0)] * nx
    for p in range(nx - 1, -1, -1):
        z[p] = (K[p][nx] - sum(K[p][c] * z[c] for c in range(p + 1, nx))) / K[p][p]
    return np.array([float(w[j] * sum(gamma[a][j] * q[a] * z[a] for a in range(nx))) for j in range(r * nu)])


@pytest.mark.parametrize("seed", range(4))
def test_unconstrained_solve_is_exact_at_tiny_input_weight(seed: int) -> None:
    # λu = 1e-7 against λy = 1, as the planner uses it: the dense QR loses ~1e-9 here, the
    # subspace solve keeps ~1e-13 (measured); 1e-11 leaves two orders of headroom.
    rng = np.random.default_rng(seed)
    A, B = _model(rng)
    x = np.concatenate([rng.uniform(-0.1, 0.1, 2), np.zeros(2)])
    win = PlanWindow(A, B, x, 25, [1.0, 1.0, 10.0, 10.0], [0.1, -0.05, 0.0, 0.0], np.full(3, 1e-7))
    res = win.solve()
    exact = _exact_unconstrained(win)
    assert np.abs(res.U - exact).max() <= 1e-11 * np.abs(exact).max()
    assert res.info.status == "optimal" and res.info.active.size == 0 and res.info.iterations == 0


def _dense_rows(A: np.ndarray, B: np.ndarray, x: np.ndarray, r: int, step: np.ndarray, coef: np.ndarray,
                bound: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Terminal F, G and the state rows over U from the controller's dense prediction matrices."""
    nx, nu = B.shape
    F, G = Predictor(r, 0, r, False, nx, nx, nu).build(A, B, np.eye(nx))
    X0, Gb = (F @ x).reshape(r, nx), G.reshape(r, nx, r * nu)
    C = np.einsum("qa,qam->qm", coef, Gb[step - 1])
    d = bound - np.einsum("qa,qa->q", coef, X0[step - 1])
    return F[-nx:].copy(), G[-nx:].copy(), C, d


def test_input_rows_and_trajectory_match_the_dense_prediction() -> None:
    rng = np.random.default_rng(7)
    A, B = _model(rng)
    x = rng.standard_normal(4)
    r = 37  # not a power of two: the doubling's last block is partial
    win = PlanWindow(A, B, x, r, np.ones(4), np.zeros(4), np.full(3, 1e-3))
    step = np.array([1, 2, 17, 36, 37])
    coef, bound = rng.standard_normal((5, 4)), rng.standard_normal(5)
    _, _, C_ref, d_ref = _dense_rows(A, B, x, r, step, coef, bound)
    C, d = win.input_rows(step, coef, bound)
    assert np.allclose(C, C_ref, rtol=1e-12, atol=1e-15) and np.allclose(d, d_ref, rtol=1e-12, atol=1e-15)
    U = rng.standard_normal(r * 3)
    X = win.trajectory(U)
    sim = [x]
    for u in U.reshape(r, 3):
        sim.append(A @ sim[-1] + B @ u)
    assert np.allclose(X, np.array(sim), rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("seed", range(30))
def test_constrained_solve_equals_the_dense_qp(seed: int) -> None:
    # Random state rows (some violated by the unconstrained optimum) and input-bound rows, with
    # the warm start a random subset: the optimum, its cost and its active set are the dense QP's.
    rng = np.random.default_rng(100 + seed)
    A, B = _model(rng)
    r, nx, nu = int(rng.integers(3, 30)), 4, 3
    x = np.concatenate([rng.uniform(-0.1, 0.1, 2), np.zeros(2)])
    qt, target, qu = np.array([1.0, 1.0, 10.0, 10.0]), np.zeros(4), np.full(nu, 10.0 ** rng.uniform(-3, -1))
    if seed % 2:  # one weight row per move (the planner's arrival taper)
        qu = qu[None, :] * rng.uniform(0.5, 3.0, (r, 1))
    weights = qu.reshape(-1) if qu.ndim == 2 else np.tile(qu, r)
    win = PlanWindow(A, B, x, r, qt, target, qu)
    free = win.solve()
    # Distinct rows ±x_c(step), c in {0, 1} (a repeated row would make the active set ambiguous).
    pick = np.sort(rng.choice(4 * r, int(rng.integers(1, 3 * r)), replace=False))
    q, step, c, sign = pick.size, 1 + pick // 4, (pick // 2) % 2, np.where(pick % 2, -1.0, 1.0)
    coef = np.zeros((q, nx))
    coef[np.arange(q), c] = sign
    # Bounds between the start and the unconstrained path: many rows violated, all feasible at x(0).
    along = np.einsum("qa,qa->q", coef, free.X[step])
    bound = np.maximum(np.einsum("qa,a->q", coef, x), along - rng.uniform(0.0, 1.0, q) * np.abs(along)) + 1e-3
    U_max = 1.2 * np.abs(free.U).max() * rng.uniform(0.3, 1.0)
    C_in = np.vstack([np.eye(r * nu), -np.eye(r * nu)])
    d_in = np.full(2 * r * nu, U_max)
    d_in[rng.random(2 * r * nu) < 0.2] = np.inf
    warm = np.sort(rng.choice(q + 2 * r * nu, int(rng.integers(0, 5)), replace=False))
    res = win.solve(step, coef, bound, C_in, d_in, warm)
    F, G, C_s, d_s = _dense_rows(A, B, x, r, step, coef, bound)
    U, cost, info = solve_constrained(F, G, x, target, qt, weights, np.vstack([C_s, C_in]),
                                      np.concatenate([d_s, d_in]))
    assert res.info.status == info.status == "optimal"
    scale = max(np.abs(U).max(), 1e-12)
    assert np.abs(res.U - U).max() <= 1e-9 * scale
    assert abs(res.cost - cost) <= 1e-9 * cost
    assert set(res.info.active.tolist()) == set(info.active.tolist())
    assert res.X[0] == pytest.approx(x)
    lhs = np.concatenate([np.einsum("qa,qa->q", coef, res.X[step]), C_in @ res.U])
    assert (lhs <= np.concatenate([bound, d_in]) + 1e-9).all()


def test_response_is_the_combination_of_the_predicted_states() -> None:
    # C U + c = coef · x(step) on the trajectory, for every step 0..r (the drive rows' poses).
    rng = np.random.default_rng(8)
    A, B = _model(rng)
    r = 17
    win = PlanWindow(A, B, rng.standard_normal(4), r, np.ones(4), np.zeros(4), np.full(3, 1e-3))
    step = rng.integers(0, r + 1, 40)
    coef = rng.standard_normal((40, 4))
    U = rng.standard_normal(r * 3)
    C, c = win.response(step, coef)
    X = win.trajectory(U)
    assert np.allclose(C @ U + c, np.einsum("qa,qa->q", coef, X[step]), rtol=1e-12, atol=1e-12)


def test_infeasible_rows_are_reported_by_their_index() -> None:
    rng = np.random.default_rng(3)
    A, B = _model(rng)
    win = PlanWindow(A, B, np.zeros(4), 10, np.ones(4), np.array([0.1, 0.0, 0.0, 0.0]), np.full(3, 1e-3))
    # x₀(5) <= −0.01 and x₀(5) >= 0.01 (rows 1, 2; row 0 is harmless).
    coef = np.array([[0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.0]])
    res = win.solve(np.array([3, 5, 5]), coef, np.array([1.0, -0.01, -0.01]))
    assert res.info.status == "infeasible" and res.info.violated in (1, 2)


def test_row_keys_match_rows_of_the_next_solve() -> None:
    # Solve at sample 4 with r = 6 and at sample 5 with r = 5: the same kind at the same absolute
    # step (and the drive rows of the same absolute move) share a key.
    k4 = row_keys(np.array([2, 3]), np.array([0, -1, -2, -2, -2, -2]), 4, 2, 4)
    k5 = row_keys(np.array([1, 2]), np.array([0, -1, -2, -2]), 2, 1, 5)
    assert k4[0] == k5[0] and k4[0] != k5[1]
    assert k4[4:].tolist() == k5[2:].tolist()  # move 1 of solve 4 is move 0 of solve 5
    # With two rate rows into the hold after the moves' rows: the same keys for the moves, and the
    # hold rows keep theirs from solve to solve, apart from every move's.
    t4 = row_keys(np.array([2, 3]), np.array([0, -1] + [-2] * 6), 6, 2, 4, tail=2)
    t5 = row_keys(np.array([1, 2]), np.array([0, -1] + [-2] * 4), 4, 1, 5, tail=2)
    assert t4[:6].tolist() == k4.tolist() and t5[:4].tolist() == k5.tolist()
    assert t4[-2:].tolist() == t5[-2:].tolist() and not set(t4[-2:]) & set(t4[:-2])


def test_bad_inputs_raise() -> None:
    A, B = _model(np.random.default_rng(0))
    with pytest.raises(ValueError, match="qu: expected weights > 0"):
        PlanWindow(A, B, np.zeros(4), 5, np.ones(4), np.zeros(4), np.zeros(3))
    with pytest.raises(ValueError, match="x"):
        PlanWindow(A, B, np.zeros(3), 5, np.ones(4), np.zeros(4), np.ones(3))
    with pytest.raises(DimensionError, match=r"qu: expected \(5, 3\)"):
        PlanWindow(A, B, np.zeros(4), 5, np.ones(4), np.zeros(4), np.ones((6, 3)))


# --------------------------------------------------------------------------- plan horizon cap


def _plan_cfg(**plan: object) -> dict:
    base = {"start": [-0.05, 0.0, 0.0], "end": [0.05, 0.0, 0.0]}
    return {"plan": {**base, **plan}, "simulation": {"sample_time": 0.02}}


def test_plans_beyond_the_controller_horizon_validate_up_to_max_plan_horizon() -> None:
    from gpcbench.config import ExperimentConfig
    from gpcbench.config._base import MAX_PLAN_HORIZON, MAX_PREDICTION_HORIZON

    assert MAX_PLAN_HORIZON > MAX_PREDICTION_HORIZON
    cfg = ExperimentConfig.model_validate(_plan_cfg(duration=MAX_PLAN_HORIZON * 0.02))
    assert cfg.plan is not None and cfg.plan.horizon(0.02) == MAX_PLAN_HORIZON
    with pytest.raises(ValueError, match=f"plan.max_horizon is {MAX_PLAN_HORIZON + 1} samples; at most "
                                         f"{MAX_PLAN_HORIZON}"):
        ExperimentConfig.model_validate(_plan_cfg(duration=(MAX_PLAN_HORIZON + 1) * 0.02))
    with pytest.raises(ValueError, match=f"exceeds the supported maximum {MAX_PLAN_HORIZON}"):
        ExperimentConfig.model_validate(_plan_cfg(max_horizon=MAX_PLAN_HORIZON + 1))


@pytest.mark.parametrize(("limits", "largest"), [({"drive_force_max": 100.0}, 288),
                                                 ({"drive_force_rate_max": 1e3}, 192)])
def test_plans_with_drive_limits_are_capped_by_their_row_memory(limits: dict, largest: int) -> None:
    from gpcbench.config import ExperimentConfig
    from gpcbench.config._base import MAX_PREDICTION_BYTES
    from gpcbench.planning.constraints import PlanLimits, drive_row_bytes

    ExperimentConfig.model_validate(_plan_cfg(max_horizon=largest, **limits))
    with pytest.raises(ValueError, match="MB of prediction matrices; at most 64 MB"):
        ExperimentConfig.model_validate(_plan_cfg(max_horizon=largest + 1, **limits))
    # The estimate the cap uses is the memory the rows take: the shared template of the size class
    # (S, B and C for 64 moves) and the copy of a 50-move solve's rows (kinds·4·50 x 4·50).
    N, rate = 50, "drive_force_rate_max" in limits
    dc = PlanLimits(**limits).drive_rows(4, N, True, 0.02)
    assert dc.nc == 64
    C, _ = dc.build(None, np.zeros((64, 4)), np.zeros(4), np.zeros(4))
    held = dc._S.nbytes + dc._rows(None).nbytes + C.nbytes + C[: C.shape[0] * N // 64, : 4 * N].copy().nbytes
    assert held == drive_row_bytes(N, rate)
    assert drive_row_bytes(largest, rate) <= MAX_PREDICTION_BYTES < drive_row_bytes(largest + 1, rate)


def test_a_plan_longer_than_the_old_cap_reaches_the_end() -> None:
    # 1200 samples (the old cap was 500): every solve is O(N), so this is ~1 s; the double
    # integrator's plan with the paper's arrival is 3s² − 2s³ (paper §3.3) to O(1/N).
    from gpcbench.planning import plan_trajectory

    class DoubleIntegrator:
        ny = nu = 1

        def drift(self, y: np.ndarray, v: np.ndarray) -> np.ndarray:
            return np.zeros(1)

        def input_matrix(self, y: np.ndarray) -> np.ndarray:
            return np.eye(1)

        def to_actuator(self, u: np.ndarray, y: np.ndarray) -> np.ndarray:
            return u

    n = 1200
    plan = plan_trajectory(DoubleIntegrator(), [0.0], [1.0], 0.01, n, 5, input_weight=1e-8, substeps=1,
                           arrival="paper")
    s = np.arange(n + 1) / n
    assert abs(plan.pos[-1, 0] - 1.0) < 1e-9 and abs(plan.vel[-1, 0]) < 1e-9
    assert np.abs(plan.pos[:, 0] - s * s * (3 - 2 * s)).max() < 5.0 / n
