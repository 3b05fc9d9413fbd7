"""Known-answer tests of gpcbench/robot/dynamics.py that mutation testing showed missing (README "Hardening")."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from gpcbench.robot import SlidingStar

ROBOT = SlidingStar()
Y = np.array([0.03, -0.02, math.radians(3.0)])
V = np.array([0.1, -0.2, 0.3])


def test_kinetic_energy_is_the_quadratic_form_of_a_symmetric_positive_definite_mass_matrix() -> None:
    m = ROBOT.mass_matrix(Y)
    np.testing.assert_array_equal(m, m.T)
    assert np.all(np.linalg.eigvalsh(m) > 0.0)
    assert ROBOT.kinetic_energy(Y, V) == float(0.5 * V @ m @ V)
    assert ROBOT.kinetic_energy(Y, np.zeros(3)) == 0.0


# Each public method of the dynamics, called with one argument of the wrong shape: the error must
# name that argument and the shape expected, so a user knows which of the inputs was wrong.
SHAPE_ERRORS: list[tuple[str, Callable[[], object], str]] = [
    ("gravity y", lambda: ROBOT.gravity(np.zeros(4)), r"^y: expected \(3,\), got \(4,\)"),
    ("gravity_drive_forces y", lambda: ROBOT.gravity_drive_forces(np.zeros(2)), r"^y: expected \(3,\), got \(2,\)"),
    ("mass_matrix y", lambda: ROBOT.mass_matrix(np.zeros(2)), r"^y: expected \(3,\), got \(2,\)"),
    ("coriolis y", lambda: ROBOT.coriolis(np.zeros(4), V), r"^y: expected \(3,\), got \(4,\)"),
    ("coriolis ydot", lambda: ROBOT.coriolis(Y, np.zeros(2)), r"^ydot: expected \(3,\), got \(2,\)"),
    ("kinetic_energy y", lambda: ROBOT.kinetic_energy(np.zeros(4), V), r"^y: expected \(3,\), got \(4,\)"),
    ("kinetic_energy ydot", lambda: ROBOT.kinetic_energy(Y, np.zeros(2)), r"^ydot: expected \(3,\), got \(2,\)"),
    ("acceleration y", lambda: ROBOT.acceleration(np.zeros(4), V, np.zeros(4)), r"^y: expected \(3,\), got \(4,\)"),
    ("acceleration ydot", lambda: ROBOT.acceleration(Y, np.zeros(2), np.zeros(4)),
     r"^ydot: expected \(3,\), got \(2,\)"),
    ("acceleration drive_forces", lambda: ROBOT.acceleration(Y, V, np.zeros(3)),
     r"^drive_forces: expected \(4,\), got \(3,\)"),
    ("acceleration external", lambda: ROBOT.acceleration(Y, V, np.zeros(4), np.zeros(4)),
     r"^external: expected \(3,\), got \(4,\)"),
    ("drift y", lambda: ROBOT.drift(np.zeros(4), V), r"^y: expected \(3,\), got \(4,\)"),
    ("drift ydot", lambda: ROBOT.drift(Y, np.zeros(2)), r"^ydot: expected \(3,\), got \(2,\)"),
    ("drift_batch ydot", lambda: ROBOT.drift_batch(Y, np.zeros((2, 2))), r"^ydot: expected \(n, 3\)"),
    ("drift_batch y", lambda: ROBOT.drift_batch(np.zeros((3, 3)), np.zeros((2, 3))), r"^y: expected \(2, 3\)"),
    ("input_matrix y", lambda: ROBOT.input_matrix(np.zeros(2)), r"^y: expected \(3,\), got \(2,\)"),
]


@pytest.mark.parametrize(("case", "call", "message"), SHAPE_ERRORS, ids=[c[0] for c in SHAPE_ERRORS])
def test_every_dynamics_method_names_the_argument_of_the_wrong_shape(
    case: str, call: Callable[[], object], message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        call()
