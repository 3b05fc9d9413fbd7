"""Continuous state-space form of the linearized robot model (paper eqs. 13-14, 18-22).

:class:`StateSpace` holds the one layout of the state vector and of the matrices: the
augmented ``[[Ac, Bc], [0, 0]]`` that both discretization methods take, with the identity
blocks written once and the a1, a2, d and g blocks refilled by :meth:`StateSpace.compose`
(what :class:`~gpcbench.control.gpc.GPCController` does every sample).
:func:`continuous_model` is its checked, one-call form.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gpcbench._validate import check_array, format_shape
from gpcbench.errors import DimensionError

__all__ = ["StateSpace", "continuous_model"]

Array = NDArray[np.float64]


class StateSpace:
    """Buffers of the continuous model ẋ = Ac x + Bc u, y = C x, for fixed sizes.

    Parameters
    ----------
    ny : int
        Number of outputs (positions) = degrees of freedom.
    nu : int
        Number of inputs.
    incremental : bool
        False: state [y, ẏ], input u (eq. 14). True: state [y, ẏ, ÿ], input ũ = u̇
        (eqs. 18-22).
    affine : bool
        Absolute model only: append a constant state (value 1) whose column carries the
        affine remainder d into the ÿ rows (nx = 2 ny + 1).

    Attributes
    ----------
    nx : int
        Number of states.
    aug : (nx+nu, nx+nu) ndarray
        ``[[Ac, Bc], [0, 0]]``; :attr:`Ac` and :attr:`Bc` are views of it.
    C : (ny, nx) ndarray
        ``[I, 0]`` or ``[I, 0, 0]``: the outputs are the positions.
    x : (nx,) ndarray
        State buffer filled by :meth:`set_state` (the affine state stays 1).
    """

    def __init__(self, ny: int, nu: int, incremental: bool, affine: bool = False) -> None:
        self.ny, self.nu = ny, nu
        self.incremental = incremental
        self.affine = affine and not incremental
        nx = 3 * ny if incremental else 2 * ny + int(self.affine)
        self.nx = nx
        self.aug = np.zeros((nx + nu, nx + nu))
        self.Ac = self.aug[:nx, :nx]
        self.Bc = self.aug[:nx, nx:]
        eye = np.eye(ny)
        self.Ac[:ny, ny : 2 * ny] = eye
        if incremental:
            self.Ac[ny : 2 * ny, 2 * ny :] = eye
            self._acc, self._a1, self._a2 = slice(2 * ny, 3 * ny), slice(ny, 2 * ny), slice(2 * ny, 3 * ny)
        else:
            self._acc, self._a1, self._a2 = slice(ny, 2 * ny), slice(0, ny), slice(ny, 2 * ny)
        self.C = np.zeros((ny, nx))
        self.C[:, :ny] = eye
        self.x = np.zeros(nx)
        if self.affine:
            self.x[-1] = 1.0
        # The blocks compose() and set_state() refill, as views made once (the slicing costs
        # as much as the copy at these sizes).
        acc = self._acc
        self._a1_block, self._a2_block = self.Ac[acc, self._a1], self.Ac[acc, self._a2]
        self._d_block, self._g_block = self.Ac[acc, -1], self.Bc[acc]
        self._x_head = self.x[: 3 * ny if incremental else 2 * ny]

    def compose(self, a1: Array, a2: Array, g: Array, d: Array | None = None) -> None:
        """Write the coefficient blocks of ÿ = a1 y + a2 ẏ (+ d) + g u (no checks).

        Parameters
        ----------
        a1, a2 : (ny, ny) ndarray
            Position and velocity coefficients [1/s², 1/s].
        g : (ny, nu) ndarray
            Input matrix.
        d : (ny,) ndarray, optional
            Affine remainder; used by an ``affine`` absolute model only (the incremental
            model differentiates it away, eq. 20).
        """
        self._a1_block[...] = a1
        self._a2_block[...] = a2
        if self.affine:
            self._d_block[...] = d
        self._g_block[...] = g

    def set_state(self, x_hat: Array) -> Array:
        """Fill :attr:`x` from an estimate [y, ẏ, ÿ] (no checks) and return it.

        Parameters
        ----------
        x_hat : (3·ny,) or (2·ny,) ndarray
            [y, ẏ, ÿ]; the absolute model takes [y, ẏ] and ignores ÿ.

        Returns
        -------
        (nx,) ndarray
            :attr:`x` itself, overwritten by the next call.
        """
        head = self._x_head
        head[...] = x_hat[: head.shape[0]]
        return self.x


def continuous_model(
    a1: ArrayLike,
    a2: ArrayLike,
    g: ArrayLike,
    incremental: bool = False,
    d: ArrayLike | None = None,
) -> tuple[Array, Array, Array]:
    """Continuous state-space model of ÿ = a1 y + a2 ẏ (+ d) + g u.

    Parameters
    ----------
    a1 : (ny, ny) array_like
        Position coefficients [1/s²] (zero for the exact linearization).
    a2 : (ny, ny) array_like
        Velocity coefficients [1/s].
    g : (ny, nu) array_like
        Input matrix g(y) [1/kg or 1/(kg·m²)].
    incremental : bool, optional
        False (default): absolute model, state X = [y, ẏ], input u (eq. 14).
        True: incremental model, state X̃ = [y, ẏ, ÿ], input ũ = u̇ (eqs. 18-22).
    d : (ny,) array_like, optional
        Affine remainder of :func:`~gpcbench.control.linearize.tangent_linearization`
        [m/s²]. Absolute model: one constant state (value 1, derivative 0) is
        appended whose column carries d into the ÿ rows, so nx = 2 ny + 1.
        Incremental model: d is constant, so it drops out of the derivative
        (eq. 20) and is ignored (nx stays 3 ny); its effect is already in the
        estimated ÿ.

    Returns
    -------
    Ac : (nx, nx) ndarray
        ``[[0, I], [a1, a2]]`` (absolute), ``[[0, I, 0], [0, 0, I], [0, a1, a2]]``
        (incremental), with the extra ``d`` column/zero row when given.
    Bc : (nx, nu) ndarray
        ``[0; g]`` or ``[0; 0; g]``.
    C : (ny, nx) ndarray
        ``[I, 0]`` or ``[I, 0, 0]``: the outputs are the positions.

    Raises
    ------
    DimensionError
        (a ``ValueError``) for inconsistent shapes: ``"g: expected (2, n), got (3, 1)"``.
    ValueError
        For non-finite entries.

    Notes
    -----
    Paper eqs. (13)-(14) and (18)-(22). In the incremental model the
    coefficients are frozen when differentiating: y⃛ = a1 ẏ + a2 ÿ + g ũ (eq. 20).
    When the state X̃ comes from an observer on measured positions (not from the
    model), a constant unmodelled force ends up in the estimated ÿ, and the
    integrated input removes the steady-state offset.

    Examples
    --------
    >>> Ac, Bc, C = continuous_model([[0.0]], [[-2.0]], [[0.5]])
    >>> Ac.tolist(), Bc.tolist(), C.tolist()
    ([[0.0, 1.0], [0.0, -2.0]], [[0.0], [0.5]], [[1.0, 0.0]])
    """
    a1_arr = check_array("a1", a1, (None, None))
    ny = a1_arr.shape[0]
    if a1_arr.shape != (ny, ny) or ny < 1:
        raise DimensionError(f"a1: expected a square (ny, ny) array, got {format_shape(a1_arr.shape)}")
    a2_arr = check_array("a2", a2, (ny, ny))
    g_arr = check_array("g", g, (ny, None))
    d_arr = None if d is None else check_array("d", d, (ny,))
    model = StateSpace(ny, g_arr.shape[1], bool(incremental), affine=d_arr is not None)
    model.compose(a1_arr, a2_arr, g_arr, d_arr)
    return model.Ac.copy(), model.Bc.copy(), model.C
