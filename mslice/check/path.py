"""Invariant 1: while extruding, the nozzle is on the designed wall path.

Within ``path_tolerance``, at the layer's height; and the schedule's nozzle
columns agree with its base pose and arm angle through the kinematics. A
fixed-arm ``sweep`` is declared off the path: it starts and ends on it, and
between, the base stands still and the arm holds its angle.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import shapely

from ..constants import CHECK_SLACK, FLOOR_GUARD, NOZZLE_AGREEMENT
from ..geometry import closed
from ..motion.move import MoveKind
from ..motion.timing import Trajectory
from ..robot.identity import RobotId
from ..slicing.bead import filament_per_mm
from ..slicing.walls import LayerWalls
from .report import CheckParams, Collector, mask, spread


def check_path(out: Collector, robot: RobotId, traj: Trajectory, walls: Sequence[LayerWalls], params: CheckParams) -> None:
    """Invariant 1: the nozzle columns agree with the kinematics, extruding happens on the wall path at the layer's
    height, and a fixed-arm sweep holds its base and arm still."""
    kin = params.kinematics
    nozzle = kin.nozzle(traj.x, traj.y, traj.theta, traj.phi)
    gap = np.hypot(nozzle[:, 0] - traj.nozzle_x, nozzle[:, 1] - traj.nozzle_y)
    out.add(1, robot, traj, gap > NOZZLE_AGREEMENT, gap, "mm", "nozzle columns disagree with base pose and arm angle")
    by_layer = {lw.layer.index: lw for lw in walls}
    extruding = traj.extruding.astype(bool)
    # Distance from the wall path, where it may be over the tolerance (0 where it is surely within).
    distance = np.zeros(len(traj.t))
    near_path: dict[bytes, object] = {}
    for layer in np.unique(traj.layer[extruding]):
        rows = np.flatnonzero(extruding & (traj.layer == layer))
        lw = by_layer.get(int(layer))
        if lw is None or not lw.loops:
            distance[rows] = math.inf
            continue
        # Layers of a prism repeat their loops: the band within the tolerance is made once per shape.
        key = b"".join(loop.points.tobytes() for loop in lw.loops)
        if key not in near_path:
            near_path[key] = _within(lw, params.path_tolerance)
        x, y = traj.nozzle_x[rows], traj.nozzle_y[rows]
        doubt = np.flatnonzero(~shapely.contains_xy(near_path[key], x, y))
        if len(doubt):
            tree = shapely.STRtree(_loop_segments(lw))
            _, d = tree.query_nearest(shapely.points(x[doubt], y[doubt]), return_distance=True, all_matches=False)
            distance[rows[doubt]] = d
        wrong_z = np.abs(traj.z[rows] - lw.layer.z) > CHECK_SLACK
        out.add(1, robot, traj, mask(len(traj.t), rows[wrong_z]), np.abs(traj.z - lw.layer.z), "mm",
                f"extruding at a height other than layer {int(layer)}'s")
    tol = params.path_tolerance
    declared = np.zeros(len(traj.t), dtype=bool)
    for first, last in sweep_runs(traj):
        declared[first + 1:last] = True
        rows = np.arange(first, last + 1)
        moved = np.maximum(np.hypot(traj.x[rows] - traj.x[first], traj.y[rows] - traj.y[first]),
                           kin.reach * np.abs(traj.phi[rows] - traj.phi[first]))
        out.add(1, robot, traj, mask(len(traj.t), rows[moved > tol]), spread(moved, rows, len(traj.t)), "mm",
                "a fixed-arm sweep whose base or arm moves")
    out.add(1, robot, traj, extruding & ~declared & (distance > tol), distance - tol, "mm",
            "extruding off the designed wall path")


def sweep_runs(traj: Trajectory) -> list[tuple[int, int]]:
    """First and last row of each run of ``sweep`` samples."""
    sweeping = np.concatenate([[False], traj.motion == MoveKind.SWEEP, [False]]).astype(np.int8)
    edges = np.diff(sweeping)
    return list(zip(np.flatnonzero(edges == 1).tolist(), (np.flatnonzero(edges == -1) - 1).tolist()))


def left_out_filament(traj: Trajectory, walls: Sequence[LayerWalls], bead_width: float, filament_diameter: float) -> float:
    """Filament the walls would have taken where the robot's sweeps round corners off.

    For each sweep, the wall between where it leaves the path and where it
    comes back, measured along the loop both ends lie on (the shorter way).
    """
    by_layer = {lw.layer.index: lw for lw in walls}
    total = 0.0
    for first, last in sweep_runs(traj):
        lw = by_layer.get(int(traj.layer[first]))
        if lw is None or not lw.loops:
            continue
        ends = shapely.points([traj.nozzle_x[first], traj.nozzle_x[last]], [traj.nozzle_y[first], traj.nozzle_y[last]])
        rings = [shapely.LinearRing(loop.points) for loop in lw.loops]
        ring = min(rings, key=lambda r: float(shapely.distance(ends, r).max()))
        along = np.abs(np.diff(shapely.line_locate_point(ring, ends)))[0]
        total += min(along, ring.length - along) * filament_per_mm(bead_width, lw.layer.height, filament_diameter)
    return total


def _within(lw: LayerWalls, tolerance: float):
    """The floor within ``tolerance`` of the layer's loops, from inside (the buffer's corners lie on its true
    curve, so a point in it is within the tolerance), prepared for point tests."""
    band = shapely.buffer(shapely.MultiLineString([closed(loop.points) for loop in lw.loops]),
                          tolerance * (1.0 - FLOOR_GUARD))
    shapely.prepare(band)
    return band


def _loop_segments(lw: LayerWalls) -> np.ndarray:
    """Every edge of the layer's loops as a shapely line."""
    pieces = []
    for loop in lw.loops:
        ring = closed(loop.points)
        pieces.append(np.stack([ring[:-1], ring[1:]], axis=1))
    return shapely.linestrings(np.concatenate(pieces))

