"""Islands of a layer as the partition sees them: loops seen from a reference loop, and print time along it.

An island is a connected part of a layer: its outer loops and hole loops.
Its outermost loop is the reference; every other loop is projected onto it
(by nearest points), so that one distance along the reference stands for a
place on every loop, and the print time of all loops up to that place is
tabulated on a grid: the partition cuts islands where that time splits
evenly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import shapely

from ..constants import SAME_TIME
from ..geometry import closed, cumulative, point_at, vertex_turns
from ..slicing.walls import LayerWalls, Loop


CORNER_TURN = math.radians(12.0)
"""A vertex turning by more than this is a corner: junctions keep away from it."""


GRID_STEP = 1.0
"""Spacing (mm) of the positions considered for junctions along an island's outer loop."""


PACE_SLACK = 0.35
"""A junction at full pace prints at most this much slower (s/mm) than its loop's fastest stretch: wide, because a
short edge between two corners prints slower than a long one from its stops alone and is still a good place; the
stretches a corner's turn is spread over print at a half or less."""


PACE_WINDOW = 10.0
"""Half the stretch (mm) over which a loop's pace at a place is measured."""


TimeProfile = Callable[[Loop], tuple[np.ndarray, np.ndarray]]
"""For a loop: distances along it from its seam (mm, non-decreasing) and the print time (s) reached at each."""


def corner_distances(points: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Distance along a closed loop from each position ``s`` to its nearest corner (inf without corners)."""
    cum = cumulative(points)
    length = cum[-1]
    corners = cum[:-1][np.abs(vertex_turns(points)) > CORNER_TURN]
    if len(corners) == 0:
        return np.full(len(s), math.inf)
    gap = np.abs(np.mod(s[:, None] - corners[None, :] + 0.5 * length, length) - 0.5 * length)
    return gap.min(axis=1)


@dataclass(frozen=True, eq=False)
class Projection:
    """A loop of an island seen from the island's reference loop."""

    loop: Loop
    forward: bool
    """Whether the loop runs the same way round as the reference."""
    ref: np.ndarray
    """Unwrapped reference distances at the loop's vertices (and its closing point), in the loop's own order."""
    cum: np.ndarray
    """The loop's own distances at the same points."""
    wraps: bool
    """Whether the loop goes all the way round the reference (so that every junction cuts it)."""


def project(loop: Loop, reference: Loop) -> Projection:
    ring = shapely.linearrings(closed(reference.points))
    length = shapely.length(ring)
    pts = closed(loop.points)
    raw = shapely.line_locate_point(ring, shapely.points(pts))
    ref = raw[0] + np.concatenate([[0.0], np.cumsum(np.mod(np.diff(raw) + 0.5 * length, length) - 0.5 * length)])
    span = ref[-1] - ref[0]
    forward = span >= 0
    wraps = abs(abs(span) - length) < 0.25 * length
    return Projection(loop, forward, ref, cumulative(loop.points), wraps)


def monotone(values: np.ndarray, forward: bool) -> np.ndarray:
    return np.maximum.accumulate(values) if forward else np.minimum.accumulate(values)


class Island:
    """One island of a layer: its loops, its reference loop and its time along the reference."""

    def __init__(self, loops: Sequence[Loop], times: TimeProfile):
        self.loops = tuple(loops)
        outer = [l for l in loops if not l.hole] or list(loops)
        self.reference = max(outer, key=lambda l: (l.wall == min(o.wall for o in outer), l.length))
        self.length = self.reference.length
        self.projections = [project(l, self.reference) for l in loops]
        self.profiles = [times(l) for l in loops]
        self.time = float(sum(t[-1] for _, t in self.profiles))
        count = max(16, int(math.ceil(self.length / GRID_STEP)))
        self.grid = np.linspace(0.0, self.length, count + 1)
        self.cumulative = self._time_table()
        self._admissible: dict[tuple[float, bool], np.ndarray] = {}

    def _time_table(self) -> np.ndarray:
        """Print time of all loops from reference distance 0 up to each grid position."""
        total = np.zeros(len(self.grid))
        for proj, (s, t) in zip(self.projections, self.profiles):
            spent = float(t[-1])
            if spent <= 0:
                continue
            ref = np.interp(s, proj.cum, monotone(proj.ref, proj.forward))
            if not proj.forward:
                ref, t = ref[::-1], spent - t[::-1]
            if not proj.wraps:
                # A loop that does not go round counts where its middle is.
                total += spent * (self.grid >= np.mod(0.5 * (ref[0] + ref[-1]), self.length))
                continue
            g = ref[0] + np.mod(self.grid[:-1] - ref[0], self.length)
            at = np.interp(g, ref, t)
            part = at - at[0]
            part[part < -SAME_TIME] += spent
            total[:-1] += part
            total[-1] += spent
        return np.maximum.accumulate(total)

    def time_between(self, a, b) -> np.ndarray:
        """Print time from reference distance a to b (cyclic)."""
        ca = np.interp(np.mod(a, self.length), self.grid, self.cumulative)
        cb = np.interp(np.mod(b, self.length), self.grid, self.cumulative)
        return np.mod(cb - ca, self.cumulative[-1]) if self.cumulative[-1] > 0 else np.zeros_like(ca)

    def admissible(self, corner_distance: float, full_pace: bool = False) -> np.ndarray:
        """Grid positions where a junction may go on every loop that goes round: away from corners; with
        ``full_pace``, also where every such loop prints within PACE_SLACK of its fastest and off the edges of
        inner corners (no corner's turn spread over the stretch, which a pass starting or ending there would have
        to make up standing). Worked out once per island for each question (the partition asks it often)."""
        key = (corner_distance, full_pace)
        if key not in self._admissible:
            self._admissible[key] = self._admissible_at(corner_distance, full_pace)
            self._admissible[key].flags.writeable = False
        return self._admissible[key]

    def _admissible_at(self, corner_distance: float, full_pace: bool) -> np.ndarray:
        positions = self.grid[:-1]
        xy = point_at(self.reference.points, positions)
        ok = np.ones(len(positions), dtype=bool)
        for proj, profile in zip(self.projections, self.profiles):
            if not proj.wraps:
                continue
            if proj.loop is self.reference:
                s = positions
            else:
                s = shapely.line_locate_point(shapely.linearrings(closed(proj.loop.points)), shapely.points(xy))
            ok &= corner_distances(proj.loop.points, s) >= corner_distance
            if full_pace:
                pace = _pace(profile, s, proj.loop.length)
                ok &= (pace <= (1.0 + PACE_SLACK) * np.percentile(pace, 5.0)) & ~_beside_inner_corner(proj.loop, s)
        return ok


def _beside_inner_corner(loop: Loop, s: np.ndarray) -> np.ndarray:
    """Whether each distance ``s`` along a closed loop lies on an edge that ends at a corner bulging away from the
    base (an outer loop's inner corner; the base prints from outside the part): along such an edge the arm blends
    towards the corner's bisector, and the base turns as it prints."""
    turns = vertex_turns(loop.points)
    inner = (-1.0 if loop.hole else 1.0) * turns < -CORNER_TURN
    cum = cumulative(loop.points)
    edge = np.clip(np.searchsorted(cum, np.mod(s, cum[-1]), side="right") - 1, 0, len(turns) - 1)
    return inner[edge] | inner[(edge + 1) % len(turns)]


def _pace(profile: tuple[np.ndarray, np.ndarray], s: np.ndarray, length: float) -> np.ndarray:
    """Print time per mm of a closed loop around each distance ``s`` along it, over 2 PACE_WINDOW."""
    along, t = profile
    total = float(t[-1])

    def at(u):
        u = np.asarray(u, dtype=np.float64)
        laps = np.floor(u / length)
        return np.interp(u - laps * length, along, t) + laps * total

    return (at(s + PACE_WINDOW) - at(s - PACE_WINDOW)) / (2.0 * PACE_WINDOW)


def islands_of(lw: LayerWalls, times: TimeProfile) -> list[Island]:
    groups: dict[int, list[Loop]] = {}
    for loop in lw.loops:
        groups.setdefault(loop.island, []).append(loop)
    return [Island(loops, times) for _, loops in sorted(groups.items())]


def distance_to(point: np.ndarray, loop: Loop) -> float:
    return float(shapely.distance(shapely.points(point), shapely.linearrings(closed(loop.points))))

