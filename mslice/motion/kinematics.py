"""What every robot kind answers: the protocol the planner, the timing, the checker, the pattern and the simulation
are written against.

A robot is a base carrying a revolute arm of fixed horizontal reach and a z
axis. Motion asks a robot these questions and nothing else; each kind is one
module of :mod:`mslice.robot`, named in its table of kinds.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .move import Move, MoveKind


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

    drives: tuple[tuple[float, float, float], ...]
    """Each drive (wheel) as its speed over the floor per unit of the base's twist (v forward, v_side to the left,
    omega): the limits hold these speeds. A twist component no drive makes is one the base cannot move in."""

    def twist(self, rims: tuple[float, ...]) -> tuple[float, float, float]:
        """The base's twist (v, v_side, omega) that its drives' rim speeds over the floor make, in the order of
        :attr:`drives`: the forward kinematics the simulated world moves the base by."""

    def heading(self, track: float, alpha: float, phi_preferred: float, current: float) -> float:
        """The heading (rad) for a robot whose base moves along ``track`` with the arm along ``alpha`` (world), coming
        from heading ``current``: the arm angle alpha - heading near ``phi_preferred`` where the kind must choose."""

    def line(self, layer: int, start, direction: float, length: float, alpha0: float, alpha1: float, z: float,
             feed: float, theta: float, phi_preferred: float, kind: MoveKind = MoveKind.PRINT,
             by_end: bool = False) -> Move:
        """The move that runs the nozzle straight from ``start`` along ``direction`` for ``length`` mm, the arm
        direction blending from ``alpha0`` to ``alpha1``, coming from heading ``theta``; ``by_end``: the heading
        chosen by the arm angle at both ends, not at the start only."""

    def slide(self, layer: int, start, end, theta: float, phi: float, z: float) -> Move | None:
        """A move that takes the base straight from ``start`` to ``end`` holding heading ``theta`` and arm angle
        ``phi`` (travel, nozzle lifted), or None where the kind can only drive along its heading."""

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


TWIST = ("v", "v_side", "omega")
"""The base's twist components, as :attr:`Kinematics.drives` orders them and the schedule names them."""


def drive_speeds(drives: tuple[tuple[float, float, float], ...], v, side, omega) -> np.ndarray:
    """Every drive's speed over the floor (drives, n) for twists (arrays of n): what the wheel limit holds."""
    twist = [np.asarray(a, dtype=np.float64) for a in (v, side, omega)]
    return np.array([rim(row, twist) for row in drives])


def rim(row: tuple[float, float, float], twist) -> float | np.ndarray:
    """One drive's speed for a twist (v, v_side, omega): its row's terms summed in order, those with no weight left
    out (so that a drive blind to a component gives exactly the speed it would without it)."""
    terms = [weight * value for weight, value in zip(row, twist) if weight]
    total = terms[0]
    for term in terms[1:]:
        total = total + term
    return total


def twist_columns(kin: Kinematics) -> tuple[str, ...]:
    """The twist components some drive of ``kin`` makes: the velocity columns of its schedule."""
    return tuple(name for k, name in enumerate(TWIST) if any(row[k] for row in kin.drives))
