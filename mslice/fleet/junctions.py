"""Junctions: where the robots sharing an island cut it, so that each prints an equal share of its time.

Cuts are chosen on the island's reference loop at equal-time phases, each
moved to the nearest admissible place (a straight stretch at least
``corner_distance`` from any corner), and the sets are weighed by their
imbalance and by whether robots running their sectors together would cross
each other's way; from one layer to the next they stay near the layer
below's junctions, moved by the stagger.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from ..constants import APART_SAMPLES, DIVISOR_FLOOR, SHORTEST_PIECE
from ..geometry import closed, point_at
from ..motion.kinematics import Kinematics
from .islands import Island


PHASES = 720
"""Equal-time cut sets tried per island and layer."""


BALANCE_SLACK = 0.02
"""A junction set may be this much (share of a robot's time) less balanced than the best, to stay near the layer below."""


CROSSING_COST = 0.1
"""What robots crossing each other's way mid-pass cost a junction set, as a share of a robot's time: the waits
that part them."""


SKEWS = (0.01, -0.01, 0.02, -0.02, 0.03, -0.03, 0.05, -0.05, 0.08, -0.08)
"""Shares of a robot's time by which the first of two robots' sectors may be longer (the other's shorter), where
even the cheapest equal-time cut set costs a crossing. On a long thin loop two robots half a loop apart pass each
other on its two edges; started a little out of step, they pass where it is wide (the sword's guard), and the
few per cent of imbalance evens out, each robot printing both sectors in turn."""


SLOW_COST = 0.05
"""What a junction where its loops print slower than at full pace costs a junction set, as a share of a robot's
time: a corner's turn spread over that stretch, which the robots ending and starting a pass there make standing."""


@dataclass(frozen=True)
class FleetShape:
    """What the partition needs to know about the robots and the junctions, in house units."""

    kinematics: Kinematics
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


def snap(targets: np.ndarray, positions: np.ndarray, length: float) -> np.ndarray:
    """Each target moved to the nearest of ``positions`` (increasing, within one round) along a loop of ``length``
    (cyclic), the first of them where two are as near. Only the positions either side of a target can be nearest,
    so a few neighbours of its place in them are weighed, not all."""
    count = len(positions)
    place = np.searchsorted(positions, np.mod(targets, length))
    near = np.mod(place[:, None] + np.arange(-2, 2)[None, :], count)
    gap = cyclic_gap(targets[:, None], positions[near], length)
    best = gap.min(axis=1, keepdims=True)
    return positions[np.where(gap <= best, near, count).min(axis=1)]


def cyclic_gap(a: np.ndarray, b: np.ndarray, length: float) -> np.ndarray:
    return np.abs(np.mod(a - b + 0.5 * length, length) - 0.5 * length)


def choose_cuts(island: Island, k: int, fleet: FleetShape, targets: np.ndarray | None,
                memo: dict | None = None) -> np.ndarray:
    """k junctions on the island's reference loop, in order round it, splitting its print time evenly.

    Of the equal-time sets (one per phase), each junction moved to the nearest
    admissible position, each costs its imbalance (longest share over the
    mean, less one) plus CROSSING_COST if its robots would come too close
    mid-pass (see :func:`apart`) and SLOW_COST per junction at a slow
    stretch. For two robots, where even the cheapest costs a crossing, the
    sets skewed by SKEWS are weighed too. Of those within BALANCE_SLACK of the least
    cost, the one nearest ``targets`` (reference distances the junctions
    should be near) is taken, or the cheapest; the targets themselves, where
    they cost no more than that, so that the stagger is the configured one. ``memo``: costs of cut sets worked out
    before with this fleet, kept by the island's shape and time profile (the layers of a prism repeat them).
    """
    ok = island.admissible(fleet.corner_distance)
    positions = island.grid[:-1][ok]
    if len(positions) < k:
        positions = island.grid[:-1]
    total = island.cumulative[-1]
    share = total / k
    phases = np.linspace(0.0, share, PHASES, endpoint=False)
    wanted = phases[:, None] + share * np.arange(k)[None, :]
    memo = {} if memo is None else memo
    snapped, cost = _weighed(island, wanted, positions, share, fleet, memo)
    if k == 2 and cost.min() >= CROSSING_COST:
        skewed = [_weighed(island, wanted + share * np.array([0.0, skew]), positions, share, fleet, memo,
                           below=float(cost.min())) for skew in SKEWS]
        snapped = np.concatenate([snapped] + [found[0] for found in skewed])
        cost = np.concatenate([cost] + [found[1] for found in skewed])
    allowed = np.flatnonzero(cost <= cost.min() + BALANCE_SLACK)
    if targets is None or len(targets) != k:
        return snapped[allowed[int(np.argmin(cost[allowed]))]]
    exact = np.sort(snap(np.asarray(targets, dtype=np.float64), positions, island.length))[None, :]
    if _costs(island, exact, share, fleet)[0] <= cost.min() + BALANCE_SLACK:
        return exact[0]
    near = np.array([cyclic_gap(snapped[i][:, None], targets[None, :], island.length).min(axis=1).sum() for i in allowed])
    return snapped[allowed[int(np.argmin(near))]]


def _weighed(island: Island, wanted: np.ndarray, positions: np.ndarray, share: float, fleet: FleetShape,
             memo: dict, below: float = math.inf) -> tuple[np.ndarray, np.ndarray]:
    """The cut sets at print times ``wanted`` (sets by k), each cut moved to the nearest of ``positions``, and
    their costs (:func:`_costs`; kept in ``memo`` by the island and the sets)."""
    cuts = np.interp(np.mod(wanted, island.cumulative[-1]), island.cumulative, island.grid)
    snapped = np.sort(snap(cuts.reshape(-1), positions, island.length).reshape(cuts.shape), axis=1)
    key = (island.reference.points.tobytes(), island.reference.hole, island.cumulative.tobytes(), snapped.tobytes(),
           below)
    if key not in memo:
        memo[key] = _costs(island, snapped, share, fleet, below)
    return snapped, memo[key]


def _costs(island: Island, cut_sets: np.ndarray, share: float, fleet: FleetShape, below: float = math.inf) -> np.ndarray:
    """Each cut set's cost: its imbalance (longest sector over ``share``, less one; infinite where two cuts
    coincide) plus SLOW_COST per junction at a slow stretch, plus CROSSING_COST where its robots would cross each
    other's way. Sets that cost ``below`` or more before the crossing is weighed are not weighed further (infinite):
    whether robots cross is the dear part."""
    shares = island.time_between(cut_sets, np.roll(cut_sets, -1, axis=1))
    distinct = np.all(cyclic_gap(cut_sets, np.roll(cut_sets, -1, axis=1), island.length) > SHORTEST_PIECE, axis=1)
    imbalance = np.where(distinct, shares.max(axis=1) / max(share, DIVISOR_FLOOR) - 1.0, math.inf)
    finite = np.flatnonzero(np.isfinite(imbalance))
    slow = ~island.admissible(fleet.corner_distance, full_pace=True)
    step = island.length / (len(island.grid) - 1)
    at = np.rint(np.mod(cut_sets[finite], island.length) / step).astype(int) % len(slow)
    slowed = SLOW_COST * slow[at].sum(axis=1)
    weighed = imbalance[finite] + slowed < below
    chosen = finite[weighed]
    cost = np.full(len(imbalance), math.inf)
    if len(chosen):
        cost[chosen] = (imbalance[chosen] + np.where(apart(island, cut_sets[chosen], fleet), 0.0, CROSSING_COST)
                        + slowed[weighed])
    return cost


def apart(island: Island, cut_sets: np.ndarray, fleet: FleetShape) -> np.ndarray:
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
        nozzle = point_at(island.reference.points, s)
        ahead = point_at(island.reference.points, s + 1.0) - nozzle
        ahead /= np.maximum(np.linalg.norm(ahead, axis=1, keepdims=True), DIVISOR_FLOOR)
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
                    gap = np.minimum.reduce([gap, kin.dots_gap(one, other, fleet.dots, fleet.dot_radius),
                                            kin.dots_gap(turned, other, fleet.dots, fleet.dot_radius)])
            least = np.minimum(least, gap.reshape(len(cut_sets), len(tau)).min(axis=1))
    return least >= 0.0


def targets_below(island: Island, anchors, k: int, stagger: float, near: float, corner_distance: float):
    """Where the layer below put this island's junctions (the nearest set of k within ``near``), each moved by
    ``stagger`` along the wall where that stays on its straight stretch (else the other way, else not at all).

    Returns the targets and the move of each, or None where the layer below had no such junctions.
    """
    best = None
    ring = shapely.linearrings(closed(island.reference.points))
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


def matching(cuts: np.ndarray, targets: np.ndarray | None, moved: np.ndarray, length: float) -> np.ndarray:
    """The stagger move of the target nearest each cut (none without targets)."""
    if targets is None:
        return np.zeros(len(cuts))
    return moved[np.argmin(cyclic_gap(cuts[:, None], targets[None, :], length), axis=1)]

