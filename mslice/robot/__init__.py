"""The robot: which robot of the fleet (its identity), what every robot kind answers (its kinematics and its shapes
for checks), one module per kind."""

from .identity import RobotId, fleet
from .kinematics import KINDS, Kinematics, kinematics_for

__all__ = ["RobotId", "fleet", "KINDS", "Kinematics", "kinematics_for"]
