"""The robot: what every robot kind answers (its kinematics and its shapes for checks), one module per kind."""

from .kinematics import KINDS, Kinematics, kinematics_for

__all__ = ["KINDS", "Kinematics", "kinematics_for"]
