"""The closed-loop recorder: each sample of the loop onto the run.mcap topics.

:class:`McapRecorder` is the per-sample callback :func:`gpcbench.experiment.run_experiment`
gives :func:`gpcbench.simulate.simulate`. Each sample's nine messages are built by their topics
(:mod:`gpcbench.log.topics`: each gives its message's numbers, flat) and encoded together by
one :class:`~gpcbench.log.encoding.MessageTemplates` made from the topics' own shapes: all the
numbers of the sample in one orjson call, spliced into the templates, and written through
:meth:`gpcbench.log.RunLogger.log_encoded`. The bytes are those of encoding each topic's dict.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from gpcbench.log import scene, topics
from gpcbench.log.encoding import MessageTemplates
from gpcbench.log.writer import RunLogger

if TYPE_CHECKING:
    from gpcbench.simulate import StepRecord

__all__ = ["FORCE_SCALE_FLOOR", "McapRecorder", "SAMPLE_TOPICS"]

#: The topics written every sample, in the order of their messages.
SAMPLE_TOPICS = (topics.reference, topics.state, topics.measurement, topics.estimate,
                 topics.drive_force, topics.tracking_error, topics.controller_stats,
                 topics.transform, topics.robot_scene)


def _fixed(topic: topics.Topic) -> tuple[Callable[..., tuple], Callable[..., dict]]:
    if topic.numbers is None or topic.shape is None:
        raise TypeError(f"{topic.name} has no fixed shape")
    return topic.numbers, topic.shape


(_REFERENCE, _STATE, _MEASUREMENT, _ESTIMATE, _DRIVE_FORCE, _TRACKING_ERROR, _STATS, _TRANSFORM,
 _SCENE) = (_fixed(topic)[0] for topic in SAMPLE_TOPICS)
#: The carriage colour scale never drops below this fraction of the force limit (so that the
#: first samples, with next to no force, do not show full red).
FORCE_SCALE_FLOOR = 0.05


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
        Force limit [N].

    Notes
    -----
    One call writes every gpcbench topic, ``/tf`` and the moving part of ``/robot/scene``
    (the fixed part too at step 0), and a ``/log`` warning when a drive force starts to
    saturate.

    The carriages are coloured green (no force) to red by |F| against the largest |F| of the
    run so far, once that reaches the force limit against the limit (never below
    :data:`FORCE_SCALE_FLOOR` of it): a run far below the limit uses the whole colour range
    (against the limit alone, the paper's runs, at a fifth of 160 N, stay one green), and a
    run at the limit shows saturation as red.
    """

    def __init__(self, logger: RunLogger, reference_xz: np.ndarray, *, guide_half_distance_x: float,
                 guide_half_distance_z: float, arm_length: float, stroke: float, max_drive_force: float) -> None:
        self.logger = logger
        self.dt = logger.sample_time
        self.a, self.b = float(guide_half_distance_x), float(guide_half_distance_z)
        self.arm, self.stroke = float(arm_length), float(stroke)
        self.max_force = float(max_drive_force)
        self.force_scale = FORCE_SCALE_FLOOR * self.max_force
        """Current colour scale of the carriages [N] (see Notes)."""
        self.reference_xz = reference_xz
        self._was_saturated = False
        self._channels = logger.channels([topic.name for topic in SAMPLE_TOPICS])
        self._templates = MessageTemplates([(_fixed(topic)[1], topic.count) for topic in SAMPLE_TOPICS])

    def __call__(self, r: StepRecord) -> None:
        """Log one sample on every topic."""
        k, t = r.k, r.t
        logger = self.logger
        t_ns = logger.log_time_ns(k)
        # Plain floats: cheaper to index and to encode than numpy scalars, same JSON.
        ref, y, applied, q = r.ref.tolist(), r.y.tolist(), r.applied.tolist(), r.q.tolist()
        peak = max(map(abs, applied))
        if peak > self.force_scale:  # NaN compares False: a non-finite force leaves the scale
            self.force_scale = min(peak, self.max_force)
        numbers = (
            *_REFERENCE(t, ref, r.ref_vel, r.ref_acc),
            *_STATE(t, y, r.ydot, q, r.dq),
            *_MEASUREMENT(t, r.q_meas, r.y_meas, r.fk_residual, r.consistency_residual),
            *_ESTIMATE(t, r.x_hat),
            *_DRIVE_FORCE(t, applied, r.commanded, r.saturated, r.internal_force),
            *_TRACKING_ERROR(t, ref, y),
            *_STATS(t, r.cost, r.step_time, self.dt, r.stage_times, r.observer_time, r.active_set,
                    r.qp_iterations, r.forward_kinematics_time),
            *_TRANSFORM(t_ns, y[0], y[1], y[2]),
            *_SCENE(t_ns, q, self.a, self.b, applied, self.force_scale, ref[:2]),
        )
        if k == 0:
            logger.log("/robot/scene", k, scene.static_scene(t_ns, self.a, self.b, self.arm, self.stroke,
                                                             self.reference_xz))
        logger.log_encoded(self._channels, k, self._templates.format(numbers))
        saturated = bool(r.saturated.any())
        if saturated and not self._was_saturated:
            drives = ", ".join(str(i + 1) for i in np.flatnonzero(r.saturated))
            logger.log_event(k, 3, f"drive force saturated (drives {drives}) at t = {t:.2f} s")
        self._was_saturated = saturated
