"""The closed-loop recorder: each sample of the loop onto the run.mcap topics.

:class:`McapRecorder` is the per-sample callback :func:`gpcbench.experiment.run_experiment`
gives :func:`gpcbench.simulate.simulate`; every message is built by its topic
(:mod:`gpcbench.log.topics`) and written through :class:`gpcbench.log.RunLogger`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gpcbench.log import scene, topics
from gpcbench.log.writer import RunLogger

if TYPE_CHECKING:
    from gpcbench.simulate import StepRecord

__all__ = ["McapRecorder"]


class McapRecorder:
    """Loop callback turning each :class:`~gpcbench.simulate.StepRecord` into the run.mcap topics.

    Parameters
    ----------
    logger : RunLogger
        Open logger; its sample time is the loop's.
    reference_xz : (n, 2) ndarray
        The whole reference path [m], drawn once in the static scene.
    guide_half_distance_x, guide_half_distance_z : float > 0
        Half-distances a and b of the vertical and horizontal guides [m] (the drawing).
    arm_length, stroke : float > 0
        Platform arm length and drive stroke [m] (the drawing).
    max_drive_force : float > 0
        Force limit [N]: the carriages' colour scale.

    Notes
    -----
    One call writes every gpcbench topic, ``/tf`` and the moving part of ``/robot/scene``
    (the fixed part too at step 0), and a ``/log`` warning when a drive force starts to
    saturate.
    """

    def __init__(self, logger: RunLogger, reference_xz: np.ndarray, *, guide_half_distance_x: float,
                 guide_half_distance_z: float, arm_length: float, stroke: float, max_drive_force: float) -> None:
        self.log = logger.log
        self.logger = logger
        self.dt = logger.sample_time
        self.dt_ns = logger.sample_time_ns
        self.a, self.b = float(guide_half_distance_x), float(guide_half_distance_z)
        self.arm, self.stroke = float(arm_length), float(stroke)
        self.max_force = float(max_drive_force)
        self.reference_xz = reference_xz
        self._was_saturated = False

    def __call__(self, r: StepRecord) -> None:
        """Log one sample on every topic."""
        k, t = r.k, r.t
        log = self.log
        # Plain floats: cheaper to index and to encode than numpy scalars, same JSON.
        ref, y = r.ref.tolist(), r.y.tolist()
        log("/reference", k, topics.reference(t, ref, r.ref_vel, r.ref_acc))
        log("/state", k, topics.state(t, y, r.ydot, r.q, r.dq))
        log("/measurement", k, topics.measurement(t, r.q_meas, r.y_meas, r.fk_residual,
                                                  r.consistency_residual))
        log("/estimate", k, topics.estimate(t, r.x_hat))
        log("/control/drive_force", k, topics.drive_force(t, r.applied, r.commanded, r.saturated,
                                                          r.internal_force))
        log("/tracking/error", k, topics.tracking_error(t, ref, y))
        log("/controller/stats", k, topics.controller_stats(t, r.cost, r.step_time, self.dt,
                                                            r.stage_times, r.observer_time,
                                                            r.active_set, r.qp_iterations,
                                                            r.forward_kinematics_time))
        t_ns = k * self.dt_ns
        log("/tf", k, topics.transform(t_ns, y[0], y[1], y[2]))
        if k == 0:
            log("/robot/scene", k, scene.static_scene(t_ns, self.a, self.b, self.arm, self.stroke,
                                                      self.reference_xz))
        log("/robot/scene", k, topics.robot_scene(t_ns, r.q, self.a, self.b, r.applied,
                                                  self.max_force, ref[:2]))
        saturated = bool(r.saturated.any())
        if saturated and not self._was_saturated:
            drives = ", ".join(str(i + 1) for i in np.flatnonzero(r.saturated))
            self.logger.log_event(k, 3, f"drive force saturated (drives {drives}) at t = {t:.2f} s")
        self._was_saturated = saturated
