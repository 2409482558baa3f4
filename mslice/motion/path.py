"""What one robot prints in one go: a whole wall loop, or its arc of one, and the settings motion planning needs."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry import path_length
from ..slicing.walls import Loop


@dataclass(frozen=True, eq=False)
class Path:
    """A stretch of wall one robot prints in one go: a whole loop, or its arc of one.

    points : (n, 2) nozzle centre-line in print order (a closed loop does not repeat its first point).
    side : +1 when the base stands on the right of the direction of travel, -1 on the left.
    overlap : length (mm) at each open end that the neighbouring robot's arc prints too.
    """

    layer: int
    loop: Loop
    points: np.ndarray
    closed: bool
    side: float
    overlap: float = 0.0

    @property
    def length(self) -> float:
        return path_length(self.points, self.closed)

    @property
    def start(self) -> np.ndarray:
        return self.points[0]

    @property
    def end(self) -> np.ndarray:
        return self.points[0] if self.closed else self.points[-1]


def whole(loop: Loop) -> Path:
    """A loop printed whole, from its seam, the base outside the part (right of an outer loop, left of a hole)."""
    return Path(loop.layer, loop, loop.points, True, -1.0 if loop.hole else 1.0)


@dataclass(frozen=True)
class PrintSettingsForMotion:
    """What motion planning needs to know about the print, in house units."""

    bead_width: float
    filament_area: float
    z_hop: float
    retract_length: float
    arc_tolerance: float
    overprint_length: float = 0.0
    overprint_angle: float = math.pi
    overprint_flow: float = 0.0
    overprint_passes: int = 1
    overprint_skip: tuple = ()
    fixed_arm: bool = False
    edge_passes: int = 1
    image: object = None
    """Where on the floor a servo pattern dot's centre may go (the projected image, less a dot's radius); None: anywhere."""
    pattern_dots: tuple = ()
    """Centres of the robot's pattern dots in its own frame (x forward), mm."""
    camera_at: tuple = ()
    """Plan position (x, y) of the robot's camera in its own frame, mm; empty: the arm is not kept out of its sight."""
    dot_radius: float = 0.0
    """Radius (mm) of a pattern dot on the floor: travel keeps dots that far off printed material."""
    drive_speed: float = math.inf
    """Fastest base speed (mm/s), to weigh driving against turning when travel picks a way; inf: turning only."""
    turn_speed: float = math.inf
    """Fastest base turning rate (rad/s), likewise."""
