"""Figures of logged runs: the paper's Fig. 5/6 layout, and controller timing and cost.

Everything here takes :class:`~gpcbench.report.data.RunRecord` objects and returns
:class:`matplotlib.figure.Figure` objects built without pyplot (no global figure manager and
no backend switch, so a notebook's own backend is left alone; ``savefig`` renders with Agg):
:func:`overview_figure` (:mod:`~gpcbench.report.overview`) and :func:`controller_figure`
(:mod:`~gpcbench.report.controller`) and, for analysed runs, :func:`~gpcbench.report.stability.stability_figure`,
with the shared look in :mod:`~gpcbench.report.style`.

Axes carry a label (``Axes.get_label()``) naming their content (``path``, ``position_error``,
``rotation``, ``rotation_error``, ``drive1`` .. ``drive4``, ``internal_force``, ``step_time``,
``stages``, ``cost``, ``bode_magnitude``, ``bode_phase``, ``nyquist``) so tests and users can find them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from matplotlib.figure import Figure

from gpcbench.report.controller import controller_figure
from gpcbench.report.data import RunRecord
from gpcbench.report.overview import overview_figure
from gpcbench.report.stability import LoopCurve, stability_figure
from gpcbench.report.style import DRIVE_COLORS, RUN_COLORS, TRANSIENT_S, _color, _linestyle

__all__ = ["DRIVE_COLORS", "RUN_COLORS", "TRANSIENT_S", "build_figures", "controller_figure", "figure_builders",
           "overview_figure"]


def figure_builders(runs: Sequence[RunRecord]) -> dict[str, Callable[[], Figure]]:
    """Every report figure, by file stem, as a function drawing it (so a caller can report progress).

    Parameters
    ----------
    runs : sequence of RunRecord
        One run or several.

    Returns
    -------
    dict of str to callable
        ``overview`` (paper Fig. 5/6 layout), ``controller`` (timing and cost) and, when a run
        was analysed (``gpcbench run --analyze``: its ``loop.json``), ``stability`` (Bode and
        Nyquist of the loop broken at the drives, one colour per analysed run).
    """
    builders: dict[str, Callable[[], Figure]] = {"overview": lambda: overview_figure(runs),
                                                 "controller": lambda: controller_figure(runs)}
    analysed = [(i, r) for i, r in enumerate(runs) if r.loop is not None]
    if analysed:
        def stability() -> Figure:
            loops = [LoopCurve(r.label, r.loop or {}, color=_color(runs, i), linestyle=_linestyle(runs, i))
                     for i, r in analysed]
            title = (f"{loops[0].label}: linearized loop broken at the drive inputs" if len(loops) == 1
                     else f"{len(loops)} linearized loops broken at the drive inputs")
            return stability_figure(loops, title)

        builders["stability"] = stability
    return builders


def build_figures(runs: Sequence[RunRecord]) -> dict[str, Figure]:
    """Every report figure, by file stem, without saving anything (see :func:`figure_builders`).

    Parameters
    ----------
    runs : sequence of RunRecord
        One run or several.

    Returns
    -------
    dict of str to Figure
    """
    return {stem: build() for stem, build in figure_builders(runs).items()}
