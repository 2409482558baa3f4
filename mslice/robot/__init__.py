"""The robots: which robot of the fleet (its identity), the table of robot kinds, one module per kind answering
:class:`~mslice.motion.kinematics.Kinematics`."""

from .identity import RobotId, fleet
from .kinematics import KINDS, kinematics_for

__all__ = ["RobotId", "fleet", "KINDS", "kinematics_for"]
