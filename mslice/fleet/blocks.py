"""Every robot's moves, cut into blocks: the stretches the scheduler may delay as a whole.

Each robot prints its paths layer by layer, travelling between them through
free floor and going home while it has nothing to do; the moves of a path
are cut at its corners, where the nozzle rests on a vertex and the robot may
wait for another.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import Callable, Sequence

from ..motion.edgepass import PassLayer, edge_pass_moves, pass_groups
from ..motion.footprint import TRAVEL_MARGIN, Footprint
from ..motion.kinematics import Kinematics
from ..motion.loops import reach_and_print
from ..motion.move import Move, MoveKind, Pose, frozen_key, on_layer, pose_after
from ..motion.path import Path, PrintSettingsForMotion
from ..motion.travel import park_moves
from ..pool import map_in_order
from ..slicing.bead import bead_area
from ..slicing.walls import LayerWalls


@dataclass(frozen=True, eq=False)
class Block:
    """A stretch of one robot's moves the scheduler may delay as a whole (the robot waits at its start).

    A path's moves (the travel to it and its printing) are cut at its corners;
    a trip home is one block;
    ``position`` is the layer's place in the walls (-1: the final parking);
    ``opens_layer`` marks the robot's first block of that layer; ``shared``
    names the loop (layer position, index among the layer's loops) of a pass
    the robot shares with others, each printing an arc of it (None: a whole
    loop, or a trip).
    """

    position: int
    moves: tuple[Move, ...]
    opens_layer: bool = False
    shared: tuple[int, int] | None = None


def plan_moves(walls: Sequence[LayerWalls], work: Sequence[Sequence[Sequence[Path]]], kin: Kinematics,
               settings: PrintSettingsForMotion, homes: Sequence[Pose], jobs: int = 1,
               watch: Callable[[int, Block], None] | None = None) -> tuple[list[list[Block]], dict[int, float]]:
    """Every move of every robot, as blocks: per robot, per layer one per path, then parking at its home; and the
    wall (mm) that edge passes leave out, per layer index.

    ``work[k][r]`` are the paths robot r prints in the k-th layer. A robot
    with nothing to do in a layer goes home meanwhile (if it is not there).
    While printing, a base keeps clear of everything below and of the whole
    layer (any robot may have printed any of it by then); travel keeps clear
    of the same. With ``settings.edge_passes`` above 1, each run of that many
    layers with the same loops is printed loop by loop and edge by edge
    (:mod:`mslice.motion.edgepass`); the paths of its first layer stand for all.
    Robots are planned apart (none waits for another here), on up to ``jobs`` processes. ``watch(r, block)``
    (if given) sees each of robot r's blocks as soon as it is planned, and may raise to stop the planning there: a
    refusal the moves alone decide comes before the rest of them are planned.
    """
    planned = map_in_order(functools.partial(_robot_moves, walls, work, kin, settings, homes, watch),
                           list(range(len(homes))), jobs)
    left_out: dict[int, float] = {}
    for _, gaps in planned:
        for index, length in gaps.items():
            left_out[index] = left_out.get(index, 0.0) + length
    return [blocks for blocks, _ in planned], left_out


def _robot_moves(walls: Sequence[LayerWalls], work: Sequence[Sequence[Sequence[Path]]], kin: Kinematics,
                 settings: PrintSettingsForMotion, homes: Sequence[Pose], watch: Callable[[int, Block], None] | None,
                 r: int) -> tuple[list[Block], dict[int, float]]:
    """Robot r's blocks, and the wall its edge passes leave out per layer index (see :func:`plan_moves`)."""
    here, printed = homes[r], False
    blocks: list[Block] = []

    def add(block: Block) -> None:
        if watch is not None:
            watch(r, block)
        blocks.append(block)

    left_out: dict[int, float] = {}
    footprint = Footprint(settings.bead_width, kin.keep_out + TRAVEL_MARGIN, settings.dot_radius)
    repeats: dict[tuple, tuple] = {}  # each path's travel and printing, by what they depend on but the layer
    blocked = generation = None
    for group in pass_groups(walls, settings.edge_passes):
        for position in group:
            footprint.add(walls[position].loops)
        if footprint.blocked is not blocked:
            generation = position
        blocked, shade = footprint.blocked, footprint.shade
        position, lw = group[0], walls[group[0]]
        layers = [PassLayer(walls[q].layer.index, walls[q].layer.z,
                            bead_area(settings.bead_width, walls[q].layer.height) / settings.filament_area) for q in group]
        paths = work[position][r]
        if not paths:
            trip = park_moves(lw.layer.index, here, homes[r], blocked, kin, settings, shade)
            if trip:
                add(Block(position, tuple(trip), opens_layer=True))
                here = pose_after(trip[-1])
        for n, path in enumerate(paths):
            layer = lw.layer
            key = _repeat_key(path, layer, here, generation, printed)
            if key in repeats:
                z, travel, body = repeats[key]
                travel, body = ([on_layer(m, layer.index, layer.z - z) for m in moves] for moves in (travel, body))
            else:
                travel, body = reach_and_print(path, lw, here, blocked, kin, settings, printed, shade)
                repeats[key] = (layer.z, travel, body)
            if len(layers) > 1:
                body, gaps = edge_pass_moves(body, layers, settings.bead_width)
                for index, length in gaps.items():
                    left_out[index] = left_out.get(index, 0.0) + length
            shared = None if path.closed else (position, next(i for i, l in enumerate(lw.loops) if l is path.loop))
            for k, part in enumerate(_at_corners(travel + body)):
                add(Block(position, part, opens_layer=n == 0 and k == 0, shared=shared))
            here = pose_after(body[-1])
            printed = True
    park = park_moves(-1, here, homes[r], footprint.blocked, kin, settings, footprint.shade)
    if park:
        add(Block(-1, tuple(park)))
    return blocks, left_out


def _repeat_key(path: Path, layer, here: Pose, generation: int, printed: bool) -> tuple:
    """What travelling to ``path`` and printing it depend on but the layer's index and height: the whole path (every
    field but its layer), the robot's pose (its height from the layer's, to 1 nm), whether the layer is the first and
    how thick, the footprint (``generation``: the layer that last changed it) and whether the robot retracts on the
    way."""
    pose = dataclasses.replace(here, z=round(here.z - layer.z, 9))
    return (frozen_key(path, skip=("layer",)), layer.index == 0, layer.height, frozen_key(pose), generation, printed)


def _at_corners(moves: Sequence[Move]) -> list[tuple[Move, ...]]:
    """Moves cut before each corner move that follows printing: there the nozzle rests on a vertex, not
    extruding, and a robot may wait for another."""
    parts: list[list[Move]] = [[]]
    for move in moves:
        if parts[-1] and move.kind in (MoveKind.ARC, MoveKind.PIVOT) and parts[-1][-1].extruding:
            parts.append([])
        parts[-1].append(move)
    return [tuple(p) for p in parts]

