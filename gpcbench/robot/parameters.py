"""Geometry and mass properties of one Sliding Star, and its default workspace."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from gpcbench._validate import check_real

__all__ = ["DEFAULT_WORKSPACE", "RobotParameters"]

#: Default workspace half-widths (|x| [m], |z| [m], |psi| [rad]), plant.md §2.3.
DEFAULT_WORKSPACE = (0.12, 0.12, math.radians(10.0))


@dataclass(frozen=True)
class RobotParameters:
    """Geometry and mass properties of one Sliding Star (plant.md §2.3, all SI).

    Attributes
    ----------
    a : float > 0
        Half-distance of the vertical guides, at x = +-a [m].
    b : float > 0
        Half-distance of the horizontal guides, at z = +-b [m].
    platform_mass : float > 0
        m_p, platform (hub + 4 arms) mass [kg].
    platform_inertia : float >= 0
        I_p, platform inertia about its centre [kg m^2].
    sleeve_inertia : float >= 0
        I_s, inertia of each of the 4 pivoting sleeves; they rotate with psi [kg m^2].
    carriage_mass : float >= 0
        m_c, carriage + sleeve mass of each drive [kg].
    motor_inertia : float >= 0
        J_m, motor rotor inertia [kg m^2].
    gear_ratio : float > 0
        i, gear ratio motor : screw [-].
    screw_lead : float > 0
        h, screw lead [m/rev].
    screw_inertia : float >= 0
        J_s, screw inertia [kg m^2].
    gravity : float >= 0
        g, gravitational acceleration [m/s^2]; acts along -z.
    vertical : bool
        True: the x-z plane is vertical (gravity acts); False: horizontal, no gravity.

    Examples
    --------
    >>> round(RobotParameters().drive_mass, 2)
    6.52
    >>> RobotParameters(a=0.0)
    Traceback (most recent call last):
    ...
    ValueError: RobotParameters.a must be a finite number > 0, got 0.0
    """

    a: float = 0.35
    b: float = 0.35
    platform_mass: float = 3.0
    platform_inertia: float = 0.12
    sleeve_inertia: float = 2e-4
    carriage_mass: float = 0.8
    motor_inertia: float = 1.1e-6
    gear_ratio: float = 3.0
    screw_lead: float = 0.010
    screw_inertia: float = 4.6e-6
    gravity: float = 9.81
    vertical: bool = True

    def __post_init__(self) -> None:
        positive = ("a", "b", "platform_mass", "gear_ratio", "screw_lead")
        for f in fields(self):
            if f.name != "vertical":
                check_real(f"RobotParameters.{f.name}", getattr(self, f.name), lo=0.0,
                           lo_open=f.name in positive)

    @property
    def drive_mass(self) -> float:
        """Drive-space mass per drive m_d = m_c + J_m (2 pi i/h)^2 + J_s (2 pi/h)^2 [kg].

        The carriage plus the rotor and screw inertia reflected to the carriage
        (≈ 6.5 kg with the defaults; the rotor term dominates).
        """
        screw = 2.0 * math.pi / self.screw_lead  # screw angle per carriage travel [rad/m]
        motor = self.gear_ratio * screw
        return self.carriage_mass + self.motor_inertia * motor**2 + self.screw_inertia * screw**2

    @property
    def platform_rotational_inertia(self) -> float:
        """Inertia about psi of the platform and the 4 sleeves, I_p + 4 I_s [kg m^2]."""
        return self.platform_inertia + 4.0 * self.sleeve_inertia
