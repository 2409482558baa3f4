"""What every robot kind answers, and the table of kinds (``robot.kind`` in the profile).

A robot is a base carrying a revolute arm of fixed horizontal reach and a z
axis. The planner, the timing, the checker, the pattern and the simulation ask
a robot these questions and nothing else; a new kind is one module of this
package that answers them, named in :data:`KINDS`.
"""

from __future__ import annotations

from typing import Callable, Protocol

import numpy as np

from ..errors import MsliceError
from ..profile import RobotSettings
from . import diffdrive


class Kinematics(Protocol):
    """A robot kind's geometry: its reach and limits, where its base goes for a nozzle point, its shapes for the
    checks between robots and against material."""

    base_radius: float
    """Radius of the base's disc (mm)."""
    clearance: float
    """Least gap kept between the base's disc and printed material (mm)."""
    pivot: tuple[float, float]
    """The arm joint in the robot frame (mm)."""
    reach: float
    """Horizontal distance from the arm joint to the nozzle (mm)."""
    phi_min: float
    phi_max: float
    """The arm's range relative to the heading (rad)."""
    arm_width: float
    """Width of the arm's capsule (mm)."""

    def joint(self, x, y, theta) -> np.ndarray:
        """Arm joint positions (n, 2) for base poses (arrays of n)."""

    def nozzle(self, x, y, theta, phi) -> np.ndarray:
        """Nozzle positions (n, 2) for base poses and arm angles (arrays of n)."""

    def arm_ends(self, x, y, theta, phi) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The arm joint's x and y and the nozzle's, each an array of n, for base poses and arm angles."""

    def arm_segments(self, x, y, theta, phi) -> tuple[np.ndarray, np.ndarray]:
        """The arm as a segment from its joint to the nozzle, for each pose: two (n, 2) arrays."""

    def base_for(self, nozzle, alpha) -> np.ndarray:
        """Base centres (n, 2) that put the nozzle at ``nozzle`` with the arm pointing along ``alpha`` (world)."""

    def wheel_speeds(self, v, omega) -> tuple[np.ndarray, np.ndarray]:
        """The speeds (mm/s) over the floor of the two drives the limits hold, for base speed and turn rate."""

    @property
    def body_radius(self) -> float:
        """How far from its base centre any point of the robot's shapes may be."""

    @property
    def keep_out(self) -> float:
        """Least distance from the base centre to any printed material's edge."""

    def gap(self, one, other) -> np.ndarray:
        """Least distance between two robots' shapes for poses (x, y, theta, phi) each."""

    def gap_of_arms(self, xa, ya, ends_a, xb, yb, ends_b) -> np.ndarray:
        """:meth:`gap` from the base centres and the :meth:`arm_ends` worked out before."""

    def body_distance(self, points, pose) -> np.ndarray:
        """Distance from each point (n, 2) to the robot's shape at the matching pose; inside: negative."""

    def dots_gap(self, one, other, dots: np.ndarray, dot_radius: float) -> np.ndarray:
        """How far robot ``one``'s pattern dots stay off robot ``other``'s shape, pose by pose."""


KINDS: dict[str, Callable[[RobotSettings], Kinematics]] = {
    "diff-drive-arm": diffdrive.from_settings,
}
"""Each robot kind's name in profiles and the function that builds its kinematics from ``[robot]``."""


def kinematics_for(robot: RobotSettings) -> Kinematics:
    """The kinematics of the kind the profile names."""
    try:
        build = KINDS[robot.kind]
    except KeyError:
        raise MsliceError(f"[robot] kind '{robot.kind}' has no kinematics") from None
    return build(robot)
