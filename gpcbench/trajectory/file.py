"""Sampled trajectories: :class:`FileTrajectory` (interpolated samples) and the trajectory CSV format.

The planner writes its trajectory with :func:`write_trajectory_csv`; a run tracks it with
``trajectory: {type: file, path: ...}`` through :meth:`FileTrajectory.from_csv`. Arrays passed
directly raise ``ValueError`` (shapes: ``DimensionError``); a CSV file that cannot be used raises
:class:`~gpcbench.errors.ConfigError` naming the file, since the file is part of the experiment's input.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from os import PathLike
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from gpcbench._files import MAX_CSV_BYTES, read_text_bounded
from gpcbench.errors import ConfigError, DimensionError
from gpcbench.trajectory.base import Array, Trajectory

if TYPE_CHECKING:  # scipy.interpolate costs ~0.3 s to import: only FileTrajectory needs it
    from scipy.interpolate import BPoly, CubicHermiteSpline, CubicSpline

__all__ = ["CSV_COLUMNS", "FileTrajectory", "write_trajectory_csv"]

#: Columns of a trajectory CSV, in the order :func:`write_trajectory_csv` writes them.
CSV_COLUMNS = ("t", "x", "z", "psi", "vx", "vz", "omega", "ax", "az", "alpha")
_POS_COLUMNS = ("x", "z", "psi")
_VEL_COLUMNS = ("vx", "vz", "omega")
_ACC_COLUMNS = ("ax", "az", "alpha")



class FileTrajectory(Trajectory):
    """Interpolated samples, e.g. a planned trajectory read from CSV.

    Parameters
    ----------
    t : (m,) array_like
        Sample times [s], finite, >= 0 and strictly increasing, m >= 2. They are used as
        they are: before ``t[0]`` the first pose is held at rest, ``duration = t[-1]``.
    pos : (m, 3) array_like
        Poses [x, z, ψ] [m, m, rad].
    vel : (m, 3) array_like, optional
        Velocities [m/s, m/s, rad/s]. If given, the interpolant is a Hermite spline
        through positions and velocities.
    acc : (m, 3) array_like, optional
        Accelerations [m/s², m/s², rad/s²]; only together with ``vel``.
    hold : float >= 0, optional
        See :class:`Trajectory`.
    extra : mapping of str to (m,) array_like, optional
        Further columns (e.g. planned drive coordinates q1..q4 and forces F1..F4), kept
        unchanged in :attr:`extra`; not interpolated.
    source : str or path, optional
        Where the samples came from; used in error messages and :func:`repr`.

    Notes
    -----
    Interpolation (:attr:`interpolation`):

    - ``"quintic-hermite"`` with ``vel`` and ``acc``: ``scipy.interpolate.BPoly``
      ``from_derivatives`` through (pos, vel, acc) at each sample; C² and exact in all three.
    - ``"cubic-hermite"`` with ``vel`` only: ``scipy.interpolate.CubicHermiteSpline``; C¹,
      the acceleration is the spline's (piecewise linear, may jump at samples).
    - ``"cubic-spline"`` otherwise: ``scipy.interpolate.CubicSpline`` (not-a-knot); C².

    Velocity, acceleration and jerk are always derivatives of the one interpolant, so they
    are mutually consistent. On [t[0], t[-1]] the interpolant is returned (including the
    file's velocities at the first and last sample); outside it the first or last pose is
    held at rest.
    """

    def __init__(
        self,
        t: ArrayLike,
        pos: ArrayLike,
        vel: ArrayLike | None = None,
        acc: ArrayLike | None = None,
        *,
        hold: float = 0.0,
        extra: Mapping[str, ArrayLike] | None = None,
        source: str | PathLike[str] | None = None,
    ) -> None:
        where = f"{source}" if source is not None else "FileTrajectory"
        t_arr = np.asarray(t, dtype=float)
        if t_arr.ndim != 1 or t_arr.size < 2:
            raise DimensionError(f"{where}: t: expected (m,) with m >= 2 samples, got {t_arr.shape}")
        m = t_arr.size
        arrays = {"t": t_arr}
        for name, value in (("pos", pos), ("vel", vel), ("acc", acc)):
            if value is None:
                continue
            arr = np.asarray(value, dtype=float)
            if arr.shape != (m, 3):
                raise DimensionError(f"{where}: {name}: expected ({m}, 3), got {arr.shape}")
            arrays[name] = arr
        if acc is not None and vel is None:
            raise ValueError(f"{where}: acc needs vel (accelerations without velocities)")
        for name, arr in arrays.items():
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{where}: {name} must be finite")
        if t_arr[0] < 0.0:
            raise ValueError(f"{where}: t must start at >= 0 s (found t[0] = {t_arr[0]!r})")
        steps = np.diff(t_arr)
        if np.any(steps <= 0.0):
            i = int(np.argmax(steps <= 0.0)) + 1
            raise ValueError(
                f"{where}: t must be strictly increasing "
                f"(t[{i}] = {t_arr[i]!r} after t[{i - 1}] = {t_arr[i - 1]!r})"
            )
        super().__init__(float(t_arr[-1]), hold)
        self.source = source
        self.t = t_arr.copy()
        self.pos = arrays["pos"].copy()
        self.vel = arrays["vel"].copy() if "vel" in arrays else None
        self.acc = arrays["acc"].copy() if "acc" in arrays else None
        self.extra: dict[str, Array] = {}
        for name, value in (extra or {}).items():
            col = np.asarray(value, dtype=float)
            if col.shape != (m,):
                raise DimensionError(f"{where}: extra[{name!r}]: expected ({m},), got {col.shape}")
            self.extra[str(name)] = col.copy()

        from scipy.interpolate import BPoly, CubicHermiteSpline, CubicSpline

        spline: CubicSpline | CubicHermiteSpline | BPoly
        if self.vel is not None and self.acc is not None:
            self.interpolation = "quintic-hermite"
            spline = BPoly.from_derivatives(self.t, np.stack([self.pos, self.vel, self.acc], 1))
        elif self.vel is not None:
            self.interpolation = "cubic-hermite"
            spline = CubicHermiteSpline(self.t, self.pos, self.vel, axis=0)
        else:
            self.interpolation = "cubic-spline"
            spline = CubicSpline(self.t, self.pos, axis=0)
        self._splines = [spline] + [spline.derivative(k) for k in (1, 2, 3)]

    @classmethod
    def from_csv(cls, path: str | PathLike[str], *, hold: float = 0.0) -> FileTrajectory:
        """Read a trajectory CSV (the format of :func:`write_trajectory_csv`).

        Parameters
        ----------
        path : str or path
            CSV file: one header row naming the columns, then one row per sample. Required
            columns ``t, x, z, psi``; optional ``vx, vz, omega`` (all three) and
            ``ax, az, alpha`` (all three, only with the velocities); any other column goes to
            :attr:`extra`. Blank lines and lines starting with ``#`` are skipped.
        hold : float >= 0, optional
            See :class:`Trajectory`.

        Returns
        -------
        FileTrajectory

        Raises
        ------
        ConfigError
            (a ``ValueError``) naming the file and the problem: empty
            file, missing or duplicate column, unparsable or non-finite value, fewer than
            2 rows, ``t`` not strictly increasing, incomplete velocity/acceleration set.
        """
        where = str(path)
        text = read_text_bounded(path, MAX_CSV_BYTES, "trajectory CSV", ConfigError)
        numbered = [
            (no, line)
            for no, line in enumerate(text.splitlines(), start=1)
            if line.strip() and not line.lstrip().startswith("#")
        ]
        if not numbered:
            raise ConfigError(f"{where}: file is empty (expected a header row with t, x, z, psi)")
        rows = list(csv.reader(line for _, line in numbered))
        header = [name.strip() for name in rows[0]]
        seen: set[str] = set()
        for name in header:
            if name in seen:
                raise ConfigError(f"{where}: column {name!r} appears twice")
            seen.add(name)
        for name in ("t", *_POS_COLUMNS):
            if name not in seen:
                raise ConfigError(
                    f"{where}: column {name!r} missing (found columns: {', '.join(header)})"
                )
        for group in (_VEL_COLUMNS, _ACC_COLUMNS):
            present = [c for c in group if c in seen]
            if present and len(present) < 3:
                missing = next(c for c in group if c not in seen)
                raise ConfigError(f"{where}: column {missing!r} missing "
                                  f"(columns {', '.join(group)} go together)")
        if _ACC_COLUMNS[0] in seen and _VEL_COLUMNS[0] not in seen:
            raise ConfigError(f"{where}: columns ax, az, alpha need vx, vz, omega")

        data = np.empty((len(rows) - 1, len(header)))
        for i, row in enumerate(rows[1:]):
            line_no = numbered[i + 1][0]
            if len(row) != len(header):
                raise ConfigError(
                    f"{where}: line {line_no} has {len(row)} fields, expected {len(header)}"
                )
            for j, field in enumerate(row):
                try:
                    data[i, j] = float(field)
                except ValueError:
                    raise ConfigError(
                        f"{where}: line {line_no}, column {header[j]!r}: "
                        f"cannot parse {field.strip()!r} as a number"
                    ) from None
        if data.shape[0] < 2:
            raise ConfigError(f"{where}: needs at least 2 data rows, found {data.shape[0]}")

        col = {name: data[:, j] for j, name in enumerate(header)}
        used = [c for c in CSV_COLUMNS if c in col]
        for name in used:
            bad = ~np.isfinite(col[name])
            if np.any(bad):
                i = int(np.argmax(bad))
                raise ConfigError(f"{where}: line {numbered[i + 1][0]}, column {name!r} is not "
                                  f"finite ({col[name][i]!r})")
        steps = np.diff(col["t"])
        if np.any(steps <= 0.0):
            i = int(np.argmax(steps <= 0.0)) + 1
            raise ConfigError(
                f"{where}: column 't' is not strictly increasing at line {numbered[i + 1][0]} "
                f"({col['t'][i]!r} after {col['t'][i - 1]!r})"
            )

        def block(names: tuple[str, ...]) -> Array | None:
            return np.column_stack([col[c] for c in names]) if names[0] in col else None

        try:
            return cls(
                col["t"],
                np.column_stack([col[c] for c in _POS_COLUMNS]),
                block(_VEL_COLUMNS),
                block(_ACC_COLUMNS),
                hold=hold,
                extra={name: col[name] for name in header if name not in CSV_COLUMNS},
                source=path,
            )
        except ValueError as exc:  # the message already names the file (source=path)
            raise ConfigError(str(exc)) from None

    def _profile(self, t: Array) -> tuple[Array, Array, Array, Array]:
        tt = np.maximum(t, self.t[0])
        pos, vel, acc, jerk = (np.asarray(sp(tt), dtype=float) for sp in self._splines)
        # before the first sample the first pose is held at rest
        before = t < self.t[0]
        vel[before] = acc[before] = jerk[before] = 0.0
        return pos, vel, acc, jerk

    def _fields(self) -> dict[str, object]:
        return {
            "source": str(self.source) if self.source is not None else None,
            "samples": self.t.size,
            "duration": self.duration,
            "interpolation": self.interpolation,
            "hold": self.hold,
        }


def write_trajectory_csv(
    path: str | PathLike[str],
    t: ArrayLike,
    pos: ArrayLike,
    vel: ArrayLike | None = None,
    acc: ArrayLike | None = None,
    extra: Mapping[str, ArrayLike] | None = None,
) -> None:
    """Write samples in the planner's trajectory CSV format.

    Parameters
    ----------
    path : str or path
        File to write (overwritten).
    t : (m,) array_like
        Sample times [s], finite, >= 0 and strictly increasing, m >= 2.
    pos : (m, 3) array_like
        Poses [x, z, ψ] [m, m, rad], written as columns ``x, z, psi``.
    vel : (m, 3) array_like, optional
        Velocities, columns ``vx, vz, omega`` [m/s, m/s, rad/s].
    acc : (m, 3) array_like, optional
        Accelerations, columns ``ax, az, alpha`` [m/s², m/s², rad/s²]; only with ``vel``.
    extra : mapping of str to (m,) array_like, optional
        Further columns in the given order after the standard ones, e.g. ``q1..q4`` [m]
        and ``F1..F4`` [N]. Names must not clash with the standard columns.

    Notes
    -----
    One header row, comma separated, values formatted ``%.12g`` (relative rounding
    < 1e-12). :meth:`FileTrajectory.from_csv` reads the file back.
    """
    # validate through the same checks the reader applies
    traj = FileTrajectory(t, pos, vel, acc, extra=extra, source=f"write_trajectory_csv({path})")
    columns: list[str] = ["t", *_POS_COLUMNS]
    blocks = [np.asarray(t, dtype=float)[:, None], traj.pos]
    if traj.vel is not None:
        columns += _VEL_COLUMNS
        blocks.append(traj.vel)
    if traj.acc is not None:
        columns += _ACC_COLUMNS
        blocks.append(traj.acc)
    for name, col in traj.extra.items():
        if name in CSV_COLUMNS or name in columns:
            raise ValueError(f"extra: column name {name!r} clashes with a standard column")
        if not name or any(c in name for c in ',"\n\r#') or name != name.strip():
            raise ValueError(f"extra: column name {name!r} must be non-empty, without "
                              "surrounding spaces, commas, quotes, '#' or newlines")
        columns.append(name)
        blocks.append(col[:, None])
    np.savetxt(
        path, np.hstack(blocks), fmt="%.12g", delimiter=",", header=",".join(columns), comments=""
    )

