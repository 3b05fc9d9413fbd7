"""The physically reachable peak position error of an experiment under a drive-force limit.

An offline optimal-control problem over the whole run, independent of any GPC: the drive-force
commands of every sample (zero-order hold, as the loop applies them) are chosen to minimize the
largest position error ``max_k ‖(x, z)_k − (x, z)_ref,k‖`` over the recorded samples subject to
``|F_i| <= limit``, on the experiment's *plant* itself (its masses, true gravity, friction; the
integrator of the loop). The plant is nonlinear, so the problem is solved by sequential convex
programming: the one-sample map of the plant is linearized by finite differences around the
current force sequence, the min-max problem on the linearization (a second-order-cone program:
``‖e_k‖ <= t``) is solved with Clarabel inside a trust region, and the step is kept only if the
plant, simulated open loop with the new forces, has a smaller peak error. The returned figure is
that of the simulated forces, so it is reachable (a force sequence within the limit achieves it);
the SCP iteration stops when the linearized problem cannot improve it by more than 0.1 %.

The loop's settle phase (``simulation.settle_time``: the reference holds the start pose and the
samples are not recorded) is part of the horizon: a controller with preview may already move in
it, so the bound may too (``pre_start=True``); with ``pre_start=False`` (the figures the tests
record) the forces of the settle phase are fixed at the inverse-dynamics ones. The rotation is
not part of the position metric; without ``rotation_limit`` the optimum turns the platform (by
0.76 rad on the circle) to redistribute the forces, so the recorded figures hold it to 1 mrad
(an exact penalty on the excess; the constrained GPC runs turn it by at most 0.6 mrad). SCP is a
local method: the figure is reachable (achieved), the true optimum may be lower still.

Command line: ``PYTHONPATH=tests python -m support.reachable`` prints the bounds the tests use.
"""

from __future__ import annotations

import math

import clarabel
import numpy as np
import scipy.sparse as sp

from gpcbench.build import build_experiment
from gpcbench.config import ExperimentConfig


def _simulate(plant, y0, forces):
    """States (n+1, 6) of the plant from rest at y0 under the held forces (n, 4)."""
    plant.reset(y0)
    states = [np.r_[plant.y, plant.ydot]]
    for f in forces:
        plant.step(f)
        states.append(np.r_[plant.y, plant.ydot])
    return np.asarray(states)


def _linearize(plant, states, forces, eps=1e-6):
    """A_k (6, 6), B_k (6, 4) of the one-sample map at (states[k], forces[k])."""
    A, B = [], []
    for x, f in zip(states[:-1], forces, strict=True):
        def step(xx, ff):
            plant.reset(xx[:3], xx[3:])
            plant.step(ff)
            return np.r_[plant.y, plant.ydot]
        base = step(x, f)
        A.append(np.column_stack([(step(x + eps * e, f) - base) / eps for e in np.eye(6)]))
        B.append(np.column_stack([(step(x, f + eps * e) - base) / eps for e in np.eye(4)]))
    return A, B


def _errors(states, ref, first):
    """Peak position error [m] and peak rotation error [rad] over the recorded samples."""
    err = states[first:first + ref.shape[0], :3] - ref
    return float(np.max(np.hypot(err[:, 0], err[:, 1]))), float(np.max(np.abs(err[:, 2])))


#: Penalty [m/rad] on a rotation error beyond its limit (exact: larger than any trade-off here).
ROTATION_PENALTY = 100.0


def _peak(states, ref, first, rotation_limit):
    """The merit: the peak position error plus the penalized excess of the rotation error."""
    pos, rot = _errors(states, ref, first)
    return pos + ROTATION_PENALTY * max(rot - rotation_limit, 0.0)


def _socp_step(states, forces, A, B, ref, first, limit, radius, free, rotation_limit):
    """Solve the linearized min-max problem; returns the new forces."""
    n = forces.shape[0]
    nx, nf = 6 * (n + 1), 4 * n
    # Variables: dx (n+1, 6), dF (n, 4), σ (rotation excess), t.
    nv = nx + nf + 2
    ix = lambda k: 6 * k  # noqa: E731
    jf = lambda k: nx + 4 * k  # noqa: E731
    rows, cols, vals, b = [], [], [], []
    r = 0
    # Equalities (zero cone): dx_0 = 0; dx_{k+1} − A_k dx_k − B_k dF_k = 0.
    for i in range(6):
        rows.append(r), cols.append(ix(0) + i), vals.append(1.0), b.append(0.0)
        r += 1
    for k in range(n):
        for i in range(6):
            rows.append(r), cols.append(ix(k + 1) + i), vals.append(1.0)
            for j in range(6):
                rows.append(r), cols.append(ix(k) + j), vals.append(-A[k][i, j])
            for j in range(4):
                rows.append(r), cols.append(jf(k) + j), vals.append(-B[k][i, j])
            b.append(0.0)
            r += 1
    n_eq = r
    # Inequalities (nonnegative cone, s = b − A v >= 0): force limit, trust region, fixed forces.
    for k in range(n):
        for j in range(4):
            cap = radius if free[k] else 0.0
            for sign in (1.0, -1.0):
                rows.append(r), cols.append(jf(k) + j), vals.append(sign)
                b.append(limit - sign * forces[k, j])
                r += 1
                rows.append(r), cols.append(jf(k) + j), vals.append(sign)
                b.append(cap)
                r += 1
    n_ineq = r - n_eq
    # Second-order cones: (t, e_k) with e_k = p̄_k + dp_k − r_k.
    cones = []
    for k in range(ref.shape[0]):
        s = first + k
        rows.append(r), cols.append(nv - 1), vals.append(-1.0), b.append(0.0)
        r += 1
        for i in range(2):
            rows.append(r), cols.append(ix(s) + i), vals.append(-1.0)
            b.append(states[s, i] - ref[k, i])
            r += 1
        cones.append(clarabel.SecondOrderConeT(3))
    # |ψ̄_k + dψ_k − ψ_ref,k| <= rotation_limit + σ, σ >= 0.
    lim = rotation_limit if math.isfinite(rotation_limit) else 1e3
    for k in range(ref.shape[0]):
        s = first + k
        for sign in (1.0, -1.0):
            rows.append(r), cols.append(ix(s) + 2), vals.append(sign)
            rows.append(r), cols.append(nv - 2), vals.append(-1.0)
            b.append(lim - sign * (states[s, 2] - ref[k, 2]))
            r += 1
    rows.append(r), cols.append(nv - 2), vals.append(-1.0), b.append(0.0)
    r += 1
    cones.append(clarabel.NonnegativeConeT(2 * ref.shape[0] + 1))
    Amat = sp.csc_matrix((vals, (rows, cols)), shape=(r, nv))
    q = np.zeros(nv)
    q[-1], q[-2] = 1.0, ROTATION_PENALTY
    P = sp.csc_matrix(sp.diags(np.r_[np.zeros(nx), np.full(nf, 1e-9), 0.0, 0.0]))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    solver = clarabel.DefaultSolver(P, q, Amat, np.asarray(b),
                                    [clarabel.ZeroConeT(n_eq), clarabel.NonnegativeConeT(n_ineq), *cones],
                                    settings)
    sol = solver.solve()
    v = np.asarray(sol.x)
    return np.clip(forces + v[nx:nx + nf].reshape(n, 4), -limit, limit), float(v[-1] + ROTATION_PENALTY * v[-2])


def reachable_peak_error(cfg: ExperimentConfig, limit: float, *, pre_start: bool = True,
                         rotation_limit: float = math.inf, iterations: int = 40) -> tuple[float, float, np.ndarray]:
    """Smallest peak position error [m] reachable on `cfg`'s plant with ``|F_i| <= limit``.

    `rotation_limit` [rad] bounds the rotation error of every recorded sample too (without it
    the platform may turn freely, which changes the force distribution). Returns the peak
    position and rotation errors of the best force sequence found and that sequence (n, 4)
    [N], settle phase first.
    """
    exp = build_experiment(cfg)
    plant, dt = exp.plant, exp.dt
    settle, n_rec = exp.settle_steps, exp.n_steps
    times = np.arange(-settle, n_rec) * dt
    ref = np.asarray([exp.reference.evaluate(max(t, 0.0))[0] for t in times[settle:]]).reshape(n_rec, 3)
    y0 = ref[0]
    # Start: the nominal inverse dynamics of the reference on the plant's robot (minimum-norm
    # forces, friction included), clipped to the limit.
    rob = plant.robot
    forces = []
    for t in times:  # M a + c + G = Jᵀ (F + F_fric(J v))
        p, v, a = (np.asarray(x, dtype=float).reshape(3) for x in exp.reference.evaluate(max(t, 0.0)))
        J = rob.jacobian(p)
        wrench = rob.mass_matrix(p) @ a + rob.coriolis(p, v) + rob.gravity(p)
        forces.append(np.linalg.pinv(J.T) @ wrench - plant.friction_force(J @ v))
    forces = np.clip(np.asarray(forces), -limit, limit)
    free = np.ones(forces.shape[0], dtype=bool)
    if not pre_start:
        free[:settle] = False
    states = _simulate(plant, y0, forces)
    best = _peak(states, ref, settle, rotation_limit)
    radius = 2.0
    for _ in range(iterations):
        A, B = _linearize(plant, states, forces)
        trial, predicted = _socp_step(states, forces, A, B, ref, settle, limit, radius, free, rotation_limit)
        new_states = _simulate(plant, y0, trial)
        peak = _peak(new_states, ref, settle, rotation_limit)
        if peak < best:
            gain = (best - peak) / best
            forces, states, best = trial, new_states, peak
            radius = min(2.0 * radius, 8.0)
            if gain < 1e-3 and best - predicted < 1e-3 * best:
                break
        else:
            radius *= 0.5
            if radius < 1e-3:
                break
    return (*_errors(states, ref, settle), forces)


if __name__ == "__main__":  # pragma: no cover - prints the figures the tests record
    import gpcbench

    for name, variant, over, limit in [
        ("fast S 1.0 s at 32 N", "absolute", {"trajectory.duration": 1.0}, 32.0),
        ("fast S 1.0 s at 34 N", "absolute", {"trajectory.duration": 1.0}, 34.0),
        ("S 1.2 s at 33 N", "absolute", {"trajectory.duration": 1.2}, 33.0),
        ("S 1.0 s, 0.5 kg payload, 36 N", "absolute", {"trajectory.duration": 1.0, "plant.payload_mass": 0.5}, 36.0),
        ("circle r = 40 mm in 1.2 s at 32 N", "absolute",
         {"trajectory": {"type": "circle", "radius": 0.04, "duration": 1.2, "hold": 1.0}}, 32.0),
    ]:
        cfg = gpcbench.replace(gpcbench.load_config(f"configs/paper/{variant}.yaml"), **over,
                               **{"simulation.safety.max_drive_force": limit})
        pos, rot, _ = reachable_peak_error(cfg, limit, pre_start=False, rotation_limit=1e-3, iterations=30)
        print(f"{name}: {1e3 * pos:.2f} mm (rotation error <= {1e3 * rot:.2f} mrad)")
