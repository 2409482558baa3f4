"""The shapes every robot kind here shares: a disc of a base carrying one revolute arm of fixed reach, the arm a
capsule from its joint to the nozzle. The checks between robots and against material measure these.

    nozzle = base + R(theta) @ pivot + reach * (cos(theta + phi), sin(theta + phi))
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..constants import SAME_POINT
from ..errors import MsliceError
from ..geometry import Segments, frame_to_floor, lengths, point_segment
from ..profile import RobotSettings


@dataclass(frozen=True)
class DiscArm:
    """A disc of a base with one revolute arm joint of fixed reach; a kind adds how its base moves."""

    base_radius: float
    clearance: float
    pivot: tuple[float, float]
    reach: float
    phi_min: float
    phi_max: float
    arm_width: float = 0.0

    def joint(self, x, y, theta) -> np.ndarray:
        """Arm joint positions (n, 2) for base poses (arrays of n)."""
        x, y = (np.asarray(a, dtype=np.float64).reshape(-1) for a in (x, y))
        if self.pivot == (0.0, 0.0):
            return np.column_stack([x, y])
        return frame_to_floor(x, y, theta, [self.pivot])[:, 0]

    def nozzle(self, x, y, theta, phi) -> np.ndarray:
        """Nozzle positions (n, 2) for base poses and arm angles (arrays of n)."""
        return np.column_stack(self.arm_ends(x, y, theta, phi)[2:])

    def arm_ends(self, x, y, theta, phi) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The arm joint's x and y and the nozzle's, each an array of n, for base poses and arm angles."""
        x, y, theta, phi = (np.asarray(a, dtype=np.float64).reshape(-1) for a in (x, y, theta, phi))
        if self.pivot == (0.0, 0.0):
            jx, jy = x, y
        else:
            joint = frame_to_floor(x, y, theta, [self.pivot])[:, 0]
            jx, jy = joint[:, 0], joint[:, 1]
        alpha = theta + phi
        return jx, jy, jx + self.reach * np.cos(alpha), jy + self.reach * np.sin(alpha)

    def base_for(self, nozzle, alpha) -> np.ndarray:
        """Base centres (n, 2) that put the nozzle at ``nozzle`` with the arm pointing along ``alpha`` (world, rad).

        Only defined when the arm joint is on the base's rotation centre: that is
        what lets the base turn in place while the arm keeps the nozzle still.
        """
        nozzle = np.asarray(nozzle, dtype=np.float64).reshape(-1, 2)
        alpha = np.asarray(alpha, dtype=np.float64).reshape(-1)
        return nozzle - self.reach * np.column_stack([np.cos(alpha), np.sin(alpha)])

    def arm_segments(self, x, y, theta, phi) -> tuple[np.ndarray, np.ndarray]:
        """The arm as a segment from its joint to the nozzle, for each pose: two (n, 2) arrays.

        With the base a disc of ``base_radius`` around (x, y), the arm a capsule
        of half ``arm_width`` around this segment, these are the robot's shapes
        for checks between robots.
        """
        jx, jy, nx, ny = self.arm_ends(x, y, theta, phi)
        return np.column_stack([jx, jy]), np.column_stack([nx, ny])

    @property
    def body_radius(self) -> float:
        """How far from its base centre any point of the robot's shapes (base disc, arm capsule) may be."""
        return max(self.base_radius, math.hypot(*self.pivot) + self.reach + 0.5 * self.arm_width)

    @property
    def keep_out(self) -> float:
        """Least distance from the base centre to any printed material's edge."""
        return self.base_radius + self.clearance

    def gap(self, one, other) -> np.ndarray:
        """Least distance between two robots' shapes (base disc, arm capsule) for poses (x, y, theta, phi) each."""
        xa, ya, xb, yb = (np.asarray(v, dtype=np.float64).reshape(-1) for v in (one[0], one[1], other[0], other[1]))
        return self.gap_of_arms(xa, ya, self.arm_ends(*one), xb, yb, self.arm_ends(*other))

    def gap_of_arms(self, xa, ya, ends_a, xb, yb, ends_b) -> np.ndarray:
        """:meth:`gap` from the base centres and the :meth:`arm_ends` worked out before (each measured once where
        many pairs share a pose)."""
        arm_a, arm_b = Segments(*ends_a), Segments(*ends_b)
        base, arm = self.base_radius, 0.5 * self.arm_width
        joint_a, joint_b = arm_b.distance(arm_a.ax, arm_a.ay), arm_a.distance(arm_b.ax, arm_b.ay)
        # With the joint on the base's centre, a centre's distance to the other arm is its joint's.
        centred = self.pivot == (0.0, 0.0)
        centre_a = joint_a if centred else arm_b.distance(xa, ya)
        centre_b = joint_b if centred else arm_a.distance(xb, yb)
        arms = np.minimum.reduce([joint_a, arm_b.distance(arm_a.bx, arm_a.by), joint_b, arm_a.distance(arm_b.bx, arm_b.by)])
        dx, dy = xa - xb, ya - yb
        return np.minimum.reduce([
            np.sqrt(dx * dx + dy * dy) - 2 * base,
            centre_a - base - arm,
            centre_b - base - arm,
            np.where(arm_a.crossed_by(arm_b), 0.0, arms) - 2 * arm,
        ])

    def body_distance(self, points, pose) -> np.ndarray:
        """Distance from each point (n, 2) to the robot's shape at the matching pose (x, y, theta, phi); inside:
        negative."""
        joint, nozzle = self.arm_segments(*pose)
        centre = np.column_stack(pose[:2])
        return np.minimum(lengths(points - centre) - self.base_radius,
                          point_segment(points, joint, nozzle) - 0.5 * self.arm_width)

    def dots_gap(self, one, other, dots: np.ndarray, dot_radius: float) -> np.ndarray:
        """How far robot ``one``'s pattern dots (discs of ``dot_radius`` at ``dots`` (k, 2) in its frame) stay off
        robot ``other``'s shape, pose by pose: the least over the dots; negative where one covers it. The same
        numbers as :func:`~mslice.geometry.frame_to_floor` and :meth:`body_distance` dot by dot, computed on
        (dots, poses) arrays: each pose's arm is measured once, not once per dot."""
        x, y, theta = (np.asarray(a, dtype=np.float64).reshape(-1) for a in one[:3])
        dots = np.asarray(dots, dtype=np.float64)
        dx, dy = dots[:, :1], dots[:, 1:]
        c, s = np.cos(theta), np.sin(theta)
        px = x + c * dx - s * dy
        py = y + s * dx + c * dy
        bx = px - np.asarray(other[0], dtype=np.float64).reshape(-1)
        by = py - np.asarray(other[1], dtype=np.float64).reshape(-1)
        arm = Segments(*self.arm_ends(*other))
        gap = np.minimum(np.sqrt(bx * bx + by * by) - self.base_radius, arm.distance(px, py) - 0.5 * self.arm_width)
        return gap.min(axis=0) - dot_radius



def disc_arm_fields(robot: RobotSettings) -> dict:
    """The :class:`DiscArm` fields the profile's ``[robot]`` gives, for a kind's builder."""
    if math.hypot(*robot.arm_pivot) > SAME_POINT:
        raise MsliceError(
            f"[robot] arm_pivot {list(robot.arm_pivot)}: rotation compensation needs the arm joint on the base's "
            "rotation centre ([0, 0]); an offset arm is not supported yet"
        )
    return dict(base_radius=robot.base_radius, clearance=robot.clearance, pivot=tuple(robot.arm_pivot),
                reach=robot.arm_reach, phi_min=robot.phi_min, phi_max=robot.phi_max, arm_width=robot.arm_width)
