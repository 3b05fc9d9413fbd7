"""The Sliding Star (4-PRP, redundantly actuated planar parallel robot): kinematics and dynamics.

Four drives for three degrees of freedom (one degree of redundancy); the pose is
``y = [x, z, psi]`` [m, m, rad], the drive coordinates ``q`` (4,) [m].

* :mod:`~gpcbench.robot.parameters`: :class:`RobotParameters`, :data:`DEFAULT_WORKSPACE`;
* :mod:`~gpcbench.robot.kinematics`: IK, FK, J, J'y', null space, cond(J), and the scalar
  kernels every formula is written in once;
* :mod:`~gpcbench.robot.dynamics`: M, c, G, the forward dynamics, f = -M^-1 c and
  g = M^-1 J^T; :class:`SlidingStar` (kinematics + dynamics).

Examples
--------
>>> from gpcbench.robot import SlidingStar
>>> robot = SlidingStar()
>>> robot.jacobian([0.0, 0.0, 0.0]).shape
(4, 3)
"""

from gpcbench.robot.dynamics import FrictionLaw, SlidingStar
from gpcbench.robot.kinematics import Kinematics, PoseFactor
from gpcbench.robot.parameters import DEFAULT_WORKSPACE, RobotParameters

__all__ = [
    "DEFAULT_WORKSPACE",
    "FrictionLaw",
    "Kinematics",
    "PoseFactor",
    "RobotParameters",
    "SlidingStar",
]
