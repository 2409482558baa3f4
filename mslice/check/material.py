"""Invariants 2 and 8: no base comes near printed material, and no nozzle passes through it.

Material is what the schedules extrude, in pieces of up to PIECE samples,
each with when it was printed and how high it stands; a sample is measured
against the pieces that exist at its instant (the part of a piece still
being printed only up to that instant).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import shapely

from ..constants import CHECK_SLACK
from ..motion.timing import Trajectory
from ..robot.identity import RobotId
from .report import CheckParams, Collector


@dataclass(frozen=True, eq=False)
class Material:
    """Printed material as short pieces: geometry, when each piece started and finished, its top height."""

    pieces: np.ndarray
    first: np.ndarray
    last: np.ndarray
    top: np.ndarray
    tree: shapely.STRtree
    path: np.ndarray
    """(m, 2): the nozzle points of every piece, one piece after another."""
    times: np.ndarray
    """(m,): when the nozzle was at each of them."""
    heights: np.ndarray
    """(m,): how high the nozzle was there: the top of the bead it laid."""
    spans: np.ndarray
    """(pieces, 2): each piece's first point and the one past its last, in ``path``."""
    footprint: shapely.STRtree
    footprint_slack: float
    field: "Field"


@dataclass(frozen=True, eq=False)
class Field:
    """A lower bound of the distance to the footprint on a grid: at each node, its distance to the nearest cell
    centre less the footprint's slack. A point is at least its node's value, less how far it is from the node."""

    origin: np.ndarray
    step: float
    gap: np.ndarray

    def lower_bound(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """At most the distance from each point to the material ever printed."""
        rows, cols = self.gap.shape
        i = np.clip(np.rint((x - self.origin[0]) / self.step), 0, cols - 1).astype(np.int64)
        j = np.clip(np.rint((y - self.origin[1]) / self.step), 0, rows - 1).astype(np.int64)
        return self.gap[j, i] - np.hypot(x - (self.origin[0] + i * self.step), y - (self.origin[1] + j * self.step))


FIELD_NODES = 250_000
"""Most nodes of the distance field (its step grows for large prints)."""

FIELD_STEP = 5.0
"""mm. Finest step of the distance field."""

FIELD_MARGIN = 300.0
"""mm. How far the field reaches round the footprint (beyond, points fall back on its edge nodes)."""


FOOTPRINT_CELL = 0.25
"""mm. Grid of the material's footprint: every printed point snapped to the centre of its cell, so that walls
stacked layer on layer count once where only the distance in plan matters."""


PIECE = 100
"""Samples per material piece: coarse pieces first, exact sample segments where timing matters."""


def printed_material(trajectories: Sequence[Trajectory]) -> Material:
    """Everything the robots extrude, as pieces of nozzle path with when they were printed and how high."""
    paths, times, heights, spans, first, last, top = [], [], [], [], [], [], []
    cells, step, offset = [], 0.0, 0
    for traj in trajectories:
        extruding = traj.extruding.astype(bool)
        both = np.flatnonzero(extruding[1:] & extruding[:-1])
        if len(both) == 0:
            continue
        ends = np.zeros(len(traj.t), dtype=bool)
        ends[both] = ends[both + 1] = True
        cells.append(np.unique(_cell_keys(traj.nozzle_x[ends], traj.nozzle_y[ends])))
        step = max(step, float(np.hypot(np.diff(traj.nozzle_x)[both], np.diff(traj.nozzle_y)[both]).max()))
        # Runs of consecutive printed intervals, cut into pieces of at most PIECE intervals: a piece of n intervals
        # from sample s holds samples s to s + n.
        runs = np.concatenate([[0], np.flatnonzero(np.diff(both) != 1) + 1])
        lengths = np.diff(np.append(runs, len(both)))
        heads = np.flatnonzero((np.arange(len(both)) - np.repeat(runs, lengths)) % PIECE == 0)
        start = both[heads]
        count = np.diff(np.append(heads, len(both)))
        bounds = offset + np.concatenate([[0], np.cumsum(count + 1)])
        rows = np.arange(bounds[-1] - offset) + np.repeat(start - (bounds[:-1] - offset), count + 1)
        paths.append(np.column_stack([traj.nozzle_x[rows], traj.nozzle_y[rows]]))
        times.append(traj.t[rows])
        heights.append(traj.z[rows])
        spans.append(np.column_stack([bounds[:-1], bounds[1:]]))
        first.append(traj.t[start + 1])
        last.append(traj.t[start + count])
        top.append(np.maximum.reduceat(traj.z[rows], bounds[:-1] - offset))
        offset = int(bounds[-1])
    path = np.concatenate(paths) if paths else np.zeros((0, 2))
    span = np.concatenate(spans) if spans else np.zeros((0, 2), dtype=np.int64)
    pieces = shapely.linestrings(path, indices=np.repeat(np.arange(len(span)), span[:, 1] - span[:, 0])) \
        if len(span) else np.zeros(0, dtype=object)
    keys = np.unique(np.concatenate(cells)) if cells else np.zeros(0, dtype=np.int64)
    centres = (np.column_stack([keys >> 32, (keys & 0xFFFFFFFF) - 2**31]) + 0.5) * FOOTPRINT_CELL
    # A printed point lies within half a cell's diagonal of its centre, and a segment's every point within half its
    # length of an end.
    slack = FOOTPRINT_CELL / math.sqrt(2.0) + 0.5 * step
    footprint = shapely.STRtree(shapely.points(centres))
    joined = [np.concatenate(parts) if parts else np.zeros(0) for parts in (times, heights, first, last, top)]
    return Material(pieces, joined[2], joined[3], joined[4], shapely.STRtree(pieces), path, joined[0], joined[1], span,
                    footprint, slack, _field(footprint, centres, slack))


def _field(footprint: shapely.STRtree, centres: np.ndarray, slack: float) -> Field:
    if len(centres) == 0:
        return Field(np.zeros(2), 1.0, np.full((1, 1), math.inf))
    low, high = centres.min(axis=0) - FIELD_MARGIN, centres.max(axis=0) + FIELD_MARGIN
    size = high - low
    step = max(FIELD_STEP, math.sqrt(size[0] * size[1] / FIELD_NODES))
    cols, rows = (int(math.ceil(extent / step)) + 1 for extent in size)
    gx, gy = np.meshgrid(low[0] + step * np.arange(cols), low[1] + step * np.arange(rows))
    _, gap = footprint.query_nearest(shapely.points(gx.ravel(), gy.ravel()), return_distance=True, all_matches=False)
    return Field(low, step, gap.reshape(rows, cols) - slack)


def _cell_keys(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """One int64 per footprint cell: its column in the high half, its row (offset to be positive) in the low."""
    column = np.floor(x / FOOTPRINT_CELL).astype(np.int64)
    row = np.floor(y / FOOTPRINT_CELL).astype(np.int64) + 2**31
    return (column << 32) + row


def near_material(material: Material, x, y, t, distance):
    """Pairs (sample, piece) where the piece is within ``distance`` of the point and some of it exists at t."""
    if len(material.pieces) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0)
    points = shapely.points(x, y)
    sample, piece = material.tree.query(points, predicate="dwithin", distance=distance)
    exists = material.first[piece] <= t[sample]
    sample, piece = sample[exists], piece[exists]
    gap = shapely.distance(points[sample], material.pieces[piece])
    # Where the piece was still being printed, measure only to what was already there.
    partial = np.flatnonzero(material.last[piece] > t[sample])
    for k in partial:
        a, b = material.spans[piece[k]]
        xy, times = material.path[a:b], material.times[a:b]
        done = np.flatnonzero(times[1:] <= t[sample[k]])
        if len(done) == 0:
            gap[k] = math.inf
            continue
        upto = xy[: done[-1] + 2]
        gap[k] = shapely.distance(points[sample[k]], shapely.linestrings(upto))
    keep = gap <= distance
    return sample[keep], piece[keep], gap[keep]


def check_clearance(out: Collector, robot: RobotId, traj: Trajectory, material: Material, params: CheckParams) -> None:
    """Invariant 2: the base, grown by the clearance, keeps half a bead from material printed before that instant."""
    kin = params.kinematics
    need = kin.base_radius + kin.clearance + 0.5 * params.bead_width
    rows = np.flatnonzero(maybe_within(material, traj.x, traj.y, need))
    sample, _, gap = near_material(material, traj.x[rows], traj.y[rows], traj.t[rows], need - CHECK_SLACK)
    mask = np.zeros(len(traj.t), dtype=bool)
    excess = np.zeros(len(traj.t))
    mask[rows[sample]] = True
    np.maximum.at(excess, rows[sample], need - gap)
    out.add(2, robot, traj, mask, excess, "mm", "base (with clearance) closer to printed walls than allowed")


def maybe_within(material: Material, x, y, distance) -> np.ndarray:
    """Samples that may come within ``distance`` of material at some time, from the footprint of everything ever
    printed: the field's bound first, then the nearest cell of the points it leaves in doubt."""
    n = len(x)
    if len(material.pieces) == 0 or n == 0:
        return np.zeros(n, dtype=bool)
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    rows = np.flatnonzero(material.field.lower_bound(x, y) <= distance)
    within = np.zeros(n, dtype=bool)
    within[rows[_footprint_gap(material, x[rows], y[rows]) <= distance]] = True
    return within


def _footprint_gap(material: Material, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """At most the distance from each point to the nearest material ever printed (a lower bound, by the slack)."""
    if len(x) == 0:
        return np.zeros(0)
    (point, _), gap = material.footprint.query_nearest(shapely.points(x, y), return_distance=True, all_matches=False)
    nearest = np.full(len(x), math.inf)
    nearest[point] = gap
    return nearest - material.footprint_slack


def check_through(out: Collector, robot: RobotId, traj: Trajectory, material: Material, params: CheckParams) -> None:
    """Invariant 8: the nozzle never passes through printed material standing higher than its tip."""
    if len(material.pieces) == 0:
        return
    # Only samples below the highest material printed so far can be inside material: find those first.
    order = np.argsort(material.first, kind="stable")
    highest = np.maximum.accumulate(material.top[order])
    printed = np.searchsorted(material.first[order], traj.t, side="right")
    below = np.flatnonzero((printed > 0) & (traj.z < highest[np.maximum(printed - 1, 0)] - CHECK_SLACK))
    if len(below) == 0:
        return
    mask = np.zeros(len(traj.t), dtype=bool)
    excess = np.zeros(len(traj.t))
    # Samples by the lowest material top above them, each measured against only the material that high
    # (a nozzle below a stack of walls is over every layer of it, and only the top few matter).
    levels = np.unique(material.top)
    level = np.searchsorted(levels, traj.z[below] + CHECK_SLACK, side="right")
    for k in np.unique(level):
        rows = below[level == k]
        higher = np.flatnonzero((material.top >= levels[k]) & (material.first <= traj.t[rows].max()))
        if len(higher) == 0:
            continue
        sample, piece, _ = near_material(_subset(material, higher), traj.nozzle_x[rows], traj.nozzle_y[rows],
                                          traj.t[rows], 0.5 * params.bead_width)
        mask[rows[sample]] = True
        np.maximum.at(excess, rows[sample], material.top[higher[piece]] - traj.z[rows[sample]])
    out.add(8, robot, traj, mask, excess, "mm", "nozzle below the top of printed material it is over")


def _subset(material: Material, pieces: np.ndarray) -> Material:
    """The material of the given pieces only."""
    geometry = material.pieces[pieces]
    return Material(geometry, material.first[pieces], material.last[pieces], material.top[pieces],
                     shapely.STRtree(geometry), material.path, material.times, material.heights, material.spans[pieces],
                     material.footprint, material.footprint_slack, material.field)

