"""Edge passes: each edge of a loop printed back and forth over several layers before the base turns to the next.

The reference prototype printed every edge "front and back three times"
before turning, so that the slow corner moves come once per group of layers
instead of once per layer. Given the moves that print a loop on the group's
first layer (runs of printing moves, joined by corner moves where the nozzle
stands on a vertex), each run is printed on the first layer, then backwards
on the next (the base drives in reverse with the arm on the same side, no
turning round), forwards on the one after, and so on; the nozzle steps up a
layer between passes, and after the last it comes back to the run's end on
the first layer for the corner move and the next run.

The next edge then starts on the first layer beside the taller edge left
behind, so the nozzle must not pass through it (invariant 8): every pass
above the first layer stops ``gap`` short of the vertex it shares with the
next edge, and, where the loop's last edge comes back to the first, starts
``gap`` after the loop's start. The gap is 0.75 bead widths, more where the
corner is sharper than a right angle, so that the nozzle on the next edge
passes more than half a bead from the end left behind, while the next
edge's bead still closes the joint. Those gaps are wall left out, declared
per layer.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..constants import SAME_POINT, SHORTEST_PIECE
from ..errors import MsliceError
from ..geometry import wrap_angle
from ..slicing.walls import LayerWalls, Loop
from .move import Move, MoveKind
from .moves import Lift

GAP = 0.75
"""Wall left out (bead widths) at the joint end of an edge's passes above a group's first layer, at a right angle."""

GAP_SINE_FLOOR = 1e-3
"""Least sine of the corner angle the gap is divided by: an edge that doubles back on itself leaves out at most a
thousand times GAP, and the edge-length check refuses it."""


@dataclass(frozen=True)
class PassLayer:
    """A layer of a group as its passes need it: index, nozzle height (mm), filament per mm of wall."""

    index: int
    z: float
    feed: float


def edge_pass_moves(body: Sequence[Move], layers: Sequence[PassLayer], bead_width: float) -> tuple[list[Move], dict[int, float]]:
    """The moves that print a loop on every layer of ``layers`` edge by edge, and the wall (mm) left out per layer.

    ``body`` prints the loop once, on ``layers[0]``, from its first point
    round to it again, with print lines and arcs only (no overprint passes or
    sweeps, which are not repeated); ``len(layers)`` must be odd, so that an
    edge's last pass ends at the vertex where the next edge starts.
    """
    lead = list(itertools.takewhile(lambda m: not m.extruding, body))
    runs, corners = _runs(body[len(lead):])
    closes = len(runs) > 1
    ends = [_tangents(run) for run in runs]
    gaps_after = [_gap(ends[i][1], ends[i + 1][0], bead_width) for i in range(len(runs) - 1)] + [0.0]
    gap_before = _gap(ends[-1][1], ends[0][0], bead_width) if closes else 0.0
    moves: list[Move] = lead
    left_out: dict[int, float] = {}
    base, top = layers[0], layers[-1]
    for i, run in enumerate(runs):
        head, tail = (gap_before if i == 0 else 0.0), gaps_after[i]
        length = sum(m.length for m in run)
        if head + tail >= length - SHORTEST_PIECE:
            x, y = _nozzle(run[0], 0.0)
            raise MsliceError(
                f"layer {base.index} at ({x:.1f}, {y:.1f}) mm: edge passes need the {length:.2f} mm edge from there to "
                f"be longer than the {head + tail:.2f} mm left out where it meets its neighbours; "
                "set print.edge_passes = 1 for this part"
            )
        _, middle, after = _cut(run, head, tail)
        moves += run
        for j, layer in enumerate(layers[1:], start=1):
            moves.append(_lift(moves[-1], layer.index, layers[j - 1].z, layer.z))
            if j == 1:
                moves += [_as_travel(m, layer) for m in _reversed(after)]
            moves += [_on(m, layer) for m in (_reversed(middle) if j % 2 else middle)]
            left_out[layer.index] = left_out.get(layer.index, 0.0) + head + tail
        if i < len(runs) - 1:
            if len(layers) > 1:
                moves += [_as_travel(m, top) for m in after]
                moves.append(_lift(moves[-1], base.index, top.z, base.z))
            moves += corners[i]
    return moves, left_out


def _runs(body: Sequence[Move]) -> tuple[list[list[Move]], list[list[Move]]]:
    """The printing runs of a loop's moves (which start printing), and the corner moves after each (the last run's:
    none)."""
    runs: list[list[Move]] = []
    corners: list[list[Move]] = []
    for move in body:
        if move.extruding:
            if not runs or corners[-1]:
                runs.append([])
                corners.append([])
            runs[-1].append(move)
        else:
            corners[-1].append(move)
    return runs, corners


def _nozzle(move: Move, u: float) -> np.ndarray:
    s = move.state(np.array([u]))
    return np.array([s.nozzle_x[0], s.nozzle_y[0]])


def _tangents(run: Sequence[Move]) -> tuple[float, float]:
    """Directions (rad) of the nozzle's path where the run starts and where it ends."""
    first, last = run[0], run[-1]
    step = min(0.01, 0.5 * first.length)
    a = _nozzle(first, step) - _nozzle(first, 0.0)
    step = min(0.01, 0.5 * last.length)
    b = _nozzle(last, last.length) - _nozzle(last, last.length - step)
    return math.atan2(a[1], a[0]), math.atan2(b[1], b[0])


def _gap(arriving: float, leaving: float, bead_width: float) -> float:
    """Wall left out at the end of the passes that arrive along ``arriving`` at a vertex the next edge leaves along
    ``leaving``: the nozzle on the next edge stays more than half a bead from where they end."""
    turn = abs(wrap_angle(leaving - arriving))
    # Past a right angle the next edge runs back beside this one: the gap grows as it closes in.
    return GAP * bead_width / (max(math.sin(turn), GAP_SINE_FLOOR) if turn > math.pi / 2 else 1.0)


def _cut(run: Sequence[Move], head: float, tail: float) -> tuple[list[Move], list[Move], list[Move]]:
    """The run as its first ``head`` mm, the middle, and its last ``tail`` mm."""
    first, rest = _split(run, head)
    middle, last = _split(rest, sum(m.length for m in rest) - tail)
    return first, middle, last


def _split(run: Sequence[Move], at: float) -> tuple[list[Move], list[Move]]:
    """The run's moves up to ``at`` mm along it, and from there on."""
    before: list[Move] = []
    after: list[Move] = []
    done = 0.0
    for move in run:
        if done + move.length <= at + SAME_POINT:
            before.append(move)
        elif done >= at - SAME_POINT:
            after.append(move)
        else:
            one, two = move.split(at - done)
            before.append(one)
            after.append(two)
        done += move.length
    return before, after


def _reversed(run: Sequence[Move]) -> list[Move]:
    """The same stretch of wall the other way: the base retraces its track in reverse, the arm as it was."""
    return [move.reversed() for move in reversed(run)]


def _on(move: Move, layer: PassLayer) -> Move:
    return dataclasses.replace(move, layer=layer.index, z=layer.z, feed_per_mm=layer.feed)


def _as_travel(move: Move, layer: PassLayer) -> Move:
    """The nozzle along the same stretch of wall without printing, at the layer's height."""
    return dataclasses.replace(move, layer=layer.index, z=layer.z, feed_per_mm=0.0, kind=MoveKind.TRAVEL, extruding=False)


def _lift(after: Move, layer: int, z0: float, z1: float) -> Lift:
    """The nozzle from ``z0`` to ``z1`` where ``after`` ends, for ``layer``; no retraction for a step between passes."""
    s = after.state(np.array([after.length]))
    return Lift(layer, np.array([s.x[0], s.y[0]]), float(s.theta[0]), float(s.phi[0]), after.reach, z0, z1, 0.0)


def pass_groups(walls: Sequence[LayerWalls], passes: int) -> list[list[int]]:
    """Positions of the layers printed together: ``passes`` consecutive layers with the same loops, else one alone."""
    groups: list[list[int]] = []
    position = 0
    while position < len(walls):
        end = position + passes
        if passes > 1 and end <= len(walls) and all(_same_loops(walls[position], walls[q]) for q in range(position + 1, end)):
            groups.append(list(range(position, end)))
        else:
            groups.append([position])
        position = groups[-1][-1] + 1
    return groups


def _same_loops(one: LayerWalls, other: LayerWalls) -> bool:
    """Whether two layers have the same loops, in whatever order and wherever their seams are."""
    return len(one.loops) == len(other.loops) and all(any(_same_loop(a, b) for b in other.loops) for a in one.loops)


def _same_loop(a: Loop, b: Loop) -> bool:
    if a.hole != b.hole or a.points.shape != b.points.shape:
        return False
    seam = int(np.argmin(np.linalg.norm(b.points - a.points[0], axis=1)))
    return bool(np.allclose(np.roll(b.points, -seam, axis=0), a.points, rtol=0.0, atol=SAME_POINT))
