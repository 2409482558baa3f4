"""The table of robot kinds (``robot.kind`` in the profile): each kind's name and the module that builds it.

A new kind is one module of this package answering
:class:`~mslice.motion.kinematics.Kinematics`, named in :data:`KINDS`.
"""

from __future__ import annotations

from typing import Callable

from ..errors import MsliceError
from ..motion.kinematics import Kinematics
from ..profile import RobotSettings
from . import diffdrive, omni


KINDS: dict[str, Callable[[RobotSettings], Kinematics]] = {
    "diff-drive-arm": diffdrive.from_settings,
    "omni": omni.from_settings,
}
"""Each robot kind's name in profiles and the function that builds its kinematics from ``[robot]``."""


def kinematics_for(robot: RobotSettings) -> Kinematics:
    """The kinematics of the kind the profile names."""
    try:
        build = KINDS[robot.kind]
    except KeyError:
        raise MsliceError(f"[robot] kind '{robot.kind}' has no kinematics") from None
    return build(robot)
