"""Invariant 5: filament feed is proportional to nozzle speed while extruding, zero on travel, and the total is the design's.

In overprint passes the feed is ``overprint_flow`` of a full bead's; lifts
may retract and prime. The total matches the design, plus the declared
overlaps at junctions, less the wall that sweeps and edge passes leave out.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..constants import CHECK_FLOOR, CHECK_SLACK, DIVISOR_FLOOR, FEED_SHARE, FEED_SLACK, FILAMENT_SHARE, TRAPEZOID_ALLOWANCE
from ..motion.move import MoveKind
from ..motion.timing import Trajectory
from ..robot.identity import RobotId
from ..slicing.bead import bead_area, filament_length, filament_per_mm
from ..slicing.walls import LayerWalls
from .path import left_out_filament
from .report import CheckParams, Collector


def check_feed(out: Collector, robot: RobotId, traj: Trajectory, walls: Sequence[LayerWalls], params: CheckParams) -> None:
    """Invariant 5, sample by sample: feed proportional to nozzle speed while extruding, none while travelling."""
    width = params.bead_width
    extruding = traj.extruding.astype(bool)
    top = max([lw.layer.index for lw in walls] + [int(traj.layer.max(initial=0))]) + 1
    per_layer = np.zeros(top + 1)
    for lw in walls:
        per_layer[lw.layer.index] = filament_per_mm(width, lw.layer.height, params.filament_diameter)
    k = per_layer[np.where(traj.layer >= 0, traj.layer, top)]
    # Overprint passes are declared extra material: a share of a bead, as the profile says.
    k = np.where(traj.motion == MoveKind.OVERPRINT, k * params.overprint_flow, k)
    if len(traj.t) >= 2:
        dt = np.diff(traj.t)
        nozzle_step = np.hypot(np.diff(traj.nozzle_x), np.diff(traj.nozzle_y))
        fed = 0.5 * (traj.feed[1:] + traj.feed[:-1]) * dt
        both = extruding[1:] & extruding[:-1]
        expected = k[1:] * nozzle_step
        if params.pressure_advance > 0:
            # The lead adds pressure_advance times the change of nozzle speed (central differences at the samples).
            speed = np.zeros(len(traj.t))
            speed[1:-1] = (nozzle_step[1:] + nozzle_step[:-1]) / np.maximum(dt[1:] + dt[:-1], DIVISOR_FLOOR)
            speed[~extruding] = 0.0
            expected = expected + k[1:] * params.pressure_advance * np.diff(speed)
        error = np.abs(fed - expected)
        # Trapezoids of feed against chords of the path differ by up to jerk * dt^3 / 12 (in nozzle mm).
        allowance = TRAPEZOID_ALLOWANCE * k[1:] * params.limits.max_jerk * dt**3 / 12.0
        allowance = allowance + k[1:] * params.pressure_advance * params.limits.max_jerk * dt**2
        bad = both & (error > FEED_SHARE * np.abs(expected) + allowance + FEED_SLACK)
        mask = np.zeros(len(traj.t), dtype=bool)
        mask[:-1] = bad
        excess = np.zeros(len(traj.t))
        excess[:-1] = error
        out.add(5, robot, traj, mask, excess, "mm of filament", "feed not proportional to nozzle speed")
    lift = traj.motion == MoveKind.LIFT
    stray = ~extruding & ~lift & (np.abs(traj.feed) > CHECK_FLOOR)
    out.add(5, robot, traj, stray, np.abs(traj.feed), "mm/s", "filament fed while not printing")


def check_total(out: Collector, trajectories: Sequence[Trajectory], walls: Sequence[LayerWalls],
                params: CheckParams) -> None:
    """Invariant 5 as a whole: the filament pushed is the design's, with the declared overlaps and left-out wall."""
    designed = design_filament(walls, params.bead_width, params.filament_diameter, params.overlap)
    designed -= sum(left_out_filament(traj, walls, params.bead_width, params.filament_diameter) for traj in trajectories)
    pushed = total_filament(trajectories)
    if abs(pushed - designed) > FILAMENT_SHARE * designed + CHECK_SLACK:
        last = trajectories[0]
        end = np.zeros(len(last.t), dtype=bool)
        end[-1] = True
        out.add(5, RobotId(0), last, end, abs(pushed - designed), "mm of filament",
                f"total filament {pushed:.1f} mm differs from the design's {designed:.1f} mm")


def design_filament(walls: Sequence[LayerWalls], bead_width: float, filament_diameter: float,
                    overlap: dict | None = None) -> float:
    """Filament length the walls need, by design, with ``overlap`` (mm of wall per layer index) printed twice."""
    extra = overlap or {}
    volume = sum((lw.length + extra.get(lw.layer.index, 0.0)) * bead_area(bead_width, lw.layer.height) for lw in walls)
    return filament_length(volume, filament_diameter)


def total_filament(trajectories: Sequence[Trajectory], motion: MoveKind | None = None) -> float:
    """Filament pushed while printing walls (or in the ``motion`` given: overprint passes, sweeps), by trapezoids."""
    total = 0.0
    declared = [MoveKind.OVERPRINT, MoveKind.SWEEP]
    for traj in trajectories:
        if len(traj.t) < 2:
            continue
        both = traj.extruding[1:].astype(bool) & traj.extruding[:-1].astype(bool)
        if motion is None:
            both &= ~np.isin(traj.motion[1:], declared) | ~np.isin(traj.motion[:-1], declared)
        else:
            both &= (traj.motion[1:] == motion) & (traj.motion[:-1] == motion)
        total += float((0.5 * (traj.feed[1:] + traj.feed[:-1]) * np.diff(traj.t))[both].sum())
    return total

