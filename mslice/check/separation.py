"""Invariant 6: the shapes of any two robots (base disc, arm capsule) keep the safety distance at every instant.

A robot whose schedule has ended stays where it stopped.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..constants import CHECK_SLACK
from ..motion.timing import Trajectory
from ..robot.kinematics import DiffDriveArm
from .report import CheckParams, Collector


def _held(traj: Trajectory, n: int) -> dict[str, np.ndarray]:
    """Pose columns of ``traj`` over n samples of the shared clock, the last pose held after its end."""
    rows = np.minimum(np.arange(n), len(traj.t) - 1)
    return {name: getattr(traj, name)[rows] for name in ("x", "y", "theta", "phi")}


def pair_gaps(one: Trajectory, other: Trajectory, kinematics: DiffDriveArm) -> tuple[np.ndarray, np.ndarray]:
    """Times and gaps between two robots' shapes on the shared clock (a robot whose schedule ended stays put)."""
    n = max(len(one.t), len(other.t))
    a, b = _held(one, n), _held(other, n)
    poses = [tuple(p[k] for k in ("x", "y", "theta", "phi")) for p in (a, b)]
    return (one.t if len(one.t) >= len(other.t) else other.t), kinematics.gap(*poses)


def closest_approach(trajectories: Sequence[Trajectory], pairs: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]]
                     ) -> dict | None:
    """The least gap between any two robots' shapes over the whole plan: how much, when, where, which robots; from
    the :func:`pair_gaps` of every pair of robots (numbered from 1)."""
    best = None
    for (first, second), (t, gap) in sorted(pairs.items()):
        i = int(np.argmin(gap))
        if best is None or gap[i] < best["gap"]:
            held = _held(trajectories[first - 1], len(t))
            best = {"gap": round(float(gap[i]), 3), "t": round(float(t[i]), 3), "robots": [first, second],
                    "at": [round(float(held["x"][i]), 3), round(float(held["y"][i]), 3)]}
    return best


def check_separation(out: Collector, first: int, second: int, one: Trajectory, other: Trajectory,
                     params: CheckParams) -> None:
    """Invariant 6 for one pair of robots, sample by sample of the shared clock."""
    _, gap = pair_gaps(one, other, params.kinematics)
    shortfall = params.safety_distance - gap
    longer = one if len(one.t) >= len(other.t) else other
    rows = shortfall > CHECK_SLACK
    out.add(6, first, longer, rows, shortfall, "mm", f"robots {first} and {second} closer than the safety distance")

