"""numba kernels of the model stages of a GPC solve (:mod:`~gpcbench.control.sample_model`).

The Sliding Star's linearization (:func:`linearization`), the series of the discretization
(:func:`~gpcbench.control.discretize.series_sum`, :func:`~gpcbench.control.discretize.discrete_increment`)
and the Markov table of the prediction (:func:`~gpcbench.control.predict.markov_table`).

Imported only through :func:`gpcbench.control.sample_model.kernel` (importing numba takes about
0.3 s); compiled into numba's on-disk cache by :func:`~gpcbench.control.sample_model.compile_kernel`
(``make install``), never inside a run.

One implementation: the robot's scalar physics kernels (:func:`~gpcbench.robot.kinematics.pose_factor`,
:func:`~gpcbench.robot.dynamics.solve_motion`, :func:`~gpcbench.robot.dynamics.input_columns`, ...)
the divided differences of the linearization
(:func:`~gpcbench.control.linearize.divided_differences`) and the discretization and prediction
functions above are compiled here from their own source:
:func:`_compiled` re-binds each function's globals to the compiled callees and hands the same
code object to numba. The plant and the numpy path run the very same functions uncompiled.
"""

from __future__ import annotations

import types
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np
from numba import njit

from gpcbench.control.discretize import discrete_increment as _plain_increment
from gpcbench.control.discretize import series_sum as _plain_series
from gpcbench.control.linearize import divided_differences as _plain_differences
from gpcbench.control.predict import markov_table as _plain_markov
from gpcbench.robot import dynamics, kinematics

__all__ = ["discrete_increment", "linearization", "markov_table", "series_sum"]

_F = TypeVar("_F", bound=Callable[..., Any])

#: numba options of every kernel here: the on-disk cache, and Python's error model (a division by
#: zero raises ZeroDivisionError, as in the uncompiled functions).
_OPTIONS: dict[str, Any] = {"cache": True, "nogil": True, "error_model": "python", "boundscheck": False}


def _jit(f: _F) -> _F:
    """Numba nopython compile with :data:`_OPTIONS` (numba's dispatcher, typed as `f`)."""
    return cast(_F, njit(**_OPTIONS)(f))


def _compiled(f: _F, **callees: Any) -> _F:
    """Numba nopython compile of the plain function `f`, its named globals replaced by compiled `callees`."""
    scope = dict(f.__globals__)
    scope.update(callees)
    code = types.FunctionType(f.__code__, scope, f.__name__, f.__defaults__, f.__closure__)
    code.__qualname__, code.__module__, code.__doc__ = f.__qualname__, f.__module__, f.__doc__
    return _jit(cast(_F, code))


_solve_arrow = _compiled(kinematics.solve_arrow)
_pose_factor = _compiled(kinematics.pose_factor)
_solve_motion = _compiled(
    dynamics.solve_motion,
    jdot_ydot=_compiled(kinematics.jdot_ydot),
    jacobian_transpose_times=_compiled(kinematics.jacobian_transpose_times),
    solve_arrow=_solve_arrow,
)
_input_columns = _compiled(dynamics.input_columns, solve_arrow=_solve_arrow)
_divided_differences = _compiled(_plain_differences)

#: The discretization and prediction stages, compiled from their one source.
series_sum = _compiled(_plain_series)
discrete_increment = _compiled(_plain_increment)
markov_table = _compiled(_plain_markov)


@_jit
def linearization(geom: Any, xa: Any, kappa: float, a2: Any, g: Any) -> bool:
    """Fill the difference linearization (eqs. 4-12) and g(y) of the robot at the state `xa`.

    Parameters
    ----------
    geom : (5,) ndarray
        a, b [m], m_p [kg], I_p + 4 I_s [kg m²], m_d [kg] (the mass-matrix weights).
    xa : (>= 6,) ndarray
        State [y, ẏ, ...] [m, m, rad, m/s, m/s, rad/s, ...].
    kappa : float
        κ of the zero rule.
    a2 : (3, 3) ndarray
        Filled with the velocity coefficients [1/s] (a1 = 0: f(y, 0) = 0, eq. 12).
    g : (3, 4) ndarray
        Filled with g(y) = M⁻¹ Jᵀ.

    Returns
    -------
    bool
        False (nothing written) when a velocity component is below κ: the zero rule's extra
        points are left to :func:`~gpcbench.control.linearize.difference_coefficients`.

    Notes
    -----
    What :meth:`~gpcbench.robot.SlidingStar.drift_batch` evaluates along the staircase path
    ``P_{-1} = v, P_0, P_1, P_2 = 0`` (the rows of ``staircase * v``, the last one at rest and
    zero), then :func:`~gpcbench.control.linearize.divided_differences`, and
    :meth:`~gpcbench.robot.SlidingStar.input_matrix`: the same kernels, so the same numbers.
    """
    xd, zd, psid = xa[3], xa[4], xa[5]
    if abs(xd) < kappa or abs(zd) < kappa or abs(psid) < kappa:
        return False
    md = geom[4]
    pose = _pose_factor(geom[0], geom[1], geom[2], geom[3], md, xa[0], xa[1], xa[2])
    vals = np.zeros((4, 3))
    path = np.empty((3, 3))
    path[0, 0], path[0, 1], path[0, 2] = xd, zd, psid
    path[1, 0], path[1, 1], path[1, 2] = 0.0 * xd, zd, psid
    path[2, 0], path[2, 1], path[2, 2] = 0.0 * xd, 0.0 * zd, psid
    for i in range(3):
        r0, r1, r2 = _solve_motion(pose, md, (0.0, 0.0, 0.0), path[i, 0], path[i, 1], path[i, 2],
                                   0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        vals[i, 0], vals[i, 1], vals[i, 2] = r0, r1, r2
    a2[:, :] = _divided_differences(vals, path[0])
    c1, c2, c3, c4 = _input_columns(pose)
    g[0, 0], g[0, 1], g[0, 2], g[0, 3] = c1[0], c2[0], c3[0], c4[0]
    g[1, 0], g[1, 1], g[1, 2], g[1, 3] = c1[1], c2[1], c3[1], c4[1]
    g[2, 0], g[2, 1], g[2, 2], g[2, 3] = c1[2], c2[2], c3[2], c4[2]
    return True
