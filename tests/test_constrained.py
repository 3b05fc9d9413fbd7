"""Constrained GPC: the active-set solver against an independent QP solver, the constraint rows,
and the closed loop with drive-force, rate and preload limits."""

from __future__ import annotations

import clarabel
import numpy as np
import pytest
import scipy.sparse as sp

from gpcbench.control import DriveConstraints, discretize, prediction_matrices, solve_constrained, solve_square_root
from gpcbench.control.qp import ActiveSetQP
from gpcbench.control.qp_compiled import compile_kernel
from gpcbench.control.solve import problem_arrays
from gpcbench.errors import DimensionError

DT = 0.02


# --------------------------------------------------------------------------- random GPC problems


def gpc_problem(rng: np.random.Generator, parts: dict | None = None):
    """A QP of the GPC's shapes: a random 3-DOF, 4-input model through the real prediction pipeline.

    Incremental ([y, ẏ, ÿ], nx = 9, input ũ) or absolute ([y, ẏ], nx = 6) continuous model with a
    random input matrix g and damping, discretized at 20 ms; N = 5..30, random No, Nu; λu
    log-uniform in 1e-8..1e-2; drive-force box, preload-like one-sided and rate rows from
    :class:`DriveConstraints` around the unconstrained forces (so that many rows are active),
    sometimes with duplicated, scaled and looser (redundant) copies of rows. `parts`, if given,
    receives the DriveConstraints and the arguments of its rows (``duplicated``: rows were added).
    """
    N = int(rng.integers(5, 31))
    No = int(rng.integers(0, min(3, N)))
    incremental = bool(rng.random() < 0.5)
    Nu = N if rng.random() < 0.5 else int(rng.integers(1, N + 1))
    g = rng.standard_normal((3, 4)) * 10 ** rng.uniform(-1, 1)
    a2 = -np.diag(rng.uniform(0, 5, 3))
    if incremental:
        Ac = np.block([[np.zeros((3, 3)), np.eye(3), np.zeros((3, 3))],
                       [np.zeros((3, 6)), np.eye(3)], [np.zeros((3, 3)), np.zeros((3, 3)), a2]])
        Bc = np.vstack([np.zeros((6, 4)), g])
    else:
        Ac = np.block([[np.zeros((3, 3)), np.eye(3)], [np.zeros((3, 3)), a2]])
        Bc = np.vstack([np.zeros((3, 4)), g])
    A, B = discretize(Ac, Bc, DT, method="zoh")
    C = np.eye(3, A.shape[0])
    F, G = prediction_matrices(A, B, C, N, No, Nu, incremental)
    x = rng.standard_normal(A.shape[0]) * np.r_[1e-2 * np.ones(3), 0.1 * np.ones(A.shape[0] - 3)]
    w = 0.02 * rng.standard_normal(F.shape[0])
    qu = 10 ** rng.uniform(-8, -2)
    u0, _ = solve_square_root(F, G, x, w, 1.0, qu)
    u_prev = rng.standard_normal(4) * 5
    offset = rng.standard_normal(4) * 10
    forces = offset + (u_prev if incremental else 0) + (DT * np.cumsum(u0.reshape(Nu, 4), axis=0) if incremental
                                                       else u0.reshape(Nu, 4))
    span = np.abs(forces).max(axis=0)
    upper = span * rng.uniform(0.3, 1.2, 4) + 0.1
    lower = -span * rng.uniform(0.3, 1.2, 4) - 0.1
    if rng.random() < 0.3:  # preload-like: a one-sided band on some drives
        lower = np.where(rng.random(4) < 0.5, 0.1 * upper, lower)
    rate = float(rng.uniform(0.2, 2.0) * np.abs(np.diff(forces, axis=0, prepend=offset[None])).max() / DT) \
        if rng.random() < 0.5 else None
    dc = DriveConstraints(n_act=4, nu=4, control_horizon=Nu, incremental=incremental, dt=DT, lower=lower,
                          upper=upper, rate=rate, horizon=int(rng.integers(1, Nu + 1)) if rng.random() < 0.2 else None)
    # The previous command lies within the box (it met the constraints), so the problem is feasible.
    f_prev = np.clip(forces[0] + rng.standard_normal(4), 0.9 * lower + 0.1 * upper, 0.1 * lower + 0.9 * upper) \
        if rate else None
    A_in, b_in = dc.build(None, offset, u_prev, f_prev)
    duplicated = rng.random() < 0.3
    if parts is not None:
        parts.update(dc=dc, offset=offset, u_prev=u_prev, f_prev=f_prev, duplicated=duplicated)
    if duplicated:  # degenerate and redundant rows
        k = rng.choice(A_in.shape[0], size=min(6, A_in.shape[0]), replace=False)
        A_in = np.vstack([A_in, A_in[k], 2.0 * A_in[k[:2]], A_in[k[2:4]]])
        b_in = np.concatenate([b_in, b_in[k], 2.0 * b_in[k[:2]], b_in[k[2:4]] + 1.0])
    return F, G, x, w, qu, A_in, b_in


def criterion(F, G, x, w, qu, u):
    r = F @ x + G @ u - w
    return float(r @ r + qu**2 * (u @ u))


def reference_qp(F, G, x, w, qu, A_in, b_in):
    """Clarabel (interior point) on the condensed QP ½ uᵀ H u + gᵀ u, H = 2 (GᵀG + qu² I)."""
    M = G.shape[1]
    H = 2.0 * (G.T @ G + qu**2 * np.eye(M))
    q = -2.0 * G.T @ (w - F @ x)
    finite = np.isfinite(b_in)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-12
    settings.max_iter = 400
    solver = clarabel.DefaultSolver(sp.csc_matrix(np.triu(H)), q, sp.csc_matrix(A_in[finite]), b_in[finite],
                                    [clarabel.NonnegativeConeT(int(finite.sum()))], settings)
    sol = solver.solve()
    return np.array(sol.x), str(sol.status)


@pytest.mark.parametrize("engine", ["kernel", "daqp", "goldfarb-idnani"])
def test_solve_constrained_matches_clarabel_and_satisfies_kkt_on_500_gpc_problems(engine):
    """Cost within 1e-8 relative of Clarabel's, violation <= 1e-9, and KKT checked directly.

    Tolerances: the cost is compared one-sided (ours may be lower than the interior-point
    solution, never higher by more than 1e-8 relative). Stationarity is measured against the
    backward-error scale of a least-squares solve, ‖A‖ (‖A‖ ‖u‖ + ‖b‖) with A = [G; λu I]:
    a QR solution leaves a normal-equation residual of a small multiple of eps (2e-16) times
    that; the multipliers add the conditioning of the active normals (a least-squares solve
    with them, up to ~1e4 with the duplicated rows here), so 1e-8 (worst seen ~2e-10) holds a
    margin of ~50 on these problems. Complementarity
    |μᵢ (cᵢᵀu − dᵢ)| is relative to Σ|μᵢ dᵢ|.
    """
    if engine == "kernel":
        compile_kernel()  # seconds the first time on a machine, then numba's cache
    rng = np.random.default_rng(20261215)
    n_active, worst, engines = 0, 0.0, {"kernel": 0, "daqp": 0, "goldfarb-idnani": 0}
    for trial in range(500):
        F, G, x, w, qu, A_in, b_in = gpc_problem(rng)
        u, cost, info = solve_constrained(F, G, x, w, 1.0, qu, A_in, b_in, engine=engine)
        assert info.status == "optimal", trial
        engines[info.engine] += info.active.size > 0
        n_active += info.active.size > 0
        # Feasibility: 1e-9 N on rows of this robot's force range (|b| <= 100 N); on the larger
        # rows of the random problems (up to ~5e3) 1e-11 relative (the solver's selection
        # tolerance is 1e-12 relative, plus the equality residual of the active rows).
        viol = A_in @ u - b_in
        assert np.max(viol[np.abs(b_in) <= 100.0], initial=0.0) <= 1e-9, trial
        assert np.max(viol / np.maximum(1.0, np.abs(b_in))) <= 1e-11, trial
        # Cost: reported value is the criterion; not worse than the reference.
        J = criterion(F, G, x, w, qu, u)
        assert cost == pytest.approx(J, rel=1e-9, abs=1e-300), trial
        u_ref, status = reference_qp(F, G, x, w, qu, A_in, b_in)
        if status.startswith("Solved") or status.startswith("AlmostSolved"):
            J_ref = criterion(F, G, x, w, qu, u_ref)
            if np.max(A_in @ u_ref - b_in) <= 1e-7:
                assert J <= J_ref * (1 + 1e-8), (trial, J, J_ref)
        # KKT of J: ∇J + C_Aᵀ μ = 0, μ >= 0, μ_i (c_iᵀ u − d_i) = 0.
        grad_out = 2.0 * G.T @ (F @ x + G @ u - w)
        grad_in = 2.0 * qu**2 * u
        mu, rows = info.multipliers, info.active
        force = A_in[rows].T @ mu
        # Backward-stable scale of the normal equations: ‖A‖ (‖A‖ ‖u‖ + ‖b‖), A = [G; qu I].
        norm_a = np.sqrt(np.linalg.norm(G, 2) ** 2 + qu**2)
        scale = 2 * norm_a * (norm_a * np.linalg.norm(u) + np.linalg.norm(w - F @ x)) + np.linalg.norm(force)
        ratio = np.linalg.norm(grad_out + grad_in + force) / scale
        worst = max(worst, ratio)
        assert ratio <= 1e-8, trial
        assert np.all(mu >= -1e-12 * (np.abs(mu).max() if mu.size else 1.0)), trial
        slack = A_in[rows] @ u - b_in[rows]
        assert np.abs(mu * slack).sum() <= 1e-9 * (np.abs(mu * b_in[rows]).sum() + 1e-300) + 1e-300, trial
    assert n_active > 300, n_active  # the test exercises the active set, not only the unconstrained path
    if engine == "kernel":  # the compiled method answers (nearly) all; its check hands the rest on
        assert engines["kernel"] > 0.95 * n_active, engines
    elif engine == "daqp":  # DAQP answers most; the check hands the rest (~4 %) to Goldfarb–Idnani
        assert engines["daqp"] > 0.9 * n_active and engines["goldfarb-idnani"] < 0.1 * n_active, engines
        assert engines["kernel"] == 0
    else:
        assert engines["daqp"] == engines["kernel"] == 0
    print(f"[kkt] {engine}: worst stationarity {worst:.2e}, {n_active} of 500 with active rows, {engines}")


def test_two_sided_path_of_the_loop_matches_the_checked_solve():
    """The closed loop's path (:meth:`ActiveSetQP.solve_pairs` on the two-sided rows of
    :meth:`DriveConstraints.bounds`, the compiled method, DAQP and Goldfarb–Idnani, cold and warm) against
    :func:`solve_constrained` on the one-sided rows of the same problems (itself held to
    Clarabel and the KKT conditions above): the same cost to 1e-9 relative, every row within
    1e-9 N (1e-11 relative above 100 N), multipliers >= 0 of rows met with equality. The exact warm start, with its
    lower-bound rows flagged as such, takes DAQP no more iterations than the cold start.
    """
    compile_kernel()
    rng = np.random.default_rng(20261216)
    checked, its_cold, its_warm, fallbacks = 0, 0, 0, 0
    kernel_its = {"cold": 0, "warm": 0, "solves": 0}
    for _ in range(300):
        parts: dict = {}
        F, G, x, w, qu, A_in, b_in = gpc_problem(rng, parts)
        if parts["duplicated"]:
            continue
        dc = parts["dc"]
        u_ref, cost_ref, info_ref = solve_constrained(F, G, x, w, 1.0, qu, A_in, b_in)
        solver, F_a, G_a, x_a, w_a = problem_arrays(F, G, x, w, 1.0, qu)
        u_star, c2, _ = solver.solve(F_a, G_a, x_a, w_a)
        B, hi, lo = dc.bounds(None, parts["offset"], parts["u_prev"], parts["f_prev"])
        y0 = B @ u_star
        if not ((y0 > hi).any() or (y0 < lo).any()):
            continue
        R1 = solver.factor()
        for engine in ("kernel", "daqp", "goldfarb-idnani"):
            for warm in (np.zeros(0, np.intp), info_ref.active):
                qp = ActiveSetQP(engine=engine)
                U, z, info = qp.solve_pairs(R1, u_star, B, hi, lo, y0, dc.pairs, warm)
                assert info.status == "optimal"
                cost = c2 + float(z @ z)
                assert cost == pytest.approx(cost_ref, rel=1e-9)
                assert cost == pytest.approx(criterion(F, G, x, w, qu, U), rel=1e-9)
                viol = A_in @ U - b_in  # as in the test above: 1e-9 N up to 100 N, else 1e-11 relative
                assert np.max(viol[np.abs(b_in) <= 100.0], initial=0.0) <= 1e-9
                assert np.max(viol / np.maximum(1.0, np.abs(b_in))) <= 1e-11
                assert np.all(info.multipliers >= 0.0)
                rows = info.active
                assert np.all(np.abs(viol[rows]) <= 1e-9 * np.maximum(1.0, np.abs(b_in[rows])))
                if engine == "kernel" and info.engine == "kernel":
                    kernel_its["warm" if warm.size else "cold"] += info.iterations
                    kernel_its["solves"] += 1
                if engine == "daqp":
                    fallbacks += qp.fallbacks
                    if info.engine == "daqp":
                        its_warm += info.iterations if warm.size else 0
                        its_cold += 0 if warm.size else info.iterations
        checked += 1
    assert checked > 150, checked
    assert fallbacks <= 0.05 * 2 * checked, fallbacks
    assert its_warm <= its_cold, (its_warm, its_cold)
    # the compiled method answers (nearly) all; with the final rows entering first it takes fewer steps
    assert kernel_its["solves"] >= 0.95 * 2 * checked and kernel_its["warm"] < kernel_its["cold"], kernel_its
    print(f"[pairs] {checked} problems, DAQP iterations cold {its_cold} warm {its_warm}, fallbacks {fallbacks};"
          f" kernel {kernel_its}")


def test_no_active_constraint_returns_the_unconstrained_solution_exactly():
    rng = np.random.default_rng(1)
    for _ in range(20):
        F, G, x, w, qu, _, _ = gpc_problem(rng)
        u0, c0 = solve_square_root(F, G, x, w, 1.0, qu)
        A_in = np.vstack([np.eye(G.shape[1]), -np.eye(G.shape[1])])
        b_in = np.full(2 * G.shape[1], np.abs(u0).max() + 1.0)
        u, cost, info = solve_constrained(F, G, x, w, 1.0, qu, A_in, b_in)
        assert np.array_equal(u, u0) and cost == c0
        assert info.iterations == 0 and info.active.size == 0


def test_warm_start_gives_the_cold_solution():
    rng = np.random.default_rng(2)
    checked = 0
    for _ in range(60):
        F, G, x, w, qu, A_in, b_in = gpc_problem(rng)
        u, cost, info = solve_constrained(F, G, x, w, 1.0, qu, A_in, b_in)
        if info.active.size == 0:
            continue
        # The exact set, a superset with wrong rows, and a random guess.
        for warm in (info.active, np.r_[info.active, rng.integers(0, len(b_in), 5)], rng.integers(0, len(b_in), 8)):
            u_w, cost_w, info_w = solve_constrained(F, G, x, w, 1.0, qu, A_in, b_in, warm=warm)
            assert cost_w == pytest.approx(cost, rel=1e-9)
            # The same point, measured where the criterion determines it (A = [G; λu I]): along
            # its weakly penalised directions u itself moves with cond(A)·eps.
            A = np.vstack([G, qu * np.eye(G.shape[1])])
            assert np.linalg.norm(A @ (u_w - u)) <= 1e-6 * np.linalg.norm(A @ u)
        u_w, _, info_w = solve_constrained(F, G, x, w, 1.0, qu, A_in, b_in, warm=info.active)
        assert info_w.iterations <= info.active.size  # the exact guess needs no more than the set size
        checked += 1
    assert checked > 20


def test_soft_constraints_equal_hard_when_feasible_and_degrade_when_not():
    F, G = np.zeros((2, 1)), np.eye(2)
    A = np.array([[0.0, 1.0], [0.0, -1.0]])
    # Feasible: same as hard (exact penalty).
    hard = solve_constrained(F, G, [0.0], [1.0, 2.0], 1.0, 0.1, A, [0.5, 0.0])
    soft = solve_constrained(F, G, [0.0], [1.0, 2.0], 1.0, 0.1, A, [0.5, 0.0], soft_weight=1e3)
    np.testing.assert_allclose(soft[0], hard[0], atol=1e-12)
    assert soft[2].slack == 0.0
    # Infeasible (u2 <= 0.5 and u2 >= 1.5): hard reports it and names a row; soft splits the violation.
    u, _, info = solve_constrained(F, G, [0.0], [1.0, 2.0], 1.0, 0.1, A, [0.5, -1.5])
    assert info.status == "infeasible" and info.violated in (0, 1)
    u, cost, info = solve_constrained(F, G, [0.0], [1.0, 2.0], 1.0, 0.1, A, [0.5, -1.5], soft_weight=1e3)
    assert info.status == "optimal" and info.slack == pytest.approx(0.5, abs=1e-9)
    assert u[1] == pytest.approx(1.0, abs=1e-9)


def test_solve_constrained_checks_its_arguments():
    F, G = np.zeros((2, 1)), np.eye(2)
    with pytest.raises(DimensionError, match="A_ineq"):
        solve_constrained(F, G, [0.0], [1.0, 2.0], 1.0, 1.0, np.ones((1, 3)), [1.0])
    with pytest.raises(ValueError, match="NaN or -inf"):
        solve_constrained(F, G, [0.0], [1.0, 2.0], 1.0, 1.0, np.ones((1, 2)), [-np.inf])
    with pytest.raises(ValueError, match="singular"):
        solve_constrained(np.zeros((1, 1)), np.ones((1, 2)), [0.0], [1.0], 1.0, 0.0, np.ones((1, 2)), [1.0])
    with pytest.raises(ValueError, match="max_iter"):
        ActiveSetQP(max_iter=0)


# --------------------------------------------------------------------------- constraint rows


@pytest.mark.parametrize("incremental", [False, True])
def test_drive_constraint_rows_are_the_forces_of_the_sequence(incremental):
    """C U − d against forces integrated explicitly: F_j = P u_j + f0, u_j the inputs of move j."""
    rng = np.random.default_rng(5)
    Nu, nu = 5, 3
    P = rng.standard_normal((4, nu))
    lo, hi, rate = -rng.uniform(5, 9, 4), rng.uniform(5, 9, 4), 300.0
    dc = DriveConstraints(n_act=4, nu=nu, control_horizon=Nu, incremental=incremental, dt=DT, lower=lo,
                          upper=hi, rate=rate)
    f0, u_prev, f_prev = rng.standard_normal(4), rng.standard_normal(nu), rng.standard_normal(4)
    C, d = dc.build(P, f0, u_prev, f_prev)
    U = rng.standard_normal(Nu * nu) * (50 if incremental else 1)
    moves = U.reshape(Nu, nu)
    u = u_prev + DT * np.cumsum(moves, axis=0) if incremental else moves
    forces = u @ P.T + f0
    steps = np.diff(forces, axis=0, prepend=f_prev[None])
    want = np.stack([forces - hi, lo - forces, steps - rate * DT, -steps - rate * DT], axis=1).reshape(-1)
    np.testing.assert_allclose(C @ U - d, want + 1e-9, atol=1e-12)  # MARGIN = 1e-9 N
    assert dc.describe(5) == f"drive 2 lower force limit {lo[1]:g} N at move 0"


def test_drive_constraints_refuse_bad_bounds():
    with pytest.raises(ValueError, match="lower < upper"):
        DriveConstraints(n_act=2, nu=2, control_horizon=3, incremental=False, dt=DT, lower=[0, 1], upper=[1, 1])
    with pytest.raises(ValueError, match="rate"):
        DriveConstraints(n_act=2, nu=2, control_horizon=3, incremental=False, dt=DT, lower=[0, 0], upper=[1, 1],
                         rate=-1.0)
    with pytest.raises(ValueError, match="horizon"):
        DriveConstraints(n_act=2, nu=2, control_horizon=3, incremental=False, dt=DT, lower=[0, 0], upper=[1, 1],
                         horizon=4)
