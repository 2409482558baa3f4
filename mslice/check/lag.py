"""Invariants 6 and layer order when robots run late: a real robot lags its pattern, by a varying amount.

With every robot anywhere from 0 to ``lag`` seconds behind its schedule at
any moment, two robots may stand where their schedules put them at any two
times less than ``lag`` apart. So:

- **separation**: the shapes of two robots (base disc, arm capsule) keep
  ``fleet.safety_distance`` between any two of their samples less than
  ``lag`` apart on the clock (each held at its first pose before its start,
  at its last after its end);
- **layer order** (invariant 8 then): a bead one robot lays over another
  robot's bead of the layer below (within a bead's width in plan) is laid at
  least ``lag`` after it, so that the lower bead is there even when its robot
  runs that late (else that robot's nozzle would pass under the upper bead).

A robot's own beads keep their order whatever its lag.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import shapely

from ..constants import CHECK_SLACK, FLOOR_GUARD
from ..motion.timing import Trajectory
from ..robot.identity import RobotId, fleet
from .report import CheckParams, Collector
from .separation import held_poses


def check_lag(out: Collector, trajectories: Sequence[Trajectory], params: CheckParams, lag: float) -> None:
    """Separation and layer order with every robot up to ``lag`` s behind its schedule (see the module)."""
    robots = fleet(len(trajectories))
    for first in robots:
        for second in robots[first + 1:]:
            _separation(out, first, second, trajectories[first], trajectories[second], params, lag)
    for lower in robots:
        for upper in robots:
            if lower != upper:
                _layer_order(out, lower, upper, trajectories[lower], trajectories[upper], params, lag)


def _separation(out: Collector, first: RobotId, second: RobotId, one: Trajectory, other: Trajectory, params: CheckParams,
                lag: float) -> None:
    """The least gap between the two robots' shapes over every offset of their clocks within ``lag``, sample by
    sample of the longer schedule."""
    longer = one if len(one.t) >= len(other.t) else other
    rows = np.arange(len(longer.t))
    step = float(np.median(np.diff(longer.t))) if len(longer.t) > 1 else 1.0
    reach = int(np.ceil(lag / step - FLOOR_GUARD))
    kin = params.kinematics
    # Every point of a robot lies within ``body`` of its centre: centres farther apart than twice that and the
    # safety distance settle the pair without measuring the shapes.
    body = kin.body_radius
    far = params.safety_distance + 2.0 * body + CHECK_SLACK
    least = np.full(len(rows), np.inf)
    mine = held_poses(one, rows)
    for offset in range(-reach, reach + 1):
        theirs = held_poses(other, rows + offset)
        centres = np.hypot(mine[0] - theirs[0], mine[1] - theirs[1])
        gap = centres - 2.0 * body
        near = np.flatnonzero(centres < far)
        if len(near):
            gap[near] = kin.gap(tuple(v[near] for v in mine), tuple(v[near] for v in theirs))
        least = np.minimum(least, gap)
    shortfall = params.safety_distance - least
    out.add(6, first, longer, shortfall > CHECK_SLACK, shortfall, "mm",
            f"robots {first.number} and {second.number} closer than the safety distance when one runs up to {lag:g} s behind "
            "the other")


def _layer_order(out: Collector, lower: RobotId, upper: RobotId, below: Trajectory, above: Trajectory, params: CheckParams,
                 lag: float) -> None:
    """Robot ``upper``'s beads over robot ``lower``'s of the layer below, laid less than ``lag`` after them."""
    half = 0.5 * params.bead_width
    printed = np.flatnonzero(below.extruding[1:].astype(bool) & below.extruding[:-1].astype(bool))
    laying = np.flatnonzero(above.extruding.astype(bool) & (above.layer > 0))
    if len(printed) == 0 or len(laying) == 0:
        return
    segments = shapely.linestrings(np.stack([np.column_stack([below.nozzle_x[printed], below.nozzle_y[printed]]),
                                             np.column_stack([below.nozzle_x[printed + 1],
                                                              below.nozzle_y[printed + 1]])], axis=1))
    tree = shapely.STRtree(segments)
    points = shapely.points(above.nozzle_x[laying], above.nozzle_y[laying])
    sample, segment = tree.query(points, predicate="dwithin", distance=half)
    under = below.layer[printed[segment]] == above.layer[laying[sample]] - 1
    sample, segment = sample[under], segment[under]
    # When the lower bead was laid where the upper one passes: the later end of the lower segment, to spare.
    after = above.t[laying[sample]] - below.t[printed[segment] + 1]
    short = lag - after > CHECK_SLACK
    mask = np.zeros(len(above.t), dtype=bool)
    excess = np.zeros(len(above.t))
    mask[laying[sample[short]]] = True
    np.maximum.at(excess, laying[sample[short]], lag - after[short])
    # Were the lower robot that late, its nozzle would then pass under the bead laid over its own: invariant 8.
    out.add(8, upper, above, mask, excess, "s", f"{upper.name} lays a bead over {lower.name}'s of the layer below "
            f"less than {lag:g} s after it ({lower.name} up to {lag:g} s late would print under it)")
