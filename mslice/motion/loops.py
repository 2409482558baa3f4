"""From wall loops to motion primitives for one robot: a path printed from where the robot stands.

Each loop is printed with the base on one side of the wall: outside the part
(the right of an outer loop, the left of a hole loop, reaching across the
wall). Straight pieces of wall are print lines (:mod:`mslice.motion.lines`),
curved runs fitted arcs (:mod:`mslice.motion.arcs`), and at each vertex the
nozzle stands still while the robot changes from one piece's state to the
next's (:mod:`mslice.motion.corners`). A path is reached by travel
(:mod:`mslice.motion.travel`) and driven forwards or backwards, whichever
turns least on the way and in its first print move.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..constants import NO_TURN, PHI_SPAN_SAMPLES, SAME_POINT
from ..errors import MsliceError
from ..geometry import nearest_branch, wrap_angle
from ..slicing.bead import bead_area
from ..slicing.walls import LayerWalls
from .arcs import arc_run, print_arc, turned
from .corners import bisectors, overprint, overprinted, sweep_corners, turn_in_place, vertex_moves
from .heading import turning
from .kinematics import Kinematics
from .lines import DEVIATIONS, edge_pieces
from .move import Move, MoveKind, Pose, entry_pose, pose_after
from .moves import Pivot
from .path import Path, PrintSettingsForMotion
from .travel import travel_moves, unseen

EXIT_TURN = math.radians(10.0)
"""Arm turn from a right angle at an open path's end: the base ends reach * (1 - cos) nearer the wall, so that a
pass along the next wall in (a bead or two further) starts by driving along the heading, not by pivoting. The arm
turns the way that makes the base run ahead of the nozzle: turned the other way over a short blend, the base
nearly stops and its heading swings round (a 10 deg turn over 37 mm turned it by 67 deg, 30 s)."""

EXIT_BLEND = 40.0
"""Length (mm) of wall at an open path's end over which the arm turns by EXIT_TURN."""

RELAYS = ((True, None), (False, "start"), (True, "start"), (False, "end"), (True, "end"))
"""The ways a piece that hides pattern dots is laid again before the base is turned round, in turn: (whether its
lines take their heading by the arm at both ends, which direction its straight pieces hold the arm in)."""

ENTRY_TURN = 0.1
"""Turning (rad) on the way to an open path above which starting it with the arm turned is tried too."""


def loop_moves(path: Path, z: float, height: float, kin: Kinematics, settings: PrintSettingsForMotion,
               theta_hint: float, phi_hint: float, blocked=None, backwards: bool = False,
               entry_alpha: float | None = None, shade=None) -> list[Move]:
    """The moves that print one path (a whole loop, :func:`~mslice.motion.path.whole`, or one robot's arc of a
    loop), with the arm's angles inside its range.

    See :func:`_loop_moves` (``backwards``: the base drives the path in
    reverse, the arm on its other side); this shifts the arm angle by whole
    turns where that keeps it within ``phi_min`` .. ``phi_max``. ``entry_alpha``:
    the arm direction an open path starts with (blending to the usual one).
    ``shade``: where the pattern dots may not go; the base turns round to drive
    on the other way where that keeps them off it.
    """
    moves = _loop_moves(path, z, height, kin, settings, theta_hint, phi_hint, blocked, backwards=backwards,
                        entry_alpha=entry_alpha, shade=shade)
    low, high = _phi_span(moves)
    if low >= kin.phi_min and high <= kin.phi_max:
        # Within range; still, the arm should not start a whole turn from where it is (unwinding it would sweep it
        # past the camera's sight of the pattern, and takes time).
        start = float(moves[0].state(np.array([0.0])).phi[0]) if moves else phi_hint
        toward = 2 * math.pi * round((phi_hint - start) / (2 * math.pi))
        if toward == 0.0 or low + toward < kin.phi_min or high + toward > kin.phi_max:
            return moves
        turned_moves = _loop_moves(path, z, height, kin, settings, theta_hint, phi_hint, blocked, phi_turn=toward,
                                   backwards=backwards, entry_alpha=entry_alpha, shade=shade)
        low, high = _phi_span(turned_moves)
        return turned_moves if low >= kin.phi_min and high <= kin.phi_max else moves
    for turn in (2 * math.pi * k for k in (-2, -1, 1, 2)):
        if low + turn >= kin.phi_min and high + turn <= kin.phi_max:
            turned_moves = _loop_moves(path, z, height, kin, settings, theta_hint, phi_hint, blocked, phi_turn=turn,
                                       backwards=backwards, entry_alpha=entry_alpha, shade=shade)
            low_turned, high_turned = _phi_span(turned_moves)
            if low_turned >= kin.phi_min and high_turned <= kin.phi_max:
                return turned_moves
    x, y = path.start
    span, room = high - low, kin.phi_max - kin.phi_min
    why = (f"a span of {span:.2f} rad, more than the range's {room:.2f}" if span > room else
           f"a span of {span:.2f} rad, which the range's {room:.2f} holds at no whole turn of the arm")
    raise MsliceError(f"layer {path.layer} at ({x:.1f}, {y:.1f}) mm: the arm would turn from {low:.2f} to "
                      f"{high:.2f} rad printing this loop, outside phi_min..phi_max ({kin.phi_min:g}..{kin.phi_max:g}): "
                      f"{why}")


def _phi_span(moves: Sequence[Move]) -> tuple[float, float]:
    values = np.concatenate([m.state(np.linspace(0.0, m.length, PHI_SPAN_SAMPLES)).phi for m in moves])
    return float(values.min()), float(values.max())


@dataclass(frozen=True, eq=False)
class _Edges:
    """A path's edges as the planner reads them, in the branch of angle that keeps the arm near where it was.

    lengths, directions, perpendicular : per edge (mm, rad, rad: the arm direction at a right angle to it);
    turns : per vertex (rad, left positive; 0 at an open path's ends);
    preferred : the arm angle (alpha - heading) that driving along the path wants;
    feed : filament per mm of wall.
    """

    count: int
    lengths: np.ndarray
    directions: np.ndarray
    turns: np.ndarray
    perpendicular: np.ndarray
    preferred: float
    feed: float


def _edges(path: Path, height: float, kin: Kinematics, settings: PrintSettingsForMotion, theta_hint: float,
           phi_hint: float, phi_turn: float, backwards: bool) -> _Edges:
    """The edges of ``path``; the arm angle of its first edge's right angle is taken as near ``phi_hint`` as the arm's
    range allows, then turned by ``phi_turn`` (whole turns)."""
    points = path.points
    side = path.side
    step = np.roll(points, -1, axis=0) - points
    lengths = np.linalg.norm(step, axis=1)
    directions = np.unwrap(np.arctan2(step[:, 1], step[:, 0]))
    turns = wrap_angle(directions - np.roll(directions, 1))
    if not path.closed:
        turns[0] = turns[-1] = 0.0
    perpendicular = directions + side * math.pi / 2
    first_heading = nearest_branch(float(directions[0]), theta_hint, math.pi)
    phi = nearest_branch(perpendicular[0] - first_heading, phi_hint, 2 * math.pi)
    middle = 0.5 * (kin.phi_min + kin.phi_max)
    if abs(phi - middle) > 0.5 * (kin.phi_max - kin.phi_min) - math.pi:
        phi = nearest_branch(phi, middle, 2 * math.pi)
    phi += phi_turn
    shift = phi - (perpendicular[0] - first_heading)
    # Driving forwards the arm points across the heading to the wall's side; backwards, the other way.
    preferred = (-side if backwards else side) * math.pi / 2
    return _Edges(len(points) if path.closed else len(points) - 1, lengths, directions + shift, turns,
                  perpendicular + shift, preferred, bead_area(settings.bead_width, height) / settings.filament_area)


def _loop_moves(path: Path, z: float, height: float, kin: Kinematics, settings: PrintSettingsForMotion,
                theta_hint: float, phi_hint: float, blocked=None, phi_turn: float = 0.0,
                backwards: bool = False, entry_alpha: float | None = None, shade=None) -> list[Move]:
    """The moves that print one path, starting with the nozzle on its first point and the base in place.

    A closed path (a whole loop) has corners everywhere; an open one (an arc
    between junctions) starts and ends free, with the arm at a right angle.

    The heading starts as near ``theta_hint`` and the arm angle as near
    ``phi_hint`` as the loop allows, so that both stay continuous from the
    robot's previous state. ``blocked`` is where the base centre must not go
    while printing. Raises :class:`MsliceError` for a corner the base cannot
    reach from its side.
    """
    edges = _edges(path, height, kin, settings, theta_hint, phi_hint, phi_turn, backwards)
    # Alpha at each vertex where a corner bulges away from the base: on the bisector (or a fixed-arm sweep).
    away = path.side * edges.turns < -NO_TURN
    sweeps = sweep_corners(path, edges.turns, away, edges.lengths, edges.count, kin, settings) if settings.fixed_arm else {}
    laying = _Laying(path, edges, z, kin, settings, blocked, entry_alpha, sweeps,
                     bisectors(path, edges.turns, edges.perpendicular, away, sweeps, kin, settings.bead_width), theta_hint)
    e = 0
    while e < edges.count:
        if edges.lengths[e] <= SAME_POINT:
            e += 1
            continue
        e = laying.piece_in_sight(e, shade)
    return laying.moves


class _Laying:
    """The moves of a path as they are laid, edge by edge, with the heading and arm direction they end in."""

    def __init__(self, path: Path, edges: _Edges, z: float, kin: Kinematics, settings: PrintSettingsForMotion,
                 blocked, entry_alpha: float | None, sweeps: dict[int, float], bisector: dict[int, float], theta: float):
        self.path, self.edges, self.z, self.kin, self.settings = path, edges, z, kin, settings
        self.blocked, self.entry_alpha, self.sweeps, self.bisector = blocked, entry_alpha, sweeps, bisector
        self.moves: list[Move] = []
        self.theta = theta
        self.alpha: float | None = None
        self.preferred = edges.preferred
        """The arm angle (alpha - heading) driving wants: across the heading to the wall's side forwards, to the
        other side backwards; it changes sign where the base turns round."""
        self.by_end = False
        """Whether print lines take their heading by the arm at both ends (see :meth:`piece_in_sight`)."""
        self.hold: str | None = None
        """Which arm direction straight pieces keep all along ("start" or "end"), if any (see :meth:`piece_in_sight`)."""

    def piece_in_sight(self, e: int, shade) -> int:
        """Lay the piece from vertex ``e`` (a fitted arc, or a straight edge and its corner); where the pattern dots
        fall on ``shade`` or behind the arm, lay it again: with its lines' headings chosen by the arm at both their
        ends (a line leaving a corner's bisector, the arm along its track, starts as near forwards as backwards);
        with the arm held in the direction the edge starts or ends with (blending it to a right angle drives the
        base across its track, turning the pattern beside it, as out of a notch onto the notch's other wall); each
        as RELAYS lists; then with the base turned round, either way (a half turn costs a minute, so last). The way
        that hides fewest is kept. Returns the vertex the piece ends at."""
        mark, state = len(self.moves), (self.theta, self.alpha, self.preferred)
        end = self._piece(e)
        hits = unseen(self.moves[mark:], self.kin, self.settings, shade)
        if hits == 0:
            return end
        best = (hits, self.moves[mark:], self.theta, self.alpha, self.preferred, end)
        first = 1.0 if state[2] > 0 else -1.0
        for sign, by_end, hold in tuple((0.0, by_end, hold) for by_end, hold in RELAYS) + \
                (((first, False, None), (-first, False, None)) if state[1] is not None and mark > 0 else ()):
            del self.moves[mark:]
            self.theta, self.alpha, self.preferred = state
            try:
                if sign:
                    self._turn_round(self.path.points[e], sign)
                self.by_end, self.hold = by_end, hold
                end = self._piece(e)
            except MsliceError:
                continue
            finally:
                self.by_end, self.hold = False, None
            hits = unseen(self.moves[mark:], self.kin, self.settings, shade)
            if hits < best[0]:
                best = (hits, self.moves[mark:], self.theta, self.alpha, self.preferred, end)
            if hits == 0:
                break
        del self.moves[mark:]
        self.moves += best[1]
        self.theta, self.alpha, self.preferred = best[2:5]
        return best[5]

    def _turn_round(self, vertex: np.ndarray, sign: float) -> None:
        """Pivot the base half a turn (anticlockwise for ``sign`` 1) with the nozzle still on ``vertex``, so that it
        drives on the other way. Turned with the arm on its left anticlockwise, the arm swings across its front,
        out of the sight of a camera looking backwards; a camera looking sideways may need the other way, which
        swings the pattern round through free floor."""
        self._add(turn_in_place(self.path.layer, vertex, self.alpha, self.theta, self.theta + sign * math.pi, self.kin,
                                self.z))
        self.preferred = -self.preferred

    def _piece(self, e: int) -> int:
        end = self.arc(e)
        if end is not None:
            return end
        self.straight(e)
        self.corner(e)
        return e + 1

    def _add(self, moves: Sequence[Move]) -> None:
        self.moves += moves
        if moves:
            self.theta = pose_after(moves[-1]).theta

    def _reach_vertex(self, vertex: np.ndarray, alpha: float) -> None:
        """From the arm direction the last piece ended in to ``alpha``, the nozzle still on ``vertex``."""
        if self.alpha is not None:
            self._add(vertex_moves(self.path.layer, vertex, self.alpha, alpha, self.theta, self.kin, self.z,
                                   self.preferred))

    def _last(self, e: int) -> bool:
        """Whether the pieces from edge ``e`` on end an open path."""
        return not self.path.closed and e == self.edges.count

    def arc(self, e: int) -> int | None:
        """Lay the longest fitted arc from vertex ``e`` that keeps the base clear; its end vertex, or None."""
        path, edges = self.path, self.edges
        end = arc_run(path.points, edges.turns, e, self.settings.arc_tolerance, edges.count)
        if end is None:
            return None
        entry = self.entry_alpha if e == 0 and not path.closed else None
        prefer = [entry] if entry is not None else []
        if self._last(end):
            prefer.append(None)
        arc = print_arc(path.layer, path.points, e, end, path.side, float(edges.directions[e]), self.alpha, self.kin,
                        self.z, edges.feed, self.theta, self.blocked, prefer,
                        exit_turn=path.side * EXIT_TURN if self._last(end) else 0.0)
        if arc is None:
            return None
        vertex = path.points[e]
        self._reach_vertex(vertex, float(arc.alpha_at(0.0)))
        arc = turned(arc, self.kin, self.theta, self.preferred)
        if self.moves:
            self._add(turn_in_place(path.layer, vertex, float(arc.alpha_at(0.0)), self.theta, arc.theta0, self.kin, self.z))
        self._add([arc])
        self.alpha = float(arc.alpha_at(arc.length))
        return end

    def straight(self, e: int) -> None:
        """Lay edge ``e`` as print lines, the arm blending to the corners' bisectors at its ends where it must."""
        path, edges, kin = self.path, self.edges, self.kin
        corner = (e + 1) % len(path.points)
        perpendicular = float(edges.perpendicular[e])
        start_alpha = perpendicular if e in self.sweeps else self.bisector.get(e)
        if e == 0 and not path.closed and self.entry_alpha is not None:
            start_alpha = nearest_branch(self.entry_alpha, perpendicular, 2 * math.pi)
        end_alpha = perpendicular if corner in self.sweeps else self.bisector.get(corner)
        if path.closed and e == len(path.points) - 1 and end_alpha is not None:
            end_alpha = nearest_branch(end_alpha, edges.perpendicular[e], 2 * math.pi)
        # A sweep at either end leaves that much of this wall to the arc that rounds the corner off.
        cut_in, cut_out = self.sweeps.get(e, 0.0), self.sweeps.get(corner, 0.0)
        direction = float(edges.directions[e])
        first = path.points[e] + cut_in * np.array([math.cos(direction), math.sin(direction)])
        length = float(edges.lengths[e]) - cut_in - cut_out
        lay = (path.layer, first, direction, length, start_alpha, perpendicular)
        if self._last(e + 1) and end_alpha is None:
            try:
                pieces = edge_pieces(*lay, perpendicular + path.side * EXIT_TURN, self.alpha, kin, self.blocked,
                                     (min(1.0, EXIT_BLEND / max(length, SAME_POINT)),))
            except MsliceError:
                pieces = edge_pieces(*lay, None, self.alpha, kin, self.blocked)
        else:
            pieces = edge_pieces(*lay, end_alpha, self.alpha, kin, self.blocked, hold=self.hold)
        self._reach_vertex(path.points[e], pieces[0][2])
        for start, piece, alpha0, alpha1 in pieces:
            line = kin.line(path.layer, start, direction, piece, alpha0, alpha1, self.z, edges.feed, self.theta,
                            self.preferred, by_end=self.by_end)
            if self.moves:
                self._add(turn_in_place(path.layer, start, alpha0, self.theta,
                                        float(line.state(np.array([0.0])).theta[0]), kin, self.z))
            self._add([line])
        self.alpha = pieces[-1][3]

    def corner(self, e: int) -> None:
        """At the vertex that ends edge ``e``: a fixed-arm sweep round it, or overprint passes, where it takes one."""
        path, edges, kin, settings = self.path, self.edges, self.kin, self.settings
        corner = (e + 1) % len(path.points)
        direction = float(edges.directions[e])
        turn = float(edges.turns[corner])
        if corner in self.sweeps:
            end = self.moves[-1].end
            self._add([Pivot(path.layer, kin.base_for(end, self.alpha)[0], self.theta, turn, self.alpha - self.theta,
                             kin.reach, self.z, compensate=False, kind=MoveKind.SWEEP, extruding=True,
                             feed_per_mm=edges.feed)])
            self.alpha += turn
        elif overprinted(path.points[corner], edges.turns[corner], settings):
            self._add(overprint(path.layer, path.points[corner], direction,
                                min(settings.overprint_length, edges.lengths[e]), self.alpha, kin, self.z,
                                edges.feed * settings.overprint_flow, self.theta, settings.overprint_passes,
                                self.blocked))


def reach_and_print(path: Path, lw: LayerWalls, here: Pose, blocked, kin: Kinematics,
                    settings: PrintSettingsForMotion, retract: bool, shade=None) -> tuple[list[Move], list[Move]]:
    """Travel to ``path`` and print it with the least turning on the way and in its first print move: driving it
    forwards or backwards, and (an open path starting near) with the arm turned at its start so that the base only
    drives along its heading. ``shade``: where the pattern dots may not go (see
    :func:`~mslice.motion.travel.travel_moves`)."""
    options = []
    failure = None

    def attempt(backwards: bool, entry: float | None, winding: float = 0.0) -> None:
        nonlocal failure
        try:
            body = loop_moves(path, lw.layer.z, lw.layer.height, kin, settings, here.theta + winding, here.phi, blocked,
                              backwards=backwards, entry_alpha=entry, shade=shade)
        except MsliceError as exc:
            failure = failure or exc
            return
        travel = travel_moves(lw.layer.index, here, entry_pose(body), blocked, kin, settings, retract=retract,
                              shade=shade)
        lead = next((k for k, m in enumerate(body) if m.extruding), len(body))
        options.append((unseen(travel + body, kin, settings, shade), turning(travel + body[:lead + 1]), len(options),
                        travel, body))

    for backwards in (False, True):
        attempt(backwards, None)
    if not path.closed and options and min(option[1] for option in options) > ENTRY_TURN:
        for entry in _entry_alphas(path, here, kin):
            for backwards in (False, True):
                attempt(backwards, entry)
    if options and min(option[0] for option in options) > 0:
        # Turning the other way round on the way there may keep the pattern in sight.
        for winding in (-2 * math.pi, 2 * math.pi):
            for backwards in (False, True):
                attempt(backwards, None, winding)
    if not options:
        raise failure
    _, _, _, travel, body = min(options, key=lambda option: option[:3])
    return travel, body


def _entry_alphas(path: Path, here: Pose, kin: Kinematics) -> list[float]:
    """Arm directions at the path's first point that put the base on the line it stands on, along its heading,
    within the largest deviation from a right angle to the wall."""
    heading = np.array([math.cos(here.theta), math.sin(here.theta)])
    rel = path.start - here.base
    along = float(rel @ heading)
    across = float(heading[0] * rel[1] - heading[1] * rel[0])
    if abs(across) >= kin.reach:
        return []
    step = path.points[1] - path.points[0]
    perpendicular = math.atan2(step[1], step[0]) + path.side * math.pi / 2
    found = []
    for shift in (along - math.sqrt(kin.reach**2 - across**2), along + math.sqrt(kin.reach**2 - across**2)):
        arm = path.start - (here.base + shift * heading)
        alpha = math.atan2(arm[1], arm[0])
        if abs(wrap_angle(alpha - perpendicular)) <= float(DEVIATIONS.max()):
            found.append(alpha)
    return found
