"""The robot: a differential-drive base with a revolute arm, its kinematics and its shapes for checks between robots."""

from .kinematics import DiffDriveArm, kinematics_for

__all__ = ["DiffDriveArm", "kinematics_for"]
