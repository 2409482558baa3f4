"""Which blocks wait for which: layer order (a wall printed on another robot's wall of the layer below) and step
(robots sharing a loop go round it together)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Hashable, NamedTuple, Sequence

import numpy as np
import shapely

from ..constants import PRINTED_STEP
from .blocks import Block

START = ("start",)
"""What a robot's first block follows in :func:`step_order` (block -1 of every robot, ending at time 0)."""


class BlockRef(NamedTuple):
    """One robot's block: robot index and block index (-1: the start, at time 0)."""

    robot: int
    block: int


def resting_order(blocks: Sequence[Sequence[Block]], width: float) -> list[list[tuple[BlockRef, ...]]]:
    """For every robot's block, the blocks of other robots in the layer below whose wall it prints on.

    Returns ``rests[r][b]``: the blocks of other robots, one layer lower, that
    extrude within ``width`` of where block b of robot r extrudes. Block b may
    start only when they have ended: the junctions' overlaps (and islands that
    change hands) are the only places where one robot's layer rests on
    another's.
    """
    printed = [[_printed(b, width) for b in robot_blocks] for robot_blocks in blocks]
    by_layer: dict[int, list[BlockRef]] = {}
    for r, robot_blocks in enumerate(blocks):
        for b, block in enumerate(robot_blocks):
            if printed[r][b] is not None:
                by_layer.setdefault(block.position, []).append(BlockRef(r, b))
    rests: list[list[tuple[BlockRef, ...]]] = [[() for _ in robot_blocks] for robot_blocks in blocks]
    for position, mine in by_layer.items():
        below = by_layer.get(position - 1, [])
        if not below:
            continue
        tree = shapely.STRtree([printed[q][c] for q, c in below])
        for r, b in mine:
            hits = tree.query(printed[r][b], predicate="intersects")
            rests[r][b] = tuple(sorted(below[i] for i in hits if below[i].robot != r))
    return rests


@dataclass
class _Run:
    """Consecutive blocks of one robot on the same pass (``shared`` as :class:`Block` has it): first and last."""

    shared: Hashable
    first: int
    last: int


def step_order(blocks: Sequence[Sequence[Block]]) -> list[list[tuple[BlockRef, ...]]]:
    """For every robot's block that starts a pass over a shared loop, the other robots' blocks that end their
    previous pass, where that was the same pass as this robot's previous one (or, for its first pass, the other
    robots whose first pass it is too, block -1).

    Returns ``steps[r][b]`` like :func:`resting_order`: the blocks that end
    those robots' previous pass; block b of robot r keeps in step with those
    robots' next blocks (see :func:`mslice.fleet.schedule.schedule`).
    """
    runs = []
    for robot_blocks in blocks:
        # A robot's first pass follows the start (block -1, ending at time 0).
        mine = [_Run(START, -1, -1)]
        for b, block in enumerate(robot_blocks):
            if mine[-1].shared == block.shared:
                mine[-1].last = b
            else:
                mine.append(_Run(block.shared, b, b))
        runs.append(mine)
    follows: dict[tuple, list[BlockRef]] = {}
    for q, mine in enumerate(runs):
        for before, after in zip(mine, mine[1:]):
            if before.shared is not None and after.shared is not None:
                follows.setdefault((before.shared, after.shared), []).append(BlockRef(q, before.last))
    steps: list[list[tuple[BlockRef, ...]]] = [[() for _ in robot_blocks] for robot_blocks in blocks]
    for r, mine in enumerate(runs):
        for before, after in zip(mine, mine[1:]):
            if before.shared is not None and after.shared is not None:
                steps[r][after.first] = tuple(sorted(p for p in follows[(before.shared, after.shared)] if p.robot != r))
    return steps


def _printed(block: Block, width: float):
    """The floor a block's extruding moves cover, grown to ``width`` each side (None if it extrudes nothing)."""
    lines = []
    for move in block.moves:
        if not move.extruding or move.length <= 0:
            continue
        u = np.linspace(0.0, move.length, max(2, int(math.ceil(move.length / PRINTED_STEP)) + 1))
        s = move.state(u)
        lines.append(np.column_stack([s.nozzle_x, s.nozzle_y]))
    if not lines:
        return None
    return shapely.buffer(shapely.multilinestrings([shapely.linestrings(line) for line in lines]), width)
