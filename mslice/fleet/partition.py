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

Robots sharing an island print it in a serpentine: every pass (one loop's
arc) runs the other way round from the one before, all robots turning the
same way at once, so that each robot ends a layer where it starts the next
one and robots never meet head-on. Whole islands go to the robot for which
they add least to the longest work, travel included.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import shapely

from ..robot.kinematics import DiffDriveArm
from ..slicing.walls import LayerWalls, Loop

CORNER_TURN = math.radians(12.0)
"""A vertex turning by more than this is a corner: junctions keep away from it."""

GRID_STEP = 1.0
"""Spacing (mm) of the positions considered for junctions along an island's outer loop."""

PHASES = 720
"""Equal-time cut sets tried per island and layer."""

BALANCE_SLACK = 0.02
"""A junction set may be this much (share of a robot's time) less balanced than the best, to stay near the layer below."""

CROSSING_COST = 0.1
"""What robots crossing each other's way mid-pass cost a junction set, as a share of a robot's time: the waits
that part them."""

TimeProfile = Callable[[Loop], tuple[np.ndarray, np.ndarray]]
"""For a loop: distances along it from its seam (mm, non-decreasing) and the print time (s) reached at each."""


@dataclass(frozen=True, eq=False)
class Path:
    """A stretch of wall one robot prints in one go: a whole loop, or its arc of one.

    points : (n, 2) nozzle centre-line in print order (a closed loop does not repeat its first point).
    side : +1 when the base stands on the right of the direction of travel, -1 on the left.
    overlap : length (mm) at each open end that the neighbouring robot's arc prints too.
    """

    layer: int
    loop: Loop
    points: np.ndarray
    closed: bool
    side: float
    overlap: float = 0.0

    @property
    def length(self) -> float:
        pts = np.vstack([self.points, self.points[:1]]) if self.closed else self.points
        return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())

    @property
    def start(self) -> np.ndarray:
        return self.points[0]

    @property
    def end(self) -> np.ndarray:
        return self.points[0] if self.closed else self.points[-1]


def whole(loop: Loop) -> Path:
    """A loop printed whole, from its seam, the base outside the part (right of an outer loop, left of a hole)."""
    return Path(loop.layer, loop, loop.points, True, -1.0 if loop.hole else 1.0)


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
    longest_piece: float = 0.0
    """Print time (s) of the longest island given whole to one robot: no split makes the print shorter."""
    crossing: int = 0
    """Islands shared by three or more robots whose junctions, the best found, still have them cross each other's
    way mid-pass (see :func:`_apart`): waits must part them, if any can."""

    def overlap_by_layer(self) -> dict[int, float]:
        """Wall length (mm) printed twice at junctions, per layer index: declared extra material."""
        totals: dict[int, float] = {}
        for j in self.junctions:
            totals[j.layer] = totals.get(j.layer, 0.0) + j.overlap
        return totals


@dataclass(frozen=True)
class FleetShape:
    """What the partition needs to know about the robots and the junctions, in house units."""

    kinematics: DiffDriveArm
    safety: float
    overlap: float
    stagger: float
    corner_distance: float
    travel_speed: float
    dots: np.ndarray | None = None
    """Pattern dot centres in the robot frame (n, 2), which must not fall on another robot."""
    dot_radius: float = 0.0

    @property
    def spacing(self) -> float:
        """Least base-path length per robot sharing an island."""
        return 2.0 * (2.0 * self.kinematics.base_radius + self.safety)


def _closed(points: np.ndarray) -> np.ndarray:
    return np.vstack([points, points[:1]])


def _cumulative(points: np.ndarray, closed: bool) -> np.ndarray:
    pts = _closed(points) if closed else points
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])


def _at(points: np.ndarray, s) -> np.ndarray:
    """Points at distances ``s`` (taken modulo the length) along a closed loop."""
    pts = _closed(points)
    cum = _cumulative(points, True)
    s = np.mod(np.asarray(s, dtype=np.float64), cum[-1])
    return np.column_stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])])


def sub_path(points: np.ndarray, a: float, b: float) -> np.ndarray:
    """The stretch of a closed loop from distance ``a`` to ``b`` > ``a`` along it (wrapping round), vertices kept."""
    cum = _cumulative(points, True)
    length = cum[-1]
    laps = np.concatenate([cum[:-1] + k * length for k in range(-1, 3)])
    inner = laps[(laps > a + 1e-9) & (laps < b - 1e-9)]
    return _at(points, np.concatenate([[a], inner, [b]]))


def _turns(points: np.ndarray) -> np.ndarray:
    step = np.roll(points, -1, axis=0) - points
    heading = np.arctan2(step[:, 1], step[:, 0])
    return np.angle(np.exp(1j * (heading - np.roll(heading, 1))))


def _corner_distances(points: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Distance along a closed loop from each position ``s`` to its nearest corner (inf without corners)."""
    cum = _cumulative(points, True)
    length = cum[-1]
    corners = cum[:-1][np.abs(_turns(points)) > CORNER_TURN]
    if len(corners) == 0:
        return np.full(len(s), math.inf)
    gap = np.abs(np.mod(s[:, None] - corners[None, :] + 0.5 * length, length) - 0.5 * length)
    return gap.min(axis=1)


@dataclass(frozen=True, eq=False)
class _Projection:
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


def _project(loop: Loop, reference: Loop) -> _Projection:
    ring = shapely.linearrings(_closed(reference.points))
    length = shapely.length(ring)
    pts = _closed(loop.points)
    raw = shapely.line_locate_point(ring, shapely.points(pts))
    ref = raw[0] + np.concatenate([[0.0], np.cumsum(np.mod(np.diff(raw) + 0.5 * length, length) - 0.5 * length)])
    span = ref[-1] - ref[0]
    forward = span >= 0
    wraps = abs(abs(span) - length) < 0.25 * length
    return _Projection(loop, forward, ref, _cumulative(loop.points, True), wraps)


def _monotone(values: np.ndarray, forward: bool) -> np.ndarray:
    return np.maximum.accumulate(values) if forward else np.minimum.accumulate(values)


class _Island:
    """One island of a layer: its loops, its reference loop and its time along the reference."""

    def __init__(self, loops: Sequence[Loop], times: TimeProfile):
        self.loops = tuple(loops)
        outer = [l for l in loops if not l.hole] or list(loops)
        self.reference = max(outer, key=lambda l: (l.wall == min(o.wall for o in outer), l.length))
        self.length = self.reference.length
        self.projections = [_project(l, self.reference) for l in loops]
        self.profiles = [times(l) for l in loops]
        self.time = float(sum(t[-1] for _, t in self.profiles))
        count = max(16, int(math.ceil(self.length / GRID_STEP)))
        self.grid = np.linspace(0.0, self.length, count + 1)
        self.cumulative = self._cumulative_time()

    def _cumulative_time(self) -> np.ndarray:
        """Print time of all loops from reference distance 0 up to each grid position."""
        total = np.zeros(len(self.grid))
        for proj, (s, t) in zip(self.projections, self.profiles):
            spent = float(t[-1])
            if spent <= 0:
                continue
            ref = np.interp(s, proj.cum, _monotone(proj.ref, proj.forward))
            if not proj.forward:
                ref, t = ref[::-1], spent - t[::-1]
            if not proj.wraps:
                # A loop that does not go round counts where its middle is.
                total += spent * (self.grid >= np.mod(0.5 * (ref[0] + ref[-1]), self.length))
                continue
            g = ref[0] + np.mod(self.grid[:-1] - ref[0], self.length)
            at = np.interp(g, ref, t)
            part = at - at[0]
            part[part < -1e-9] += spent
            total[:-1] += part
            total[-1] += spent
        return np.maximum.accumulate(total)

    def time_between(self, a, b) -> np.ndarray:
        """Print time from reference distance a to b (cyclic)."""
        ca = np.interp(np.mod(a, self.length), self.grid, self.cumulative)
        cb = np.interp(np.mod(b, self.length), self.grid, self.cumulative)
        return np.mod(cb - ca, self.cumulative[-1]) if self.cumulative[-1] > 0 else np.zeros_like(ca)

    def admissible(self, corner_distance: float) -> np.ndarray:
        """Grid positions where a junction may go on every loop that goes round: away from corners."""
        positions = self.grid[:-1]
        ok = _corner_distances(self.reference.points, positions) >= corner_distance
        xy = _at(self.reference.points, positions)
        for proj in self.projections:
            if proj.loop is self.reference or not proj.wraps:
                continue
            ring = shapely.linearrings(_closed(proj.loop.points))
            s = shapely.line_locate_point(ring, shapely.points(xy))
            ok &= _corner_distances(proj.loop.points, s) >= corner_distance
        return ok


def _snap(targets: np.ndarray, positions: np.ndarray, length: float) -> np.ndarray:
    """Each target moved to the nearest of ``positions`` along a loop of ``length`` (cyclic)."""
    gap = np.abs(np.mod(targets[:, None] - positions[None, :] + 0.5 * length, length) - 0.5 * length)
    return positions[np.argmin(gap, axis=1)]


def _cyclic_gap(a: np.ndarray, b: np.ndarray, length: float) -> np.ndarray:
    return np.abs(np.mod(a - b + 0.5 * length, length) - 0.5 * length)


def choose_cuts(island: _Island, k: int, fleet: FleetShape, targets: np.ndarray | None) -> np.ndarray:
    """k junctions on the island's reference loop, in order round it, splitting its print time evenly.

    Of the equal-time sets (one per phase), each junction moved to the nearest
    admissible position, each costs its imbalance (longest share over the
    mean, less one) plus CROSSING_COST if its robots would come too close
    mid-pass (see :func:`_apart`). Of those within BALANCE_SLACK of the least
    cost, the one nearest ``targets`` (reference distances the junctions
    should be near) is taken, or the cheapest; the targets themselves, where
    they cost no more than that, so that the stagger is the configured one.
    """
    ok = island.admissible(fleet.corner_distance)
    positions = island.grid[:-1][ok]
    if len(positions) < k:
        positions = island.grid[:-1]
    total = island.cumulative[-1]
    share = total / k
    phases = np.linspace(0.0, share, PHASES, endpoint=False)
    wanted = phases[:, None] + share * np.arange(k)[None, :]
    cuts = np.interp(wanted, island.cumulative, island.grid)
    snapped = _snap(cuts.reshape(-1), positions, island.length).reshape(cuts.shape)
    snapped = np.sort(snapped, axis=1)
    cost = _costs(island, snapped, share, fleet)
    allowed = np.flatnonzero(cost <= cost.min() + BALANCE_SLACK)
    if targets is None or len(targets) != k:
        return snapped[allowed[int(np.argmin(cost[allowed]))]]
    exact = np.sort(_snap(np.asarray(targets, dtype=np.float64), positions, island.length))[None, :]
    if _costs(island, exact, share, fleet)[0] <= cost.min() + BALANCE_SLACK:
        return exact[0]
    near = np.array([_cyclic_gap(snapped[i][:, None], targets[None, :], island.length).min(axis=1).sum() for i in allowed])
    return snapped[allowed[int(np.argmin(near))]]


def _costs(island: _Island, cut_sets: np.ndarray, share: float, fleet: FleetShape) -> np.ndarray:
    """Each cut set's cost: its imbalance (longest sector over ``share``, less one; infinite where two cuts
    coincide) plus CROSSING_COST where its robots would cross each other's way."""
    shares = island.time_between(cut_sets, np.roll(cut_sets, -1, axis=1))
    distinct = np.all(_cyclic_gap(cut_sets, np.roll(cut_sets, -1, axis=1), island.length) > 1e-6, axis=1)
    imbalance = np.where(distinct, shares.max(axis=1) / max(share, 1e-12) - 1.0, math.inf)
    finite = np.flatnonzero(np.isfinite(imbalance))
    cost = np.full(len(imbalance), math.inf)
    cost[finite] = imbalance[finite] + np.where(_apart(island, cut_sets[finite], fleet), 0.0, CROSSING_COST)
    return cost


APART_SAMPLES = 200
"""Instants of a pass at which robots placed by the time profile are checked for separation."""


def _apart(island: _Island, cut_sets: np.ndarray, fleet: FleetShape) -> np.ndarray:
    """For each cut set: whether robots running their sectors together keep apart all pass long.

    Each robot is placed on the reference loop by the time profile, its base
    out at a right angle to the wall at full reach, heading along it; its
    shapes must keep the safety distance and its pattern dots stay off the
    others. A rough picture (corners are taken at the vertex, arms never
    turned), but robots that cross each other's way mid-pass show up.
    """
    kin = fleet.kinematics
    total = island.cumulative[-1]
    k = cut_sets.shape[1]
    tau = np.linspace(0.0, 1.0, APART_SAMPLES) * total / k
    side = -1.0 if island.reference.hole else 1.0
    start = np.interp(np.mod(cut_sets, island.length), island.grid, island.cumulative)
    poses = []
    for j in range(k):
        s = np.interp(np.mod(start[:, j, None] + tau[None, :], total), island.cumulative, island.grid).reshape(-1)
        nozzle = _at(island.reference.points, s)
        ahead = _at(island.reference.points, s + 1.0) - nozzle
        ahead /= np.maximum(np.linalg.norm(ahead, axis=1, keepdims=True), 1e-12)
        outward = side * np.column_stack([ahead[:, 1], -ahead[:, 0]])
        base = nozzle + kin.reach * outward
        heading = np.arctan2(ahead[:, 1], ahead[:, 0])
        poses.append((base[:, 0], base[:, 1], heading, np.arctan2(-outward[:, 1], -outward[:, 0]) - heading))
    least = np.full(len(cut_sets), math.inf)
    for a in range(k):
        for b in range(a + 1, k):
            gap = kin.gap(poses[a], poses[b]) - fleet.safety
            if fleet.dots is not None and len(fleet.dots):
                # A robot may drive its arc forwards or backwards, its pattern trailing behind or leading ahead.
                for one, other in ((poses[a], poses[b]), (poses[b], poses[a])):
                    turned = (one[0], one[1], one[2] + math.pi, one[3] - math.pi)
                    gap = np.minimum.reduce([gap, _dots_clear(one, other, fleet), _dots_clear(turned, other, fleet)])
            least = np.minimum(least, gap.reshape(len(cut_sets), len(tau)).min(axis=1))
    return least >= 0.0


def _dots_clear(one, other, fleet: FleetShape) -> np.ndarray:
    """How far robot ``one``'s pattern dots (their rims) stay off robot ``other``'s shape."""
    x, y, theta, _ = one
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    px = x[:, None] + c * fleet.dots[None, :, 0] - s * fleet.dots[None, :, 1]
    py = y[:, None] + s * fleet.dots[None, :, 0] + c * fleet.dots[None, :, 1]
    count = len(fleet.dots)
    pose = tuple(np.repeat(a, count) for a in other)
    d = fleet.kinematics.body_distance(np.column_stack([px.reshape(-1), py.reshape(-1)]), pose).reshape(-1, count)
    return d.min(axis=1) - fleet.dot_radius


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
    longest, crossing = 0.0, 0
    anchors: list[tuple[np.ndarray, int]] = []
    for position, lw in enumerate(walls):
        islands = _islands(lw, times)
        layer_work: list[list[Path]] = [[] for _ in range(robots)]
        shares = _robots_per_island(islands, robots, fleet, share or robots)
        free = set(range(robots))
        new_anchors = []
        for island, k in sorted(zip(islands, shares), key=lambda pair: -pair[0].time):
            if k < 2:
                continue
            crew = sorted(free, key=lambda r: _distance_to(here[r], island.reference))[:k]
            free -= set(crew)
            found = _targets(island, anchors, k, fleet.stagger if position % 2 else 0.0, fleet.spacing,
                             fleet.corner_distance)
            targets, moved = found if found is not None else (None, np.zeros(k))
            cuts = choose_cuts(island, k, fleet, targets)
            if k >= 3 and not _apart(island, cuts[None, :], fleet)[0]:
                crossing += 1
            new_anchors.append((_at(island.reference.points, cuts - _matching(cuts, targets, moved, island.length)), k))
            paths, meets = _sectors(island, cuts, crew, here, fleet.overlap)
            for r, rp in paths.items():
                layer_work[r].extend(rp)
                here[r] = rp[-1].end
            junctions.extend(Junction(lw.layer.index, float(x), float(y), fleet.overlap, pair) for x, y, pair in meets)
        whole_islands = [i for i, k in zip(islands, shares) if k < 2]
        longest = max([longest] + [i.time for i in whole_islands])
        _assign_whole(whole_islands, layer_work, here, times, fleet)
        anchors = new_anchors
        work.append(tuple(tuple(p) for p in layer_work))
    return Partition(robots, tuple(work), tuple(junctions), longest, crossing)


def _islands(lw: LayerWalls, times: TimeProfile) -> list[_Island]:
    groups: dict[int, list[Loop]] = {}
    for loop in lw.loops:
        groups.setdefault(loop.island, []).append(loop)
    return [_Island(loops, times) for _, loops in sorted(groups.items())]


def _distance_to(point: np.ndarray, loop: Loop) -> float:
    return float(shapely.distance(shapely.points(point), shapely.linearrings(_closed(loop.points))))


def _robots_per_island(islands: Sequence[_Island], robots: int, fleet: FleetShape, share: int) -> list[int]:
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


def _targets(island: _Island, anchors, k: int, stagger: float, near: float, corner_distance: float):
    """Where the layer below put this island's junctions (the nearest set of k within ``near``), each moved by
    ``stagger`` along the wall where that stays on its straight stretch (else the other way, else not at all).

    Returns the targets and the move of each, or None where the layer below had no such junctions.
    """
    best = None
    ring = shapely.linearrings(_closed(island.reference.points))
    for xy, count in anchors:
        if count != k:
            continue
        gap = float(shapely.distance(ring, shapely.points(xy)).max())
        if gap < near and (best is None or gap < best[0]):
            best = (gap, np.sort(shapely.line_locate_point(ring, shapely.points(xy))))
    if best is None:
        return None
    below = best[1]
    ok = island.admissible(corner_distance)
    step = island.length / (len(island.grid) - 1)

    def fits(s):
        return bool(ok[int(np.mod(s, island.length) / step) % len(ok)])

    moves = np.array([next((m for m in (stagger, -stagger) if fits(s + m)), 0.0) for s in below])
    return np.mod(below + moves, island.length), moves


def _matching(cuts: np.ndarray, targets: np.ndarray | None, moved: np.ndarray, length: float) -> np.ndarray:
    """The stagger move of the target nearest each cut (none without targets)."""
    if targets is None:
        return np.zeros(len(cuts))
    return moved[np.argmin(_cyclic_gap(cuts[:, None], targets[None, :], length), axis=1)]


def _sectors(island: _Island, cuts: np.ndarray, crew: Sequence[int], here, overlap: float):
    """Each crew robot's passes over its sector, and the junctions (x, y, (robot, robot)).

    Sector j runs from cut j to cut j + 1 round the reference. Robots take
    sectors in the order they stand round the island (so that none has to
    cross another's way to reach its own), all starting at the same end of
    theirs (the assignment with least total distance from where they are);
    passes then alternate direction.
    """
    k = len(cuts)
    ring = shapely.linearrings(_closed(island.reference.points))
    around = sorted(crew, key=lambda r: float(shapely.line_locate_point(ring, shapely.points(here[r]))))
    # Round from the robot nearest the island: of equally short assignments, the one that suits it is taken.
    crew = around[around.index(crew[0]):] + around[:around.index(crew[0])]
    ends = _at(island.reference.points, cuts)
    best = None
    for shift in range(k):
        for forward in (True, False):
            cost = 0.0
            for j, r in enumerate(crew):
                sector = (j + shift) % k
                start = ends[sector] if forward else ends[(sector + 1) % k]
                cost += float(np.linalg.norm(here[r] - start))
            if best is None or cost < best[0] - 1e-9:
                best = (cost, shift, forward)
    _, shift, forward = best
    owner = {(j + shift) % k: r for j, r in enumerate(crew)}
    paths = {r: [] for r in crew}
    meets = []
    for step, proj in enumerate(_pass_order(island, here[owner[0]])):
        direction = forward if step % 2 == 0 else not forward
        if not proj.wraps:
            paths[owner[_sector_of(island, cuts, proj)]].append(whole(proj.loop))
            continue
        for sector, r in owner.items():
            paths[r].append(_arc(proj, cuts[sector], cuts[(sector + 1) % k], island.length, direction, overlap))
        for j in range(k):
            x, y = _at(proj.loop.points, [_loop_distance(proj, cuts[j], island.length)])[0]
            meets.append((x, y, tuple(sorted((owner[(j - 1) % k] + 1, owner[j] + 1)))))
    return {r: p for r, p in paths.items() if p}, meets


def _sector_of(island: _Island, cuts: np.ndarray, proj: _Projection) -> int:
    middle = float(np.mod(0.5 * (proj.ref.min() + proj.ref.max()), island.length))
    return int(np.argmin(np.mod(middle - cuts, island.length)))


def _pass_order(island: _Island, start: np.ndarray) -> list[_Projection]:
    """The island's loops in the order its crew prints them: nearest to ``start`` first, then each nearest the last."""
    remaining = list(island.projections)
    rings = {id(p): shapely.linearrings(_closed(p.loop.points)) for p in remaining}
    here = shapely.points(start)
    order = []
    while remaining:
        nxt = min(remaining, key=lambda p: float(shapely.distance(here, rings[id(p)])))
        order.append(nxt)
        remaining.remove(nxt)
        here = rings[id(nxt)]
    return order


def _loop_distance(proj: _Projection, ref_s: float, length: float) -> float:
    """Distance along the projected loop (its own order) where it crosses reference distance ``ref_s``."""
    ref = _monotone(proj.ref, proj.forward)
    cum = proj.cum
    if not proj.forward:
        ref, cum = ref[::-1], cum[::-1]
    lo = ref[0]
    target = lo + np.mod(ref_s - lo, length)
    return float(np.interp(target, ref, cum))


def _arc(proj: _Projection, a: float, b: float, length: float, forward: bool, overlap: float) -> Path:
    """The loop's stretch between reference distances a and b, in the pass direction, half the overlap past each end."""
    loop = proj.loop
    total = proj.cum[-1]
    sa, sb = _loop_distance(proj, a, length), _loop_distance(proj, b, length)
    if not proj.forward:
        sa, sb = sb, sa
    if sb <= sa:
        sb += total
    half = 0.5 * overlap
    points = sub_path(loop.points, sa - half, sb + half)
    # The stretch runs along the loop's own direction; a pass against the reference's turn runs it backwards.
    along = proj.forward == forward
    if not along:
        points = points[::-1]
    side = (-1.0 if loop.hole else 1.0) * (1.0 if along else -1.0)
    return Path(loop.layer, loop, points, False, side, half)


def _assign_whole(islands, layer_work, here, times: TimeProfile, fleet: FleetShape) -> None:
    """Whole islands to robots, longest first, each to the robot it delays least (travel included)."""
    load = [sum(_path_time(p, times) for p in paths) for paths in layer_work]
    for island in sorted(islands, key=lambda i: -i.time):
        def finish(r):
            trip = _distance_to(here[r], island.reference) / fleet.travel_speed
            return load[r] + trip + island.time, trip
        r = min(range(len(layer_work)), key=lambda r: finish(r))
        load[r] = finish(r)[0]
        layer_work[r].extend(whole(l) for l in island.loops)
        here[r] = island.loops[-1].points[0]


def _path_time(path: Path, times: TimeProfile) -> float:
    s, t = times(path.loop)
    if path.closed:
        return float(t[-1])
    return float(t[-1]) * path.length / max(path.loop.length, 1e-9)
