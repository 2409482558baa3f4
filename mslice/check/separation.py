"""Invariant 6: the shapes of any two robots (base disc, arm capsule) keep the safety distance at every instant.

A robot whose schedule has ended stays where it stopped.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..constants import CHECK_SLACK
from ..motion.kinematics import Kinematics
from ..motion.timing import Trajectory
from ..robot.identity import RobotId
from .report import CheckParams, Collector


def held_poses(traj: Trajectory, rows: np.ndarray) -> tuple[np.ndarray, ...]:
    """The pose (x, y, theta, phi) of ``traj`` at samples ``rows`` of the shared clock: its first pose before its
    start, its last after its end."""
    rows = np.clip(rows, 0, len(traj.t) - 1)
    return traj.x[rows], traj.y[rows], traj.theta[rows], traj.phi[rows]


def pair_gaps(one: Trajectory, other: Trajectory, kinematics: Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """Times and gaps between two robots' shapes on the shared clock (a robot whose schedule ended stays put)."""
    rows = np.arange(max(len(one.t), len(other.t)))
    return (one.t if len(one.t) >= len(other.t) else other.t), kinematics.gap(held_poses(one, rows),
                                                                               held_poses(other, rows))


def closest_approach(trajectories: Sequence[Trajectory],
                     pairs: dict[tuple[RobotId, RobotId], tuple[np.ndarray, np.ndarray]]) -> dict | None:
    """The least gap between any two robots' shapes over the whole plan: how much, when, where, which robots (by
    number); from the :func:`pair_gaps` of every pair of robots."""
    best = None
    for (first, second), (t, gap) in sorted(pairs.items()):
        i = int(np.argmin(gap))
        if best is None or gap[i] < best["gap"]:
            x, y, _, _ = held_poses(trajectories[first], np.array([i]))
            best = {"gap": round(float(gap[i]), 3), "t": round(float(t[i]), 3), "robots": [first.number, second.number],
                    "at": [round(float(x[0]), 3), round(float(y[0]), 3)]}
    return best


def check_separation(out: Collector, first: RobotId, second: RobotId, one: Trajectory, other: Trajectory,
                     params: CheckParams) -> None:
    """Invariant 6 for one pair of robots, sample by sample of the shared clock."""
    _, gap = pair_gaps(one, other, params.kinematics)
    shortfall = params.safety_distance - gap
    longer = one if len(one.t) >= len(other.t) else other
    rows = shortfall > CHECK_SLACK
    out.add(6, first, longer, rows, shortfall, "mm", f"robots {first.number} and {second.number} closer than the safety distance")

