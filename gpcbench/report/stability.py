"""Bode and Nyquist figure of a linearized loop broken at the drive inputs (issue 14, deliverable 3).

The loop comes as the plain record a run writes to ``loop.json`` with ``--analyze``
(:meth:`gpcbench.analysis.LoopAnalysis.record`; ``gpcbench analyze --figure`` draws the same
record); the frequency response is computed by :func:`gpcbench.control.margins.loop_response`, the
numerics the margins come from, so the figure and the numbers it shows cannot disagree.

Left: magnitude [dB] and phase [deg] of each drive's loop-at-a-time transfer (the loops whose gain
and phase margins are reported) up to the Nyquist frequency. Right: the characteristic loci (the
eigenvalues of L(e^{jωT})) around −1 and the unit circle, where the delay margin is read.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from gpcbench.errors import RunLogError
from gpcbench.report.style import DRIVE_COLORS, _suptitle, _title

__all__ = ["LoopCurve", "stability_figure"]

#: Half-width of the Nyquist panel around the critical point [-]: the loci's far ends (the
#: integrator's low frequencies) are left off, the region that decides the margins is shown.
NYQUIST_SPAN = 2.5


class LoopCurve:
    """One loop to draw: a label, a colour and line style, and the loop record.

    Parameters
    ----------
    label : str
        Legend text (the run's label, or the config's name).
    record : mapping
        :meth:`gpcbench.analysis.LoopAnalysis.record` (``dt``, ``plant``, ``controller``); the
        margins shown are recomputed from these matrices.
    color, linestyle : str, optional
        Used when several loops share the figure (one colour per run).
    """

    def __init__(self, label: str, record: Mapping[str, Any], color: str = "k", linestyle: str = "-") -> None:
        from gpcbench.control.margins import loop_margins, loop_response  # python-control: only when drawn

        self.label, self.color, self.linestyle = label, color, linestyle
        try:
            dt = float(record["dt"])
            plant, controller = (tuple(np.asarray(record[part][k], dtype=float) for k in "ABCD")
                                 for part in ("plant", "controller"))
            self.response = loop_response(plant, controller, dt, lowest=1e-2)  # type: ignore[arg-type]
            # the margins shown are computed from the same matrices as the curves (not read from
            # the record), so the figure agrees with itself even for a record of an older gpcbench
            margins = loop_margins(plant, controller, dt)  # type: ignore[arg-type]
        except (KeyError, TypeError, ValueError) as exc:
            raise RunLogError(f"{label}: loop.json is not a loop record ({type(exc).__name__}: {exc})") from None
        self.dt = dt
        self.stability: dict[str, Any] = {
            k: (v if math.isfinite(v) else None) for k, v in (
                ("spectral_radius", margins.spectral_radius), ("gain_margin_dB", margins.gain_margin_dB),
                ("phase_margin_deg", margins.phase_margin_deg), ("disk_margin", margins.disk_margin),
                ("delay_margin_ms", 1e3 * margins.delay_margin_s))}


def _phase_deg(values: np.ndarray) -> np.ndarray:
    """Unwrapped phase [deg], shifted by whole turns so that it starts within ±180°."""
    phase = np.degrees(np.unwrap(np.angle(values)))
    return phase - 360.0 * round(phase[0] / 360.0) if phase.size else phase


def _margins_text(stability: Mapping[str, Any]) -> str:
    def show(key: str, unit: str, fmt: str = ".3g") -> str:
        value = stability.get(key)
        return "∞" if value is None else f"{value:{fmt}}{unit}"

    return (f"spectral radius {show('spectral_radius', '')}, gain margin {show('gain_margin_dB', ' dB')}, "
            f"phase margin {show('phase_margin_deg', '°')}, disk margin {show('disk_margin', '')}, "
            f"delay margin {show('delay_margin_ms', ' ms')}")


def stability_figure(loops: Sequence[LoopCurve], title: str) -> Figure:
    """Draw the Bode (loop at a time) and Nyquist (characteristic loci) plots of one or several loops.

    Parameters
    ----------
    loops : sequence of LoopCurve
        One loop (each drive in its colour) or several (one colour per loop; the Bode panels then
        show, per loop, the drive whose loop comes closest to −1).
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        Axes labelled ``bode_magnitude``, ``bode_phase`` and ``nyquist``.
    """
    if not loops:
        raise ValueError("stability_figure needs at least one loop")
    single = len(loops) == 1
    fig = Figure(figsize=(12.5, 6.8), layout="constrained")
    gs = fig.add_gridspec(2, 2, width_ratios=[1.35, 1])
    ax_mag = fig.add_subplot(gs[0, 0], label="bode_magnitude")
    ax_phase = fig.add_subplot(gs[1, 0], sharex=ax_mag, label="bode_phase")
    ax_nyq = fig.add_subplot(gs[:, 1], label="nyquist")
    for loop in loops:
        _draw_bode(ax_mag, ax_phase, loop, single)
        _draw_nyquist(ax_nyq, loop, single)
    nyquist_hz = min(0.5 / loop.dt for loop in loops)
    for ax in (ax_mag, ax_phase):
        ax.set_xscale("log")
        ax.grid(True, which="both", lw=0.4, alpha=0.5)
        ax.axvline(nyquist_hz, color="0.5", ls=":", lw=0.9)
    ax_mag.axhline(0.0, color="#d62728", ls="--", lw=1.0, label="0 dB (gain crossover)")
    ax_phase.axhline(-180.0, color="#d62728", ls="--", lw=1.0, label="−180° (phase crossover)")
    ax_mag.set_xlim(right=nyquist_hz * 1.05)
    ax_mag.tick_params(labelbottom=False)
    ax_mag.set_ylabel("|L| [dB]")
    ax_phase.set_ylabel("phase of L [deg]")
    ax_phase.set_xlabel(f"frequency [Hz] (Nyquist {nyquist_hz:g} Hz dotted)")
    _title(ax_mag, "Bode: each drive's loop, the other drives closed" if single
           else "Bode: per loop the drive that comes closest to −1")
    ax_mag.legend(loc="lower left", fontsize=7, ncol=3 if single else 1)
    ax_phase.legend(loc="lower left", fontsize=7)
    phases = np.concatenate([np.asarray(ln.get_ydata(), dtype=float) for ln in ax_phase.get_lines()
                             if np.size(ln.get_ydata()) > 2])
    lo = 90.0 * math.floor(min(float(np.nanmin(phases)), -180.0) / 90.0)
    hi = 90.0 * math.ceil(float(np.nanmax(phases)) / 90.0)
    ax_phase.set_yticks(np.arange(lo, hi + 1.0, 90.0 if hi - lo <= 720 else 180.0))
    ax_phase.set_ylim(lo - 10.0, hi + 10.0)

    circle = np.exp(1j * np.linspace(0, 2 * np.pi, 361))
    ax_nyq.plot(circle.real, circle.imag, color="0.5", ls="--", lw=0.9, label="unit circle (|λ| = 1)")
    ax_nyq.plot([-1.0], [0.0], "+", color="#d62728", ms=12, mew=2, label="critical point −1")
    ax_nyq.set_xlim(-NYQUIST_SPAN + 0.5, NYQUIST_SPAN - 1.0)
    ax_nyq.set_ylim(-NYQUIST_SPAN + 0.5, NYQUIST_SPAN - 0.5)
    ax_nyq.set_aspect("equal", adjustable="box")
    ax_nyq.grid(True, lw=0.4, alpha=0.5)
    ax_nyq.set_xlabel("Re λ(L) [-]")
    ax_nyq.set_ylabel("Im λ(L) [-]")
    _title(ax_nyq, "Nyquist: eigenvalues of L(e$^{jωT}$), 0 < ω < π/T")
    ax_nyq.legend(loc="upper left", fontsize=7)
    text = _margins_text(loops[0].stability) if single else "\n".join(
        f"{loop.label}: {_margins_text(loop.stability)}" for loop in loops)
    _suptitle(fig, f"{title}\n{text}", fontsize=11)
    return fig


def _closest_input(loop: LoopCurve) -> int:
    """Index of the drive whose loop-at-a-time transfer comes closest to −1."""
    return int(np.argmin(np.min(np.abs(1.0 + loop.response.loop_at_a_time), axis=1)))


def _draw_bode(ax_mag: Axes, ax_phase: Axes, loop: LoopCurve, single: bool) -> None:
    r = loop.response
    f = r.omega / (2.0 * math.pi)
    drives = range(r.loop_at_a_time.shape[0]) if single else [_closest_input(loop)]
    for i in drives:
        values = r.loop_at_a_time[i]
        with np.errstate(divide="ignore"):
            mag = 20.0 * np.log10(np.abs(values))
        color = DRIVE_COLORS[i % len(DRIVE_COLORS)] if single else loop.color
        label = f"drive {i + 1}" if single else f"drive {i + 1}: {loop.label}"
        ax_mag.plot(f, mag, color=color, ls=loop.linestyle if not single else "-", lw=1.2, label=label)
        ax_phase.plot(f, _phase_deg(values), color=color, ls=loop.linestyle if not single else "-", lw=1.2)


def _draw_nyquist(ax: Axes, loop: LoopCurve, single: bool) -> None:
    eig = loop.response.eigenvalues
    marked = False
    for k in range(eig.shape[1]):
        color = DRIVE_COLORS[k % len(DRIVE_COLORS)] if single else loop.color
        ax.plot(eig[:, k].real, eig[:, k].imag, color=color, ls=loop.linestyle, lw=1.1,
                label=f"λ$_{k + 1}$" if single else None)  # several loops: named in the Bode legend
        # where a locus crosses the unit circle: a delay rotates that point onto −1
        crossing = np.flatnonzero(np.diff(np.sign(np.abs(eig[:, k]) - 1.0)) != 0)
        if crossing.size:
            ax.plot(eig[crossing, k].real, eig[crossing, k].imag, "o", mfc="none", color=color, ms=7)
            label = "|λ| = 1: a delay turns it onto −1"
            if not marked and label not in ax.get_legend_handles_labels()[1]:  # one entry for every locus
                ax.plot([], [], "o", mfc="none", color="k", ms=7, label=label)
            marked = True
