"""The shipped Foxglove layout (``configs/foxglove/layout.json``), built with the SDK's typed layouts.

:func:`build_layout` assembles the layout from :mod:`foxglove.layouts` (the app's own version-1
format, whose panel configs the SDK types), so a panel setting is checked by its class rather
than written by hand. Every message path names a topic and field of :mod:`gpcbench.log.topics`
(:func:`message_paths` lists them; tests/test_scene.py resolves each one against the messages of
a real run.mcap). Plots read in µm, mm and mrad through Foxglove's message-path math
(``.@mul(1000000)``), the file keeping SI units.

Regenerate the shipped file with ``python -m gpcbench.log.layout configs/foxglove/layout.json``.

Examples
--------
>>> layout = json.loads(layout_json())
>>> layout["version"], layout["content"]["type"]
(1, 'split')
>>> "/tracking/error.position.@mul(1000000)" in message_paths(layout)
True
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterator, Sequence
from typing import Any

import foxglove.layouts as fl

from gpcbench._files import replacing
from gpcbench.log.topics import STATS_STAGES

__all__ = ["build_layout", "layout_json", "message_paths"]

UM = ".@mul(1000000)"  # m -> µm
MM = ".@mul(1000)"  # m -> mm, rad -> mrad
_DRIVE_COLORS = ("#4e98e2", "#f5774d", "#5cd6a9", "#f7df71")


def _series(path: str, label: str, color: str | None = None, dashed: bool = False) -> fl.PlotSeries:
    return fl.PlotSeries(value=path, label=label, color=color, enabled=True,
                         line_style="dashed" if dashed else None)


def _plot(title: str, series: Sequence[fl.PlotSeries], y_label: str, **config: Any) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=list(series), y_axis_label=y_label, show_legend=True, legend_display="top",
        is_synced=True, **config))


def _column(*panels: Any, proportions: Sequence[float] | None = None) -> fl.SplitContainer:
    weights = proportions or [1.0] * len(panels)
    return fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=w, content=p) for w, p in zip(weights, panels, strict=True)])


def _robot() -> fl.ThreeDeePanel:
    # phi 90 deg and theta 0: the camera is on -y looking along +y at the x-z plane (scene.py).
    camera = fl.ThreeDeeCameraState(distance=1.6, perspective=False, phi=90, theta_offset=0,
                                    target=(0, 0, 0), target_offset=(0, 0, 0),
                                    target_orientation=(0, 0, 0, 1), fovy=45, near=0.01, far=100)
    grid = fl.BaseRendererGridLayerSettings(
        layer_id="foxglove.Grid", instance_id="grid-xz", label="grid (x-z plane)", visible=True,
        frame_id="world", position=(0, 0, 0), rotation=(90, 0, 0), size=1.2, divisions=12,
        line_width=1, color="#248eff40", order=1)
    return fl.ThreeDeePanel(title="robot (x-z plane; carriages green -> red with |F|)", config=fl.ThreeDeeConfig(
        camera_state=camera, follow_tf="world", follow_mode="follow-none",
        topics={"/robot/scene": fl.BaseRendererSceneUpdateTopicSettings(visible=True)},
        transforms={f"frame:{frame}": fl.BaseRendererLayerSettingsTransform(visible=True)
                    for frame in ("world", "platform")},
        layers={"grid-xz": grid}))


def build_layout() -> fl.Layout:
    """Return the gpcbench Foxglove layout.

    Returns
    -------
    foxglove.layouts.Layout
        Three columns: the robot in 3D over the ``/log`` events; tracking error, estimate vs
        truth and the measurement residuals; commanded vs applied forces with their saturation,
        the internal force, and the controller's stage times and cost.
    """
    error = _plot("tracking error (reference - true)", [
        _series(f"/tracking/error.position{UM}", "|e| position [um]"),
        _series(f"/tracking/error.ex{UM}", "ex [um]"),
        _series(f"/tracking/error.ez{UM}", "ez [um]"),
        _series(f"/tracking/error.rotation{MM}", "|epsi| [mrad]", dashed=True),
    ], "um, mrad")
    estimate = _plot("estimate vs truth", [
        _series(f"/state.x{MM}", "x true [mm]", "#4e98e2"),
        _series(f"/estimate.x{MM}", "x estimate [mm]", "#4e98e2", dashed=True),
        _series(f"/state.z{MM}", "z true [mm]", "#f5774d"),
        _series(f"/estimate.z{MM}", "z estimate [mm]", "#f5774d", dashed=True),
        _series(f"/state.psi{MM}", "psi true [mrad]", "#5cd6a9"),
        _series(f"/estimate.psi{MM}", "psi estimate [mrad]", "#5cd6a9", dashed=True),
    ], "mm, mrad")
    residuals = _plot("measurement residuals", [
        _series(f"/measurement.fk_residual{UM}", "forward kinematics [um]"),
        _series(f"/measurement.consistency_residual{UM}", "drive consistency [1e-6]"),
    ], "um, 1e-6")
    path = _plot("path (x-z)", [
        fl.PlotSeries(value="/state.z", x_value_path="/state.x", label="actual", enabled=True),
        fl.PlotSeries(value="/reference.z", x_value_path="/reference.x", label="reference", enabled=True,
                      line_style="dashed"),
    ], "z [m]", x_axis_val="custom", x_axis_label="x [m]", axis_scales_mode="lockedScales")
    forces = _plot("drive forces: applied (solid), commanded (dashed)", [
        series
        for i, color in enumerate(_DRIVE_COLORS)
        for series in (_series(f"/control/drive_force.applied[{i}]", f"F{i + 1} applied [N]", color),
                       _series(f"/control/drive_force.commanded[{i}]", f"F{i + 1} commanded [N]", color,
                               dashed=True))
    ], "N")
    saturation = fl.StateTransitionsPanel(title="force saturated", config=fl.StateTransitionsConfig(
        is_synced=True, show_legend=True, paths=[
            fl.StateTransitionsSeries(value=f"/control/drive_force.saturated[{i}]", label=f"drive {i + 1}",
                                      enabled=True) for i in range(4)]))
    internal = _plot("internal force", [_series("/control/drive_force.internal_force", "internal [N]")], "N")
    stages = _plot("controller stage times", [
        _series("/controller/stats.step_time_us", "whole step [us]"),
        *(_series(f"/controller/stats.stages.{stage}", f"{stage} [us]", dashed=True) for stage in STATS_STAGES),
    ], "us")
    cost = _plot("controller cost", [_series("/controller/stats.cost", "cost [-]")], "-")
    events = fl.LogPanel(title="events (/log)", config=fl.LogConfig(topic_to_render="/log", show_level=True,
                                                                     show_time=True))
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=1.2, content=_column(_robot(), events, proportions=[3, 1])),
        fl.SplitItem(proportion=1, content=_column(error, estimate, residuals, path)),
        fl.SplitItem(proportion=1, content=_column(forces, saturation, internal, stages, cost,
                                                   proportions=[2, 1, 1, 2, 1])),
    ]))


def layout_json() -> str:
    """Return :func:`build_layout` as the JSON Foxglove imports (indented, newline-terminated)."""
    return json.dumps(json.loads(build_layout().to_json()), indent=1) + "\n"


def _panels(node: dict) -> Iterator[dict]:
    if node.get("type") == "panel":
        yield node
    for item in node.get("items", []) + node.get("tabs", []):
        yield from _panels(item["content"])


def message_paths(layout: dict) -> list[str]:
    """Every message path of a layout (plot series and x paths, state transitions, log topic).

    Parameters
    ----------
    layout : dict
        A decoded layout (:func:`layout_json`).

    Returns
    -------
    list of str
        The paths, in panel order.
    """
    paths: list[str] = []
    for panel in _panels(layout["content"]):
        config = panel.get("config", {})
        for series in config.get("paths", []):
            paths += [series[key] for key in ("value", "xValuePath") if key in series]
        if "topicToRender" in config:
            paths.append(config["topicToRender"])
        paths += list(config.get("topics", {}))
    return paths


if __name__ == "__main__":  # python -m gpcbench.log.layout OUT.json
    if len(sys.argv) != 2:
        sys.exit("usage: python -m gpcbench.log.layout OUT.json")
    with replacing(sys.argv[1]) as tmp:
        tmp.write_text(layout_json(), encoding="utf-8")
