"""The differential-drive robot (``robot.kind = "diff-drive-arm"``): a base on two wheels that drives along its
heading or turns in place, never sideways, carrying the arm of :class:`~mslice.robot.shapes.DiscArm`."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..constants import STRAIGHT_TURN
from ..motion.heading import choose_heading
from ..motion.move import MoveKind
from ..motion.moves import PrintLine
from ..profile import RobotSettings
from .shapes import DiscArm, disc_arm_fields


@dataclass(frozen=True, kw_only=True)
class DiffDriveArm(DiscArm):
    """A differential-drive base with one revolute arm joint of fixed reach."""

    wheel_separation: float

    @property
    def drives(self) -> tuple[tuple[float, float, float], ...]:
        """The left and right wheels: v -+ half the separation times omega; neither moves the base sideways."""
        half = 0.5 * self.wheel_separation
        return ((1.0, 0.0, -half), (1.0, 0.0, half))

    def twist(self, rims: tuple[float, ...]) -> tuple[float, float, float]:
        """The left and right rims' mean is the speed along the heading; their difference over the separation, the
        turn rate."""
        left, right = rims
        return 0.5 * (left + right), 0.0, (right - left) / self.wheel_separation

    def heading(self, track: float, alpha: float, phi_preferred: float, current: float) -> float:
        """The base drives along its track, forwards or backwards: ``track`` + k pi, the arm angle near
        ``phi_preferred``, then the turn from ``current`` short."""
        return choose_heading(track, alpha, phi_preferred, current)

    def line(self, layer, start, direction, length, alpha0, alpha1, z, feed, theta, phi_preferred,
             kind=MoveKind.PRINT, by_end: bool = False) -> PrintLine:
        """A print line, its heading following the base's track, starting on the branch :meth:`heading` picks (or,
        ``by_end``, the one with the arm nearest ``phi_preferred`` over both its ends)."""
        line = PrintLine(layer=layer, start=start, direction=direction, length=length, alpha0=alpha0, alpha1=alpha1,
                         reach=self.reach, z=z, feed_per_mm=feed, theta_hint=theta, kind=kind)
        ends = line.state(np.array([0.0, length])).theta
        first = float(ends[0])
        best = (choose_heading(first, alpha0, phi_preferred, theta, alpha1, float(ends[1] - ends[0])) if by_end else
                self.heading(first, alpha0, phi_preferred, theta))
        return line if abs(best - first) < STRAIGHT_TURN else replace(line, theta_hint=best)

    def slide(self, layer, start, end, theta, phi, z) -> None:
        """A differential drive cannot move sideways: travel faces each leg."""
        return None


def from_settings(robot: RobotSettings) -> DiffDriveArm:
    """The differential-drive robot the profile's ``[robot]`` describes."""
    return DiffDriveArm(wheel_separation=robot.wheel_separation, **disc_arm_fields(robot))
