"""The holonomic robot (``robot.kind = "omni"``): a base on four mecanum wheels that moves in any direction whatever
its heading, carrying the arm of :class:`~mslice.robot.shapes.DiscArm`.

What that buys the planner: the base need not face the way it goes. Along a wall it holds the arm's angle and turns
only as the arm's direction does (at a corner bulging away from it, where the arm stays on the bisector, not at all:
no pivot), and on travel it slides each leg without turning to face it.

Wheel i at (+-l_x, +-l_y) with rollers at 45 deg drives its rim at v -+ v_side -+ (l_x + l_y) omega (the usual
mecanum kinematics, x forward, y left); those four speeds are what ``max_wheel_speed`` holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from ..geometry import nearest_branch
from ..motion.move import MoveKind, Rates, State
from ..motion.moves import arm_root, arm_tip, line_base_velocity, unit_vectors
from ..profile import RobotSettings
from .shapes import DiscArm, disc_arm_fields


@dataclass(frozen=True, kw_only=True)
class OmniArm(DiscArm):
    """A mecanum-wheeled base with one revolute arm joint of fixed reach."""

    wheel_separation: float
    """Distance between the left and right wheels (mm)."""
    wheel_base: float
    """Distance between the front and rear axles (mm)."""

    @property
    def drives(self) -> tuple[tuple[float, float, float], ...]:
        """Front left, front right, rear left, rear right: v -+ v_side -+ (l_x + l_y) omega."""
        lever = 0.5 * (self.wheel_separation + self.wheel_base)
        return ((1.0, -1.0, -lever), (1.0, 1.0, lever), (1.0, 1.0, -lever), (1.0, -1.0, lever))

    def twist(self, rims: tuple[float, ...]) -> tuple[float, float, float]:
        """The inverse of :attr:`drives`: the rims' mean forward, their diagonal difference sideways, left against
        right over the lever turning."""
        front_left, front_right, rear_left, rear_right = rims
        lever = 0.5 * (self.wheel_separation + self.wheel_base)
        return (0.25 * (front_left + front_right + rear_left + rear_right),
                0.25 * (-front_left + front_right + rear_left - rear_right),
                0.25 * (-front_left + front_right - rear_left + rear_right) / lever)

    def heading(self, track: float, alpha: float, phi_preferred: float, current: float) -> float:
        """Whatever the track: the heading that puts the arm at ``phi_preferred`` (across the heading, so that the
        pattern falls away from the wall), the turn from ``current`` short."""
        return nearest_branch(alpha - phi_preferred, current, 2 * math.pi)

    def line(self, layer, start, direction, length, alpha0, alpha1, z, feed, theta, phi_preferred,
             kind=MoveKind.PRINT, by_end: bool = False) -> "HeldLine":
        """A print line with the arm's angle held: the heading turns with the arm's direction, whatever the track
        (so that both ends have the arm at ``phi_preferred``, ``by_end`` or not)."""
        theta0 = self.heading(direction, alpha0, phi_preferred, theta)
        return HeldLine(layer=layer, start=np.asarray(start, dtype=np.float64), direction=direction, length=length,
                        alpha0=alpha0, alpha1=alpha1, reach=self.reach, z=z, feed_per_mm=feed, theta0=theta0, kind=kind)

    def slide(self, layer, start, end, theta, phi, z) -> "Slide":
        """The base slides straight from ``start`` to ``end``, heading and arm held."""
        start, end = np.asarray(start, dtype=np.float64), np.asarray(end, dtype=np.float64)
        step = end - start
        return Slide(layer, start, math.atan2(step[1], step[0]), float(np.hypot(*step)), theta, phi, self.reach, z)


def _twist(b: np.ndarray, theta) -> tuple[np.ndarray, np.ndarray]:
    """Base velocities (n, 2, world) as speed along the heading and to its left."""
    c, s = np.cos(theta), np.sin(theta)
    return b[:, 0] * c + b[:, 1] * s, b[:, 1] * c - b[:, 0] * s


@dataclass(frozen=True, eq=False)
class HeldLine:
    """Nozzle from ``start`` along ``direction`` for ``length`` mm, alpha from ``alpha0`` to ``alpha1``, the arm's
    angle held at alpha0 - theta0: the base turns rigidly with the arm and slides as the nozzle needs."""

    layer: int
    start: np.ndarray
    direction: float
    length: float
    alpha0: float
    alpha1: float
    reach: float
    z: float
    feed_per_mm: float
    theta0: float
    kind: MoveKind = MoveKind.PRINT
    extruding: bool = True

    unit: ClassVar[str] = "mm"
    in_place: ClassVar[bool] = False
    circle: ClassVar[None] = None

    @property
    def rates_vary(self) -> bool:
        """An arm blending from one direction to another turns the base as it goes."""
        return self.alpha0 != self.alpha1

    def _alpha(self, u: np.ndarray) -> np.ndarray:
        return self.alpha0 + (self.alpha1 - self.alpha0) * u / self.length

    def state(self, u) -> State:
        u = np.asarray(u, dtype=np.float64)
        nozzle = self.start[None, :] + u[:, None] * unit_vectors(self.direction)
        alpha = self._alpha(u)
        base = arm_root(nozzle, self.reach, alpha)
        n = len(u)
        return State(base[:, 0], base[:, 1], self.theta0 + alpha - self.alpha0, np.full(n, self.alpha0 - self.theta0),
                     np.full(n, float(self.z)), nozzle[:, 0], nozzle[:, 1])

    def rates(self, u) -> Rates:
        u = np.asarray(u, dtype=np.float64)
        n = len(u)
        rate = (self.alpha1 - self.alpha0) / self.length
        alpha = self._alpha(u)
        b = line_base_velocity(self.direction, self.reach, rate, alpha)
        v, side = _twist(b, self.theta0 + alpha - self.alpha0)
        return Rates(v, np.full(n, rate), np.zeros(n), np.zeros(n), np.ones(n), np.full(n, self.feed_per_mm), side)

    @property
    def end(self) -> np.ndarray:
        return self.start + self.length * np.array([math.cos(self.direction), math.sin(self.direction)])

    def split(self, at: float) -> tuple["HeldLine", "HeldLine"]:
        """The line cut ``at`` mm along it: the two lines that print it in turn."""
        alpha = float(self._alpha(np.array([at]))[0])
        start = self.start + at * np.array([math.cos(self.direction), math.sin(self.direction)])
        return (replace(self, length=at, alpha1=alpha),
                replace(self, start=start, length=self.length - at, alpha0=alpha, theta0=self.theta0 + alpha - self.alpha0))

    def reversed(self) -> "HeldLine":
        """The same line printed the other way, the base retracing its track, the arm as it was."""
        return replace(self, start=self.end, direction=self.direction + math.pi, alpha0=self.alpha1, alpha1=self.alpha0,
                       theta0=self.theta0 + self.alpha1 - self.alpha0)


@dataclass(frozen=True, eq=False)
class Slide:
    """The base slides straight from ``base`` along ``direction`` for ``distance`` mm, heading and arm held (travel,
    nozzle lifted)."""

    layer: int
    base: np.ndarray
    direction: float
    distance: float
    theta: float
    phi: float
    reach: float
    z: float
    kind: MoveKind = MoveKind.TRAVEL
    extruding: bool = False

    unit: ClassVar[str] = "mm"
    in_place: ClassVar[bool] = False
    circle: ClassVar[None] = None
    rates_vary: ClassVar[bool] = False

    @property
    def length(self) -> float:
        return self.distance

    def state(self, u) -> State:
        u = np.asarray(u, dtype=np.float64)
        n = len(u)
        base = self.base[None, :] + u[:, None] * unit_vectors(self.direction)
        nozzle = arm_tip(base, self.reach, np.full(n, self.theta + self.phi))
        return State(base[:, 0], base[:, 1], np.full(n, float(self.theta)), np.full(n, float(self.phi)),
                     np.full(n, float(self.z)), nozzle[:, 0], nozzle[:, 1])

    def rates(self, u) -> Rates:
        n = len(np.asarray(u))
        offset = self.direction - self.theta
        zero = np.zeros(n)
        return Rates(np.full(n, math.cos(offset)), zero, zero, zero, np.ones(n), zero, np.full(n, math.sin(offset)))


def from_settings(robot: RobotSettings) -> OmniArm:
    """The holonomic robot the profile's ``[robot]`` describes."""
    return OmniArm(wheel_separation=robot.wheel_separation, wheel_base=robot.wheel_base, **disc_arm_fields(robot))
