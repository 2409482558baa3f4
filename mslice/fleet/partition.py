"""Partition each layer's walls between several robots.

An island (a connected part of a layer: its outer loops and hole loops) goes
whole to one robot, or, where it is large, is cut into sectors of about
equal print time, one per robot sharing it. The cuts (junctions) are chosen
on the island's outermost loop and carried to its other loops by nearest
points; they sit on straight stretches at least ``corner_distance`` from any
corner, each robot's arc runs half the overlap past them, and from one layer
to the next they move by the stagger (alternately there and back), so that
no vertical seam forms. Print time is not length: corners cost the base long
turns, so the split uses a time profile of every loop (time against distance
along it) that the caller measures with the real motion planner.

Robots sharing an island chase each other round it: every pass (one loop's
arc) runs the same way round, and a robot that ends its arc of one loop runs
on into the next robot's arc of the next, so that no robot turns back between
passes (a half turn costs a minute) and robots never meet head-on; each
prints every sector in turn, so their work evens out over the layers. Whole
islands go to the robot for which they add least to the longest work, travel
included.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import shapely

from ..constants import SAME_POINT
from ..geometry import closed, point_at, sub_path
from ..motion.path import Path, whole
from ..slicing.walls import LayerWalls
from .islands import Island, Projection, TimeProfile, distance_to, islands_of, monotone
from .junctions import FleetShape, apart, choose_cuts, matching, targets_below


@dataclass(frozen=True)
class Junction:
    """Where two robots' arcs of a loop meet: both print ``overlap`` mm of wall around (x, y)."""

    layer: int
    x: float
    y: float
    overlap: float
    robots: tuple[int, int]


@dataclass(frozen=True, eq=False)
class Partition:
    """Every robot's paths, layer by layer, and the junctions between them.

    work[k][r] : the paths robot r + 1 prints in the k-th layer of the walls, in order.
    """

    robots: int
    work: tuple[tuple[tuple[Path, ...], ...], ...]
    junctions: tuple[Junction, ...]
    crossing: int = 0
    """Islands shared by three or more robots whose junctions, the best found, still have them meet as they chase
    each other round (see :func:`mslice.fleet.junctions.apart`): such a partition is not scheduled."""

    def overlap_by_layer(self) -> dict[int, float]:
        """Wall length (mm) printed twice at junctions, per layer index: declared extra material."""
        totals: dict[int, float] = {}
        for j in self.junctions:
            totals[j.layer] = totals.get(j.layer, 0.0) + j.overlap
        return totals


def partition(walls: Sequence[LayerWalls], robots: int, times: TimeProfile, fleet: FleetShape | None,
              starts: Sequence[np.ndarray], share: int | None = None) -> Partition:
    """Split every layer's loops between ``robots`` robots, whose nozzles start at ``starts``.

    ``share``: at most this many robots on one island (default: as many as fit).
    One robot prints every loop whole, in the slicer's order.
    """
    if robots == 1:
        return Partition(1, tuple(((tuple(whole(l) for l in lw.loops)),) for lw in walls), ())
    here = [np.asarray(p, dtype=np.float64) for p in starts]
    work, junctions = [], []
    crossing = 0
    anchors: list[tuple[np.ndarray, int]] = []
    costs: dict = {}
    for position, lw in enumerate(walls):
        islands = islands_of(lw, times)
        layer_work: list[list[Path]] = [[] for _ in range(robots)]
        shares = _robots_per_island(islands, robots, fleet, share or robots)
        free = set(range(robots))
        new_anchors = []
        for island, k in sorted(zip(islands, shares), key=lambda pair: -pair[0].time):
            if k < 2:
                continue
            crew = sorted(free, key=lambda r: distance_to(here[r], island.reference))[:k]
            free -= set(crew)
            found = targets_below(island, anchors, k, fleet.stagger if position % 2 else 0.0, fleet.spacing,
                             fleet.corner_distance)
            targets, moved = found if found is not None else (None, np.zeros(k))
            cuts = choose_cuts(island, k, fleet, targets, costs)
            if k >= 3 and not apart(island, cuts[None, :], fleet)[0]:
                crossing += 1
            new_anchors.append((point_at(island.reference.points, cuts - matching(cuts, targets, moved, island.length)), k))
            paths, meets = _sectors(island, cuts, crew, here, fleet.overlap)
            for r, rp in paths.items():
                layer_work[r].extend(rp)
                here[r] = rp[-1].end
            junctions.extend(Junction(lw.layer.index, float(x), float(y), fleet.overlap, pair) for x, y, pair in meets)
        whole_islands = [i for i, k in zip(islands, shares) if k < 2]
        _assign_whole(whole_islands, layer_work, here, times, fleet)
        anchors = new_anchors
        work.append(tuple(tuple(p) for p in layer_work))
    return Partition(robots, tuple(work), tuple(junctions), crossing)


def _robots_per_island(islands: Sequence[Island], robots: int, fleet: FleetShape, share: int) -> list[int]:
    """How many robots share each island: more where an island alone outlasts a fair share of the layer."""
    shares = [1] * len(islands)
    if not islands:
        return shares
    fair = sum(i.time for i in islands) / robots
    spare = robots - len(islands)
    # Robots sharing an island need room: a base's width of wall each, and space along the bases' path.
    width = 2 * fleet.kinematics.base_radius + fleet.safety
    most = [max(1, min(share, int(i.length // width), int((i.length + 2 * math.pi * fleet.kinematics.reach) // fleet.spacing)))
            for i in islands]
    while spare > 0:
        options = [j for j in range(len(islands)) if shares[j] < most[j]]
        if not options:
            break
        j = max(options, key=lambda j: islands[j].time / shares[j])
        if islands[j].time / shares[j] <= fair * 1.05:
            break
        shares[j] += 1
        spare -= 1
    return [k if k >= 2 else 1 for k in shares]


def _sectors(island: Island, cuts: np.ndarray, crew: Sequence[int], here, overlap: float):
    """Each crew robot's passes over the island, and the junctions (x, y, (robot, robot)).

    Sector j runs from cut j to cut j + 1 round the reference, and every pass
    runs that way. Robots take sectors in the order they stand round the
    island (so that none has to cross another's way to reach its own), the
    assignment with least total distance from where they are to their
    sectors' starts; on each next loop each robot takes the sector after its
    last, where its last arc ended.
    """
    k = len(cuts)
    ring = shapely.linearrings(closed(island.reference.points))
    around = sorted(crew, key=lambda r: float(shapely.line_locate_point(ring, shapely.points(here[r]))))
    # Round from the robot nearest the island: of equally short assignments, the one that suits it is taken.
    crew = around[around.index(crew[0]):] + around[:around.index(crew[0])]
    ends = point_at(island.reference.points, cuts)
    best = None
    for shift in range(k):
        cost = sum(float(np.linalg.norm(here[r] - ends[(j + shift) % k])) for j, r in enumerate(crew))
        if best is None or cost < best[0] - SAME_POINT:
            best = (cost, shift)
    owner = {(j + best[1]) % k: r for j, r in enumerate(crew)}
    paths = {r: [] for r in crew}
    meets = []
    turn = 0
    for proj in _pass_order(island, here[owner[0]]):
        held = {(sector + turn) % k: r for sector, r in owner.items()}
        if not proj.wraps:
            paths[held[_sector_of(island, cuts, proj)]].append(whole(proj.loop))
            continue
        for sector, r in held.items():
            paths[r].append(_arc(proj, cuts[sector], cuts[(sector + 1) % k], island.length, overlap))
        for j in range(k):
            x, y = point_at(proj.loop.points, [_loop_distance(proj, cuts[j], island.length)])[0]
            meets.append((x, y, tuple(sorted((held[(j - 1) % k] + 1, held[j] + 1)))))
        turn += 1
    return {r: p for r, p in paths.items() if p}, meets


def _sector_of(island: Island, cuts: np.ndarray, proj: Projection) -> int:
    middle = float(np.mod(0.5 * (proj.ref.min() + proj.ref.max()), island.length))
    return int(np.argmin(np.mod(middle - cuts, island.length)))


def _pass_order(island: Island, start: np.ndarray) -> list[Projection]:
    """The island's loops in the order its crew prints them: nearest to ``start`` first, then each nearest the last."""
    remaining = list(island.projections)
    rings = {id(p): shapely.linearrings(closed(p.loop.points)) for p in remaining}
    here = shapely.points(start)
    order = []
    while remaining:
        nxt = min(remaining, key=lambda p: float(shapely.distance(here, rings[id(p)])))
        order.append(nxt)
        remaining.remove(nxt)
        here = rings[id(nxt)]
    return order


def _loop_distance(proj: Projection, ref_s: float, length: float) -> float:
    """Distance along the projected loop (its own order) where it crosses reference distance ``ref_s``."""
    ref = monotone(proj.ref, proj.forward)
    cum = proj.cum
    if not proj.forward:
        ref, cum = ref[::-1], cum[::-1]
    lo = ref[0]
    target = lo + np.mod(ref_s - lo, length)
    return float(np.interp(target, ref, cum))


def _arc(proj: Projection, a: float, b: float, length: float, overlap: float) -> Path:
    """The loop's stretch between reference distances a and b, the reference's way round, half the overlap past each
    end."""
    loop = proj.loop
    total = proj.cum[-1]
    sa, sb = _loop_distance(proj, a, length), _loop_distance(proj, b, length)
    if not proj.forward:
        sa, sb = sb, sa
    if sb <= sa:
        sb += total
    half = 0.5 * overlap
    points = sub_path(loop.points, sa - half, sb + half)
    # The stretch runs along the loop's own direction; a loop that turns against the reference's runs it backwards.
    if not proj.forward:
        points = points[::-1]
    side = (-1.0 if loop.hole else 1.0) * (1.0 if proj.forward else -1.0)
    return Path(loop.layer, loop, points, False, side, half)


def _assign_whole(islands, layer_work, here, times: TimeProfile, fleet: FleetShape) -> None:
    """Whole islands to robots, longest first, each to the robot it delays least (travel included)."""
    load = [sum(_path_time(p, times) for p in paths) for paths in layer_work]
    for island in sorted(islands, key=lambda i: -i.time):
        def finish(r):
            trip = distance_to(here[r], island.reference) / fleet.travel_speed
            return load[r] + trip + island.time, trip
        r = min(range(len(layer_work)), key=lambda r: finish(r))
        load[r] = finish(r)[0]
        layer_work[r].extend(whole(l) for l in island.loops)
        here[r] = island.loops[-1].points[0]


def _path_time(path: Path, times: TimeProfile) -> float:
    s, t = times(path.loop)
    if path.closed:
        return float(t[-1])
    return float(t[-1]) * path.length / max(path.loop.length, SAME_POINT)

