"""The engine order of the constrained solve (compiled method → DAQP → numpy Goldfarb–Idnani).

Each engine hands a solve on only for a reason it counts; the compiled method's own KKT check
is exercised with tolerances nothing can meet, so a check that passed everything would fail here.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_constrained import gpc_problem

from gpcbench.control import qp as qp_module
from gpcbench.control import qp_compiled
from gpcbench.control.qp import ActiveSetQP, solve_factored
from gpcbench.control.solve import problem_arrays


@pytest.fixture(scope="module", autouse=True)
def _compiled() -> None:
    qp_compiled.compile_kernel()  # seconds once per installation, then numba's cache


def _problems(n: int, seed: int = 7):
    """Random GPC problems (test_constrained's) with at least one active row, as solver inputs."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        F, G, x, w, qu, A, b = gpc_problem(rng)
        solver, *arrays = problem_arrays(F, G, x, w, 1.0, qu)
        u, cost, _ = solver.solve(*arrays)
        if (A @ u > b).any():
            out.append((solver, u, cost, A, b))
    return out


def _same_point(problem, U: np.ndarray, U_ref: np.ndarray) -> bool:
    """U = U_ref where the criterion determines it (‖R1 (U − U_ref)‖ relative; U itself is unique
    but moves with cond(R1)·eps along weakly penalised directions). The multipliers and the
    active set need not be unique (the problems include duplicated rows), so they are not compared."""
    R1 = problem[0].factor()
    return bool(np.linalg.norm(np.triu(R1) @ (U - U_ref)) <= 1e-7 * max(1.0, np.linalg.norm(np.triu(R1) @ U_ref)))


def _answer(qp: ActiveSetQP, problem) -> tuple[np.ndarray, float, object]:
    solver, u, cost, A, b = problem
    return solve_factored(qp, solver, u, cost, A, b)


def test_the_compiled_method_answers_first_and_matches_the_numpy_method():
    qp, ref = ActiveSetQP(), ActiveSetQP(engine="goldfarb-idnani")
    taken = 0
    for problem in _problems(40):
        U, cost, info = _answer(qp, problem)
        U_ref, cost_ref, info_ref = _answer(ref, problem)
        assert info.status == info_ref.status == "optimal"
        assert cost == pytest.approx(cost_ref, rel=1e-9)
        assert _same_point(problem, U, U_ref)
        taken += info.engine == "kernel"
        assert info.engine != "kernel" or info.iterations >= info.active.size  # cold: one add per row at least
    assert taken >= 36, (taken, qp.reasons)
    assert qp.fallbacks == 40 - taken and sum(qp.reasons.values()) >= qp.fallbacks


def test_without_the_compiled_kernel_daqp_answers_and_the_reason_is_counted(monkeypatch):
    monkeypatch.setattr(qp_module, "kernel", lambda: None)
    qp = ActiveSetQP()
    problems = _problems(10)
    engines = [_answer(qp, p)[2].engine for p in problems]
    assert set(engines) <= {"daqp", "goldfarb-idnani"} and "daqp" in engines
    assert qp.reasons["kernel: not compiled"] == 10 and qp.fallbacks == 10


def test_an_uncertified_kernel_answer_goes_to_daqp_then_to_the_numpy_method(monkeypatch):
    problems = _problems(6)
    refs = [_answer(ActiveSetQP(engine="goldfarb-idnani"), p) for p in problems]
    # Stationarity to 0 and feasibility to a negative tolerance: no answer can pass.
    for tols, reason in (((qp_module.FEAS_TOL, 1e-11, 1e-10, 0.0), "kernel: kkt: stationarity"),
                         ((qp_module.FEAS_TOL, -1.0, 1e-10, 1e-10), "kernel: kkt: primal feasibility")):
        real = qp_compiled.CompiledQP.solve

        def strict(self, *args, tols=tols, real=real):
            return real(self, *args[:8], tols, args[9])

        monkeypatch.setattr(qp_compiled.CompiledQP, "solve", strict)
        qp = ActiveSetQP()
        for p, (U_ref, cost_ref, _) in zip(problems, refs, strict=True):
            U, cost, info = _answer(qp, p)
            assert info.engine in ("daqp", "goldfarb-idnani") and cost == pytest.approx(cost_ref, rel=1e-9)
            assert _same_point(p, U, U_ref)
        assert qp.reasons[reason] == len(problems) and qp.fallbacks == len(problems), qp.reasons
        # DAQP refused as well: the numpy method answers; both reasons are counted, the solve once.
        monkeypatch.setattr(qp._daqp, "solve", lambda *a, **k: None)
        U, cost, info = _answer(qp, problems[0])
        assert info.engine == "goldfarb-idnani" and cost == pytest.approx(refs[0][1], rel=1e-9)
        assert qp.reasons["daqp: not certified"] == 1 and qp.fallbacks == len(problems) + 1
        monkeypatch.undo()


def test_infeasible_rows_are_handed_on_and_reported_by_the_last_engine():
    """u2 <= 0.5 and u2 >= 1.5: the kernel reports no common point, the chain ends infeasible."""
    R1 = np.asfortranarray(np.eye(2))
    u_star = np.array([1.0, 2.0])
    C = np.array([[0.0, 1.0], [0.0, -1.0]])
    qp = ActiveSetQP()
    U, z, info = qp.solve(R1, u_star, C, np.array([0.5, -1.5]))
    assert info.status == "infeasible" and info.engine == "goldfarb-idnani" and info.violated in (0, 1)
    assert qp.reasons["kernel: infeasible"] == 1


def test_the_kernel_takes_the_warm_start_with_sides_and_survives_bad_guesses():
    """An exact warm start costs no iteration; wrong rows, duplicates and out-of-range indices
    in the guess change the iterations, never the answer."""
    rng = np.random.default_rng(3)
    for problem in _problems(15, seed=11):
        solver, u, cost, A, b = problem
        qp = ActiveSetQP()
        U, c0, info = _answer(qp, problem)
        if info.engine != "kernel":
            continue
        U_w, c_w, info_w = solve_factored(qp, solver, u, cost, A, b, warm=info.active)
        assert info_w.engine == "kernel" and info_w.iterations == 0 and c_w == pytest.approx(c0, rel=1e-12)
        bad = np.r_[info.active, info.active, rng.integers(0, len(b), 6), -3, len(b) + 5]
        U_b, c_b, info_b = solve_factored(qp, solver, u, cost, A, b, warm=bad)
        assert c_b == pytest.approx(c0, rel=1e-9) and _same_point(problem, U_b, U)
        assert info_b.status == "optimal"
