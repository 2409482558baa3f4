"""What a replay of a plan draws: each robot's schedule thinned for display, its motion as runs of one kind, the
gaps between robots, and the plan's waits, junctions and checker summary.

A schedule holds 50 rows a second; a screen needs far fewer. Rows are kept
every ``step`` seconds, on both sides of every change of motion, layer or
extrusion, and wherever else the kept rows, joined by straight lines, would
put the base or the nozzle more than TOLERANCE from the schedule: every move
starts and ends where it does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..check import pair_gaps
from ..motion.kinematics import Kinematics
from ..motion.timing import Trajectory
from ..robot.identity import RobotId, fleet

STEP = 0.5
"""Seconds between the rows kept of a schedule for display (besides those at every change)."""

TOLERANCE = 0.5
"""mm the base and the nozzle drawn between kept rows may stray from the schedule."""

GAP_STEP = 1.0
"""Seconds between the samples of the gaps between robots that the replay plots."""


@dataclass(frozen=True, eq=False)
class RobotReplay:
    """One robot's schedule thinned for display.

    t (s); x, y (mm), theta, phi (rad): the base and arm; nozzle_x, nozzle_y, z (mm); feed (mm/s of filament);
    speed (mm/s, the nozzle over the floor); layer; motion (MoveKind codes); extruding (0/1). runs: (start, end,
    motion code) of every stretch of one motion kind at the schedule's full rate.
    """

    robot: RobotId
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    phi: np.ndarray
    nozzle_x: np.ndarray
    nozzle_y: np.ndarray
    z: np.ndarray
    feed: np.ndarray
    speed: np.ndarray
    layer: np.ndarray
    motion: np.ndarray
    extruding: np.ndarray
    runs: np.ndarray


@dataclass(frozen=True, eq=False)
class Replay:
    """Everything a replay of a plan shows, in plain arrays and numbers."""

    robots: tuple[RobotReplay, ...]
    makespan: float
    gap_t: np.ndarray
    gaps: dict[tuple[RobotId, RobotId], np.ndarray]
    """Least gap (mm) between the shapes of each pair of robots at gap_t."""
    safety: float
    base_radius: float
    reach: float
    arm_width: float
    pivot: tuple[float, float]
    dots: np.ndarray
    dot_size: float
    floor: np.ndarray
    """Each projector's image corners on the floor (tiles, 4, 2), mm."""


def kept_rows(traj: Trajectory, step: float = STEP, tolerance: float = TOLERANCE) -> np.ndarray:
    """Indices of the rows of ``traj`` a display keeps: one every ``step`` s, the first and last, both rows on
    either side of every change of motion, layer or extrusion, and more where the base or the nozzle, joined
    straight between kept rows, would stray more than ``tolerance`` mm from the schedule."""
    return thinned_rows(traj.t, (traj.x, traj.y, traj.nozzle_x, traj.nozzle_y),
                        (traj.motion, traj.layer, traj.extruding), step, tolerance)


def thinned_rows(t: np.ndarray, columns: Sequence[np.ndarray], changes: Sequence[np.ndarray], step: float = STEP,
                 tolerance: float = TOLERANCE) -> np.ndarray:
    """Indices of the rows at times ``t`` a display keeps: one every ``step`` s, the first and last, both rows on
    either side of every change of any of ``changes``, and more where any of ``columns`` (mm), joined straight
    between kept rows, would stray more than ``tolerance`` from its value."""
    n = len(t)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    change = np.flatnonzero(np.any([np.diff(c) != 0 for c in changes], axis=0)) if n > 1 else np.zeros(0, np.int64)
    rate = (n - 1) / t[-1] if n > 1 and t[-1] > 0 else 1.0
    every = max(1, int(round(step * rate)))
    keep = np.unique(np.concatenate([np.arange(0, n, every), [n - 1], change, change + 1]))
    while True:
        error = np.max([np.abs(np.interp(t, t[keep], c[keep]) - c) for c in columns], axis=0)
        bad = np.flatnonzero(error > tolerance)
        if len(bad) == 0:
            return keep
        # The worst row of each stretch between kept rows joins them, as Douglas and Peucker split a line.
        stretch = np.searchsorted(keep, bad, side="right")
        order = np.lexsort((error[bad], stretch))
        last = np.flatnonzero(np.diff(stretch[order], append=-1) != 0)
        keep = np.union1d(keep, bad[order][last])


@dataclass(frozen=True, eq=False)
class SimulatedReplay:
    """A robot's simulated run (``mslice simulate``) thinned for display: true base pose and nozzle, the nozzle's
    deviation from the wall (mm, NaN where not extruding), and the schedule's extrusion and layer."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    nozzle_x: np.ndarray
    nozzle_y: np.ndarray
    deviation: np.ndarray
    extruding: np.ndarray
    layer: np.ndarray


def simulated_replay(run: dict[str, np.ndarray], step: float = STEP) -> SimulatedReplay:
    """A simulated run's columns (as ``robotN.sim.csv`` holds them) thinned as a schedule is, the worst deviation of
    every stretch between kept rows kept with it."""
    rows = thinned_rows(run["t"], (run["x"], run["y"], run["nozzle_x"], run["nozzle_y"]),
                        (run["layer"], run["extruding"], run["state"]), step)
    deviation = np.nan_to_num(run["deviation"], nan=-1.0)
    worst = np.maximum.reduceat(deviation, rows) if len(rows) else deviation[:0]
    return SimulatedReplay(*(run[name][rows] for name in ("t", "x", "y", "theta", "nozzle_x", "nozzle_y")),
                           np.where(worst >= 0, worst, np.nan), run["extruding"][rows], run["layer"][rows])


def motion_runs(traj: Trajectory) -> np.ndarray:
    """(start, end, motion code) of each stretch of one motion kind, at the schedule's full rate."""
    if len(traj.t) == 0:
        return np.zeros((0, 3))
    cut = np.flatnonzero(np.diff(traj.motion) != 0) + 1
    starts = np.concatenate([[0], cut])
    ends = np.concatenate([cut, [len(traj.t) - 1]])
    return np.column_stack([traj.t[starts], traj.t[ends], traj.motion[starts]]).astype(np.float64)


def robot_replay(robot: RobotId, traj: Trajectory, step: float = STEP) -> RobotReplay:
    """``traj`` thinned for display, with the nozzle's speed over the floor."""
    rows = kept_rows(traj, step)
    dt = np.diff(traj.t)
    moved = np.hypot(np.diff(traj.nozzle_x), np.diff(traj.nozzle_y))
    speed = np.concatenate([[0.0], np.divide(moved, dt, out=np.zeros_like(moved), where=dt > 0)])
    return RobotReplay(robot, traj.t[rows], traj.x[rows], traj.y[rows], traj.theta[rows], traj.phi[rows],
                       traj.nozzle_x[rows], traj.nozzle_y[rows], traj.z[rows], traj.feed[rows], speed[rows],
                       traj.layer[rows], traj.motion[rows], traj.extruding[rows], motion_runs(traj))


def binned_least(t: np.ndarray, value: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """The least of ``value`` over each interval of ``grid`` (from each grid time to the next), so that no dip
    between the grid's samples is lost; an interval holding no sample takes the first one after it, and one past
    the last sample the last."""
    out = np.full(len(grid), np.inf)
    if len(t) == 0:
        return out
    starts = np.searchsorted(t, grid)
    inside = starts < len(t)
    # Where two grid times share a first sample, reduceat gives that sample: the value held there.
    out[inside] = np.minimum.reduceat(value, starts[inside])
    out[~inside] = value[-1]
    return out


def replay(trajectories: Sequence[Trajectory], kinematics: Kinematics, safety: float, dots: np.ndarray,
           dot_size: float, floor: np.ndarray, step: float = STEP) -> Replay:
    """The replay of a plan: every robot's thinned schedule and the gaps between every pair of robots."""
    makespan = max((float(t.t[-1]) for t in trajectories if len(t.t)), default=0.0)
    gap_t = np.arange(0.0, makespan + GAP_STEP, GAP_STEP)
    gaps = {}
    robots = fleet(len(trajectories))
    for a in robots:
        for b in robots[a + 1:]:
            t, gap = pair_gaps(trajectories[a], trajectories[b], kinematics)
            gaps[(a, b)] = binned_least(t, gap, gap_t)
    return Replay(tuple(robot_replay(r, traj, step) for r, traj in zip(robots, trajectories)), makespan, gap_t,
                  gaps, safety, kinematics.base_radius, kinematics.reach, kinematics.arm_width,
                  tuple(float(v) for v in kinematics.pivot), np.asarray(dots, dtype=np.float64), dot_size,
                  np.asarray(floor, dtype=np.float64))
