"""From wall loops to motion primitives for one robot: corners, base side, travel.

Each loop is printed with the base on one side of the wall: outside the part
(the right of an outer loop, the left of a hole loop, reaching across the
wall). Along a straight piece the arm direction alpha is at a right angle to
the wall, turned by up to 60 deg where that keeps the base clear of printed
walls; where an end of the piece is a corner that bulges away from the base,
the base must stand on the corner's bisector there, so alpha blends towards
it. Curved runs of the wall are fitted with circular arcs, along which the
robot turns rigidly about the arc's centre. At each vertex the nozzle stands
still while the robot changes from one piece's state to the next's:

- a corner bulging towards the base: arc-around (alpha sweeps, base circles);
- a corner bulging away: pivot with rotation compensation, at the bisector,
  where the base can come no closer to the walls than reach * cos(turn / 2);
- between, pivots align the heading wherever the next primitive needs it;
- optionally, at sharp corners, overprint passes back and forth along the wall.

In the fixed-arm corner mode (the reference prototype's) a corner between
two straight walls that bulges away from the base is a sweep instead: the
arm stays across the heading, the base stops where its track along the first
wall meets its track along the second and pivots there, and the nozzle,
printing, swings on an arc of radius reach from the first wall to the second.
That rounds the corner off: reach * tan(turn / 2) of wall each side of the
vertex is left out and the arc printed in its place.

Between loops the nozzle lifts (retracting), the base drives a shortest path
through free floor (outside all printed material grown by the base radius and
clearance), and the nozzle lowers again (priming); a goal beside the base,
to be reached at about its heading, is sidestepped to (drive, turn a little,
drive slanted, turn back) rather than faced. Each loop is driven
forwards or backwards, whichever needs less turning to reach.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import shapely
from shapely.geometry import LineString, Point

from ..slicing.bead import bead_area
from .edgepass import PassLayer, edge_pass_moves, pass_groups
from ..errors import MsliceError
from ..robot.kinematics import DiffDriveArm
from .moves import ArcAround, ArmTurn, Drive, Lift, Move, Pivot, PrintArc, PrintLine
from ..fleet.partition import Path, whole
from ..projector.pattern import frame_to_floor
from ..slicing.walls import LayerWalls, Loop

ANGLE_EPS = 1e-9

TRAVEL_MARGIN = 1.0
"""Extra distance (mm) travel keeps beyond the clearance."""


@dataclass(frozen=True)
class Pose:
    """Base pose, arm angle and nozzle height: the robot's configuration between moves."""

    x: float
    y: float
    theta: float
    phi: float
    z: float

    @property
    def base(self) -> np.ndarray:
        return np.array([self.x, self.y])


@dataclass(frozen=True)
class PrintSettingsForMotion:
    """What motion planning needs to know about the print, in house units."""

    bead_width: float
    filament_area: float
    z_hop: float
    retract_length: float
    arc_tolerance: float
    overprint_length: float = 0.0
    overprint_angle: float = math.pi
    overprint_flow: float = 0.0
    overprint_passes: int = 1
    overprint_skip: tuple = ()
    fixed_arm: bool = False
    edge_passes: int = 1
    image: object = None
    """Where on the floor a servo pattern dot's centre may go (the projected image, less a dot's radius); None: anywhere."""
    pattern_dots: tuple = ()
    """Centres of the robot's pattern dots in its own frame (x forward), mm."""
    drive_speed: float = math.inf
    """Fastest base speed (mm/s), to weigh driving against turning when travel picks a way; inf: turning only."""
    turn_speed: float = math.inf
    """Fastest base turning rate (rad/s), likewise."""


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _nearest_branch(angle: float, reference: float, period: float) -> float:
    """``angle + k * period`` closest to ``reference``."""
    return angle + period * round((reference - angle) / period)


def _heading(raw: float, alpha: float, phi_preferred: float, current: float) -> float:
    """The heading ``raw + k * pi`` to drive along: the arm angle alpha - heading as near ``phi_preferred``
    (modulo a turn) as the choice allows, and of those the one nearest ``current``."""
    base = _nearest_branch(raw, current, math.pi)
    options = [base + k * math.pi for k in (-2, -1, 0, 1, 2)]
    return min(options, key=lambda h: (round(abs(_wrap(alpha - h - phi_preferred)), 6), abs(h - current)))


def _pose_after(move: Move) -> Pose:
    s = move.state(np.array([move.length]))
    return Pose(float(s.x[0]), float(s.y[0]), float(s.theta[0]), float(s.phi[0]), float(s.z[0]))


def loop_moves(loop: Loop | Path, z: float, height: float, kin: DiffDriveArm, settings: PrintSettingsForMotion,
               theta_hint: float, phi_hint: float, blocked=None, backwards: bool = False,
               entry_alpha: float | None = None) -> list[Move]:
    """The moves that print one loop (or one robot's arc of a loop), with the arm's angles inside its range.

    See :func:`_loop_moves` (``backwards``: the base drives the path in
    reverse, the arm on its other side); this shifts the arm angle by whole
    turns where that keeps it within ``phi_min`` .. ``phi_max``. ``entry_alpha``:
    the arm direction an open path starts with (blending to the usual one).
    """
    path = whole(loop) if isinstance(loop, Loop) else loop
    moves = _loop_moves(path, z, height, kin, settings, theta_hint, phi_hint, blocked, backwards=backwards,
                        entry_alpha=entry_alpha)
    low, high = _phi_span(moves)
    if low >= kin.phi_min and high <= kin.phi_max:
        return moves
    turn = 2 * math.pi * round((0.5 * (kin.phi_min + kin.phi_max) - 0.5 * (low + high)) / (2 * math.pi))
    if high - low > kin.phi_max - kin.phi_min or turn == 0.0:
        x, y = path.start
        raise MsliceError(f"layer {path.layer} at ({x:.1f}, {y:.1f}) mm: the arm would turn from {low:.2f} to "
                          f"{high:.2f} rad printing this loop, outside phi_min..phi_max ({kin.phi_min:g}..{kin.phi_max:g})")
    return _loop_moves(path, z, height, kin, settings, theta_hint, phi_hint + turn, blocked, pin_phi=True,
                       backwards=backwards, entry_alpha=entry_alpha)


def _phi_span(moves: Sequence[Move]) -> tuple[float, float]:
    values = np.concatenate([m.state(np.linspace(0.0, m.length, 9)).phi for m in moves])
    return float(values.min()), float(values.max())


def _loop_moves(path: Path, z: float, height: float, kin: DiffDriveArm, settings: PrintSettingsForMotion,
                theta_hint: float, phi_hint: float, blocked=None, pin_phi: bool = False,
                backwards: bool = False, entry_alpha: float | None = None) -> list[Move]:
    """The moves that print one path, starting with the nozzle on its first point and the base in place.

    A closed path (a whole loop) has corners everywhere; an open one (an arc
    between junctions) starts and ends free, with the arm at a right angle.

    The heading starts as near ``theta_hint`` and the arm angle as near
    ``phi_hint`` as the loop allows, so that both stay continuous from the
    robot's previous state. ``blocked`` is where the base centre must not go
    while printing. Raises :class:`MsliceError` for a corner the base cannot
    reach from its side.
    """
    points = path.points
    n = len(points)
    edges = n if path.closed else n - 1
    side = path.side  # +1: base on the right of the direction of travel
    layer = path.layer
    # Driving forwards the arm points across the heading to the wall's side; backwards, the other way.
    preferred = (-side if backwards else side) * math.pi / 2
    nxt = np.roll(points, -1, axis=0)
    step = nxt - points
    lengths = np.linalg.norm(step, axis=1)
    directions = np.unwrap(np.arctan2(step[:, 1], step[:, 0]))
    turns = np.array([_wrap(directions[i] - directions[i - 1]) for i in range(n)])
    if not path.closed:
        turns[0] = turns[-1] = 0.0
    perpendicular = directions + side * math.pi / 2
    # Choose the turn of the arm angle (alpha minus heading) nearest phi_hint.
    first_heading = _nearest_branch(float(directions[0]), theta_hint, math.pi)
    phi = _nearest_branch(perpendicular[0] - first_heading, phi_hint, 2 * math.pi)
    middle = 0.5 * (kin.phi_min + kin.phi_max)
    if not pin_phi and abs(phi - middle) > 0.5 * (kin.phi_max - kin.phi_min) - math.pi:
        phi = _nearest_branch(phi, middle, 2 * math.pi)
    shift = phi - (perpendicular[0] - first_heading)
    directions = directions + shift
    perpendicular = perpendicular + shift
    feed = bead_area(settings.bead_width, height) / settings.filament_area
    need = kin.keep_out + 0.5 * settings.bead_width

    # Alpha at each vertex where a corner bulges away from the base: on the bisector.
    away = side * turns < -ANGLE_EPS
    sweeps = _sweep_corners(path, turns, away, lengths, edges, kin, settings) if settings.fixed_arm else {}
    bisector = {}
    for i in np.flatnonzero(away):
        if i in sweeps:
            continue
        best = kin.reach * math.cos(0.5 * turns[i])
        if best < need - 1e-9:
            x, y = points[i]
            reach = need / math.cos(0.5 * turns[i])
            raise MsliceError(
                f"layer {layer} at ({x:.1f}, {y:.1f}) mm: a corner turning {math.degrees(abs(turns[i])):.1f} deg away "
                f"from the base is too sharp from that side: with reach {kin.reach:g} mm the base centre stays at most "
                f"{best:.1f} mm from the walls, it needs {need:.1f} mm (base radius + clearance + half a bead); "
                f"a reach of {reach:.1f} mm or a clearance of {max(kin.clearance - (need - best), 0):.1f} mm would make it possible"
            )
        bisector[i] = perpendicular[i] - 0.5 * turns[i]

    moves: list[Move] = []
    theta = theta_hint
    alpha = None
    e = 0
    while e < edges:
        if lengths[e] <= 1e-9:
            e += 1
            continue
        end = _arc_run(points, turns, e, settings.arc_tolerance, edges)
        arc = None
        if end is not None:
            entry = entry_alpha if e == 0 and not path.closed else None
            prefer = [entry] if entry is not None else []
            if not path.closed and end == edges:
                prefer.append(None)
            arc = _print_arc(layer, points, e, end, side, float(directions[e]), alpha, kin, z, feed, theta, blocked,
                             prefer, exit_turn=side * EXIT_TURN if not path.closed and end == edges else 0.0)
        if arc is not None:
            if alpha is not None:
                moves += _vertex(layer, points[e], alpha, float(arc.alpha_at(0.0)), theta, kin, z, preferred)
                if moves:
                    theta = _pose_after(moves[-1]).theta
            arc = _turned(arc, theta, preferred)
            if moves:
                moves += _turn_in_place(layer, points[e], float(arc.alpha_at(0.0)), theta, arc.theta0, kin, z)
            moves.append(arc)
            theta = _pose_after(arc).theta
            alpha = float(arc.alpha_at(arc.length))
            e = end
            continue
        corner = (e + 1) % n
        start_alpha = float(perpendicular[e]) if e in sweeps else bisector.get(e)
        if e == 0 and not path.closed and entry_alpha is not None:
            start_alpha = _nearest_branch(entry_alpha, float(perpendicular[0]), 2 * math.pi)
        end_alpha = float(perpendicular[e]) if corner in sweeps else bisector.get(corner)
        if path.closed and e == n - 1 and end_alpha is not None:
            end_alpha = _nearest_branch(end_alpha, perpendicular[e], 2 * math.pi)
        # A sweep at either end leaves that much of this wall to the arc that rounds the corner off.
        cut_in, cut_out = sweeps.get(e, 0.0), sweeps.get(corner, 0.0)
        first = points[e] + cut_in * np.array([math.cos(directions[e]), math.sin(directions[e])])
        length = float(lengths[e]) - cut_in - cut_out
        if not path.closed and e == edges - 1 and end_alpha is None:
            try:
                pieces = _edge_pieces(layer, first, float(directions[e]), length, start_alpha,
                                      float(perpendicular[e]), float(perpendicular[e]) + side * EXIT_TURN, alpha, kin, blocked,
                                      (min(1.0, EXIT_BLEND / max(length, 1e-9)),))
            except MsliceError:
                pieces = _edge_pieces(layer, first, float(directions[e]), length, start_alpha,
                                      float(perpendicular[e]), None, alpha, kin, blocked)
        else:
            pieces = _edge_pieces(layer, first, float(directions[e]), length, start_alpha,
                                  float(perpendicular[e]), end_alpha, alpha, kin, blocked)
        if alpha is not None:
            moves += _vertex(layer, points[e], alpha, pieces[0][2], theta, kin, z, preferred)
            if moves:
                theta = _pose_after(moves[-1]).theta
        for start, length, alpha0, alpha1 in pieces:
            line = _print_line(layer, start, float(directions[e]), length, alpha0, alpha1, kin, z, feed, theta,
                               preferred)
            if moves:
                moves += _turn_in_place(layer, start, alpha0, theta, float(line.state(np.array([0.0])).theta[0]),
                                        kin, z)
            moves.append(line)
            theta = _pose_after(line).theta
        alpha = pieces[-1][3]
        if corner in sweeps:
            start, length, _, _ = pieces[-1]
            foot = start + length * np.array([math.cos(directions[e]), math.sin(directions[e])])
            moves.append(Pivot(layer, kin.base_for(foot, alpha)[0], theta, float(turns[corner]), alpha - theta, kin.reach,
                               z, compensate=False, kind="sweep", extruding=True, feed_per_mm=feed))
            theta += float(turns[corner])
            alpha += float(turns[corner])
        elif _overprinted(points[corner], turns[corner], settings):
            extra = _overprint(layer, points[corner], float(directions[e]), min(settings.overprint_length, lengths[e]),
                               alpha, kin, z, feed * settings.overprint_flow, theta, settings.overprint_passes, blocked)
            moves += extra
            if extra:
                theta = _pose_after(extra[-1]).theta
        e += 1
    return moves


def _sweep_corners(path: Path, turns, away, lengths, edges: int, kin: DiffDriveArm,
                   settings: PrintSettingsForMotion) -> dict[int, float]:
    """Fixed-arm mode: the corners turned by a sweep, each with the wall it leaves out either side of the vertex (mm).

    These are the corners bulging away from the base between two straight
    walls (a vertex of a fitted arc keeps its compensated pivot). Raises
    :class:`MsliceError` where a wall is too short for the sweeps at its ends.
    """
    points, n = path.points, len(path.points)
    curved = set()
    e = 0
    while e < edges:
        end = _arc_run(points, turns, e, settings.arc_tolerance, edges) if lengths[e] > 1e-9 else None
        if end is None:
            e += 1
        else:
            curved.update(range(e, end))
            e = end
    sweeps = {int(i): kin.reach * math.tan(0.5 * abs(float(turns[i]))) for i in np.flatnonzero(away)
              if (i - 1) % n not in curved and i not in curved}
    for e in range(edges):
        cut_in, cut_out = sweeps.get(e, 0.0), sweeps.get((e + 1) % n, 0.0)
        if cut_in + cut_out < lengths[e] - 1e-6:
            continue
        corner = e if cut_in >= cut_out else (e + 1) % n
        x, y = points[corner]
        longest = lengths[e] * kin.reach / (cut_in + cut_out)
        need = kin.keep_out + 0.5 * settings.bead_width
        remedy = (f"a reach of at most {longest:.1f} mm or corner_mode = \"compensate\" would make it possible"
                  if longest >= need else
                  f"no reach would: that is less than the {need:.1f} mm the base needs from the walls; "
                  f"corner_mode = \"compensate\" prints it")
        raise MsliceError(
            f"layer {path.layer} at ({x:.1f}, {y:.1f}) mm: corner_mode \"fixed-arm\" cannot turn this corner: the arm held "
            f"across the heading swings the nozzle round on a {kin.reach:g} mm arc that leaves out "
            f"{max(cut_in, cut_out):.1f} mm of wall each side of the vertex, and the {lengths[e]:.1f} mm wall there needs "
            f"{cut_in + cut_out:.1f} mm for the sweeps at its ends; {remedy}"
        )
    return sweeps


def sweep_left_out(sweep: Pivot) -> float:
    """Wall (mm) a fixed-arm sweep rounds off: reach * tan(turn / 2) each side of its vertex."""
    return 2 * sweep.reach * math.tan(0.5 * abs(sweep.turn))


def _overprinted(vertex: np.ndarray, turn: float, settings: PrintSettingsForMotion) -> bool:
    """Whether the corner at ``vertex`` gets an overprint pass."""
    if settings.overprint_length <= 0 or abs(turn) < settings.overprint_angle:
        return False
    return all(math.hypot(vertex[0] - x, vertex[1] - y) > OVERPRINT_SKIP_RADIUS for x, y in settings.overprint_skip)


OVERPRINT_SKIP_RADIUS = 5.0
"""A corner within this distance (mm) of an ``overprint_skip`` point gets no overprint."""


def _overprint(layer, vertex, direction, length, alpha, kin, z, feed, theta, passes, blocked) -> list[Move]:
    """Back along the wall from ``vertex`` and forward again, ``passes`` times, laying extra material.

    The arm keeps its direction, so the base drives backwards and forwards along
    a straight track; nothing is added where that track is not clear.
    """
    if length <= 1e-6:
        return []
    back = vertex - length * np.array([math.cos(direction), math.sin(direction)])
    out = PrintLine(layer=layer, start=vertex, direction=direction + math.pi, length=length, alpha0=alpha, alpha1=alpha,
                    reach=kin.reach, z=z, feed_per_mm=feed, theta_hint=theta, kind="overprint")
    home = PrintLine(layer=layer, start=back, direction=direction, length=length, alpha0=alpha, alpha1=alpha,
                     reach=kin.reach, z=z, feed_per_mm=feed, theta_hint=theta, kind="overprint")
    if blocked is not None and not _clear((back, length, alpha, alpha), direction, kin, blocked):
        return []
    heading = float(out.state(np.array([0.0])).theta[0])
    return _turn_in_place(layer, vertex, alpha, theta, heading, kin, z) + [out, home] * passes


def _turn_in_place(layer, nozzle, alpha, theta, heading, kin, z) -> list[Move]:
    """A compensated pivot from ``theta`` to ``heading`` with the nozzle still at ``nozzle`` (none if already there)."""
    if abs(heading - theta) <= ANGLE_EPS:
        return []
    return [Pivot(layer, kin.base_for(nozzle, alpha)[0], theta, heading - theta, alpha - theta, kin.reach, z, compensate=True)]


MAX_ARC_TURN = math.radians(12.0)
"""Vertices turning less than this, all the same way, may belong to one fitted arc."""

MAX_ARC_SWEEP = math.radians(270.0)

STRAIGHT_TURN = 1e-6
"""Vertices turning less than this (rad) turn neither way."""


def _arc_run(points: np.ndarray, turns: np.ndarray, start: int, tolerance: float, edges: int) -> int | None:
    """The last vertex of the longest arc from vertex ``start`` that a circle fits within ``tolerance``, or None.

    The arc covers the edges from ``start`` on (up to ``edges``, the path's
    count); its inner vertices turn the same way by less than MAX_ARC_TURN
    each, or not at all (less than STRAIGHT_TURN). At least three edges.
    """
    n = len(points)
    ends = np.arange(start + 2, edges + 1)
    inner = np.abs(turns[(ends - 1) % n])
    # A vertex on the chord of its neighbours (a seam point, say) turns neither way and breaks no arc.
    straight = inner < STRAIGHT_TURN
    if straight.all():
        return None
    sign = np.sign(turns[(ends[np.argmin(straight)] - 1) % n])
    ok = ((np.sign(turns[(ends - 1) % n]) == sign) | straight) & (inner <= MAX_ARC_TURN)
    ok &= np.cumsum(inner) <= MAX_ARC_SWEEP
    ends = ends[: int(np.argmin(ok)) if not ok.all() else len(ends)]
    ends = ends[ends - start >= 3]

    def fits(k: int) -> bool:
        fit = _fit_arc(points, start, int(ends[k]))
        return fit is not None and fit[2] <= tolerance

    if len(ends) == 0 or not fits(0):
        return None
    # A longer arc fits no better: gallop, then halve, to the last end that fits (a few fits, not one per vertex).
    good, step = 0, 1
    while good + step < len(ends) and fits(good + step):
        good += step
        step *= 2
    bad = min(good + step, len(ends))
    while bad - good > 1:
        middle = (good + bad) // 2
        good, bad = (middle, bad) if fits(middle) else (good, middle)
    return int(ends[good])


def _fit_arc(points: np.ndarray, start: int, end: int):
    """Circle through points ``start`` and ``end`` (mod n) closest to those between: (centre, radius, worst gap)."""
    n = len(points)
    idx = np.arange(start, end + 1) % n
    a, b = points[idx[0]], points[idx[-1]]
    chord = b - a
    length = float(np.linalg.norm(chord))
    if length < 1e-9:
        return None
    mid = 0.5 * (a + b)
    normal = np.array([-chord[1], chord[0]]) / length
    inner = points[idx[1:-1]]
    rel = inner - mid
    h2 = 0.25 * length * length
    along = rel @ normal
    if float(np.dot(along, along)) < 1e-18:
        return None
    t = float(np.dot(np.einsum("ij,ij->i", rel, rel) - h2, along) / (2.0 * np.dot(along, along)))
    centre = mid + t * normal
    radius = math.sqrt(h2 + t * t)
    # Gaps at the vertices and at the middles of the edges (the chords bulge least there).
    probes = np.vstack([points[idx], 0.5 * (points[idx[:-1]] + points[idx[1:]])])
    gap = float(np.abs(np.linalg.norm(probes - centre, axis=1) - radius).max())
    return centre, radius, gap


def _print_arc(layer, points, start, end, side, direction, alpha_before, kin, z, feed, theta, blocked, prefer=(),
               exit_turn=0.0):
    """The fitted arc from vertex ``start`` to ``end`` as a PrintArc, arm turned as little as keeps the base clear.

    ``prefer``: arm directions at its start tried first; ``exit_turn``: the
    arm turned by this first (an open path's end, see EXIT_TURN).
    """
    n = len(points)
    centre, radius, _ = _fit_arc(points, start, end)
    idx = np.arange(start, end + 1) % n
    rel = points[idx] - centre
    psi = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
    sweep = float(psi[-1] - psi[0])
    sign = 1.0 if sweep >= 0 else -1.0
    # Keep the branch of the tangent near the straight edge's direction, so alpha stays continuous.
    psi0 = _nearest_branch(float(psi[0]), direction - sign * math.pi / 2, 2 * math.pi)
    square = PrintArc(layer, centre, radius, psi0, sweep, side * math.pi / 2, kin.reach, z, feed, theta)
    first = []
    for entry in prefer:
        if entry is None:
            first.append(exit_turn)
            continue
        turned = _wrap(entry - float(square.alpha_at(0.0)))
        if abs(turned) <= float(DEVIATIONS.max()):
            first.append(turned)
    if exit_turn and not prefer:
        first.append(exit_turn)
    for deviation in first + list(DEVIATIONS):
        arc = PrintArc(layer, centre, radius, psi0, sweep, side * math.pi / 2 + float(deviation), kin.reach, z, feed, theta)
        alpha0 = float(arc.alpha_at(0.0))
        b = arc.base_velocity()
        if float(np.linalg.norm(b)) < 0.05:
            continue
        if blocked is not None:
            if alpha_before is not None and not _arc_clear(points[start], alpha_before, alpha0, kin, blocked):
                continue
            s = arc.state(np.linspace(0.0, arc.length, 64))
            if shapely.contains_xy(blocked, s.x, s.y).any():
                continue
        return arc
    return None


def _turned(arc: PrintArc, theta: float, phi_preferred: float) -> PrintArc:
    """The arc with the starting heading that keeps the arm near ``phi_preferred`` and the turn from ``theta`` short."""
    b = arc.base_velocity()
    heading = _heading(math.atan2(b[1], b[0]), float(arc.alpha_at(0.0)), phi_preferred, theta)
    return dataclasses.replace(arc, theta0=heading)


BLEND_FRACTIONS = (1.0, 0.7, 0.5, 0.35, 0.25, 0.15, 0.08)
"""Shares of a wall piece over which alpha may blend towards a corner's bisector, longest first."""

DEVIATIONS = np.radians([0, 10, -10, 20, -20, 30, -30, 45, -45, 60, -60])
"""Turns of the arm away from a right angle to the wall that may keep the base clear, least first."""


def _edge_pieces(layer, start, direction, length, alpha_start, perpendicular, alpha_end, alpha_before, kin, blocked,
                 shares=BLEND_FRACTIONS):
    """Split a straight piece of wall into print lines, (start, length, alpha0, alpha1) each.

    Along the piece alpha is at a right angle to the wall, turned by as little
    as keeps the base out of ``blocked``. Where an end is a corner that bulges
    away from the base, alpha must be the corner's bisector there (``alpha_start``,
    ``alpha_end``) and blends over as long a share of the piece as stays clear.
    The arc-around from ``alpha_before`` at the start vertex must stay clear too.
    """
    d = np.array([math.cos(direction), math.sin(direction)])
    # Where the start is free, alpha may also go on as it came and blend from there.
    starts = [None] if alpha_start is not None or alpha_before is None else [None, alpha_before]
    for deviation, carried in ((dev, c) for c in starts for dev in DEVIATIONS):
        middle = perpendicular + float(deviation)
        first = alpha_start if alpha_start is not None else (middle if carried is None else carried)
        last = middle if alpha_end is None else alpha_end
        if blocked is not None and alpha_before is not None and not _arc_clear(start, alpha_before, first, kin, blocked):
            continue
        blend_in, blend_out = abs(first - middle) > ANGLE_EPS, abs(last - middle) > ANGLE_EPS
        for fraction in shares if (blend_in or blend_out) else (1.0,):
            share = fraction / 2 if blend_in and blend_out else fraction
            cuts = [0.0, share * length if blend_in else 0.0, length - (share * length if blend_out else 0.0), length]
            alphas = [first, middle, middle, last]
            pieces = [(start + a * d, b - a, alphas[k], alphas[k + 1])
                      for k, (a, b) in enumerate(zip(cuts, cuts[1:])) if b - a > 1e-9]
            if blocked is None or all(_clear(p, direction, kin, blocked) for p in pieces):
                return pieces
    x, y = start
    u = np.linspace(0.0, length, 48)
    nozzle = start[None, :] + u[:, None] * d[None, :]
    base = kin.base_for(nozzle, np.full(len(u), perpendicular))
    inside = shapely.contains_xy(blocked, base[:, 0], base[:, 1])
    depth = float(shapely.distance(shapely.points(base[inside]), blocked.boundary).max()) if inside.any() else 0.0
    why = (f"at a right angle to the wall it would come {depth:.1f} mm too close" if depth > 0 else
           "the arm cannot turn round the corner there without the base crossing them")
    raise MsliceError(
        f"layer {layer} at ({x:.1f}, {y:.1f}) mm: no arm direction keeps the base clear of printed walls along the "
        f"{length:.1f} mm of wall from there (walls of this or lower layers, or another island, stand in its way): {why}"
    )


def _arc_clear(vertex, alpha0, alpha1, kin, blocked) -> bool:
    steps = max(2, int(abs(alpha1 - alpha0) / math.radians(2.0)) + 2)
    base = kin.base_for(np.tile(vertex, (steps, 1)), np.linspace(alpha0, alpha1, steps))
    return not shapely.contains_xy(blocked, base[:, 0], base[:, 1]).any()


def _clear(piece, direction, kin, blocked) -> bool:
    start, length, alpha0, alpha1 = piece
    u = np.linspace(0.0, length, 48)
    nozzle = start[None, :] + u[:, None] * np.array([math.cos(direction), math.sin(direction)])[None, :]
    base = kin.base_for(nozzle, alpha0 + (alpha1 - alpha0) * u / length)
    return not shapely.contains_xy(blocked, base[:, 0], base[:, 1]).any()


def _print_line(layer, start, direction, length, alpha0, alpha1, kin, z, feed, theta, phi_preferred) -> PrintLine:
    """A print line whose starting heading keeps the arm angle near ``phi_preferred`` and the turn from ``theta`` short."""
    line = PrintLine(layer=layer, start=start, direction=direction, length=length, alpha0=alpha0, alpha1=alpha1,
                     reach=kin.reach, z=z, feed_per_mm=feed, theta_hint=theta)
    first = float(line.state(np.array([0.0])).theta[0])
    best = _heading(first, alpha0, phi_preferred, theta)
    if abs(best - first) < 1e-6:
        return line
    return PrintLine(layer=layer, start=start, direction=direction, length=length, alpha0=alpha0, alpha1=alpha1,
                     reach=kin.reach, z=z, feed_per_mm=feed, theta_hint=best)


def _vertex(layer: int, vertex: np.ndarray, alpha_in: float, alpha_out: float, theta: float, kin: DiffDriveArm,
            z: float, phi_preferred: float) -> list[Move]:
    """Nozzle still at ``vertex``: from arm direction ``alpha_in`` to ``alpha_out`` (pivots and an arc-around)."""
    sweep = alpha_out - alpha_in
    if abs(sweep) <= ANGLE_EPS:
        return []
    sign = 1.0 if sweep > 0 else -1.0
    # The base circles the vertex along its heading, forward or backward, the arm across it.
    heading = _heading(alpha_in - sign * math.pi / 2, alpha_in, phi_preferred, theta)
    return _turn_in_place(layer, vertex, alpha_in, theta, heading, kin, z) + [
        ArcAround(layer, vertex.copy(), alpha_in, sweep, kin.reach, z, heading)]


def free_path(start: np.ndarray, goal: np.ndarray, blocked) -> list[np.ndarray]:
    """Shortest polyline from ``start`` to ``goal`` that stays out of ``blocked`` (a shapely area), both ends included.

    A visibility graph over the corners of ``blocked`` grown by a millimetre.
    """
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    if blocked is None or blocked.is_empty or not LineString([start, goal]).intersects(blocked):
        return [start, goal]
    for point, name in ((start, "start"), (goal, "end")):
        if blocked.contains(Point(point)):
            raise MsliceError(f"travel {name} ({point[0]:.1f}, {point[1]:.1f}) mm lies within the clearance of printed walls")
    grown = shapely.simplify(shapely.buffer(blocked, 1.0, join_style="mitre", mitre_limit=2.0), 0.3)
    corners = np.vstack([np.asarray(r.coords)[:-1] for p in getattr(grown, "geoms", [grown])
                         for r in [p.exterior, *p.interiors]])
    nodes = np.vstack([start, goal, corners])
    count = len(nodes)
    i, j = np.triu_indices(count, k=1)
    segments = shapely.linestrings(np.stack([nodes[i], nodes[j]], axis=1))
    shapely.prepare(blocked)
    visible = ~shapely.intersects(blocked, segments)
    graph: list[list[tuple[int, float]]] = [[] for _ in range(count)]
    for a, b in zip(i[visible].tolist(), j[visible].tolist()):
        d = float(np.linalg.norm(nodes[a] - nodes[b]))
        graph[a].append((b, d))
        graph[b].append((a, d))
    best = [math.inf] * count
    previous = [-1] * count
    best[0] = 0.0
    queue = [(0.0, 0)]
    while queue:
        d, a = heapq.heappop(queue)
        if a == 1:
            break
        if d > best[a]:
            continue
        for b, w in graph[a]:
            if d + w < best[b]:
                best[b], previous[b] = d + w, a
                heapq.heappush(queue, (d + w, b))
    if math.isinf(best[1]):
        raise MsliceError(
            f"no free path for the base from ({start[0]:.1f}, {start[1]:.1f}) to ({goal[0]:.1f}, {goal[1]:.1f}) mm: "
            "printed walls enclose one of them"
        )
    path, k = [], 1
    while k != -1:
        path.append(nodes[k])
        k = previous[k]
    return path[::-1]


def travel_moves(layer: int, here: Pose, target: Pose, blocked, kin: DiffDriveArm, settings: PrintSettingsForMotion,
                 retract: bool) -> list[Move]:
    """Lift (retracting), drive through free floor, turn arm and base into ``target``, lower (priming)."""
    moves: list[Move] = []
    high = max(here.z, target.z) + settings.z_hop
    retraction = settings.retract_length if retract else 0.0
    if high > here.z:
        moves.append(Lift(layer, here.base, here.theta, here.phi, kin.reach, here.z, high, -retraction))
    theta, phi = here.theta, here.phi
    try:
        path = free_path(here.base, target.base, blocked)
    except MsliceError as exc:
        raise MsliceError(f"layer {layer}: {exc}" if layer >= 0 else f"parking: {exc}") from None
    legs = [(a, b) for a, b in zip(path, path[1:]) if float(np.linalg.norm(b - a)) > 1e-9]
    drives = _sidestep(here.base, theta, target.base, target.theta, blocked, settings) if len(legs) == 1 else None
    if drives is None:
        drives, heading = [], theta
        for k, (a, b) in enumerate(legs):
            leg = b - a
            heading = _leg_heading(math.atan2(leg[1], leg[0]), heading, a, b if k == len(legs) - 1 else None,
                                   target.theta, settings)
            forward = math.cos(heading) * leg[0] + math.sin(heading) * leg[1] > 0
            drives.append((a, heading, float(np.linalg.norm(leg)) * (1.0 if forward else -1.0)))
    for a, heading, distance in drives:
        if abs(heading - theta) > ANGLE_EPS:
            moves.append(Pivot(layer, a, theta, heading - theta, phi, kin.reach, high, compensate=False, kind="travel"))
            theta = heading
        if abs(distance) > 1e-9:
            moves.append(Drive(layer, a, heading, distance, phi, kin.reach, high))
    # End exactly on the target's own heading and arm angle, so that both stay continuous.
    if abs(target.theta - theta) > ANGLE_EPS:
        moves.append(Pivot(layer, target.base, theta, target.theta - theta, phi, kin.reach, high, compensate=False,
                           kind="travel"))
        theta = target.theta
    if abs(target.phi - phi) > ANGLE_EPS:
        moves.append(ArmTurn(layer, target.base, theta, phi, target.phi - phi, kin.reach, high))
    if target.z < high:
        moves.append(Lift(layer, target.base, theta, target.phi, kin.reach, high, target.z, retraction))
    return moves


MOVE_OVERHEAD = 1.0
"""Time (s) counted for each travel move on top of its length over the top rate: the ramps up and down."""

SIDESTEP_TURNS = np.radians([2.0, 3.0, 5.0, 8.0, 12.0, 20.0, 30.0, 45.0, 60.0])
"""Headings (off the current one) tried for the slanted leg of a sidestep."""


def _sidestep(start: np.ndarray, theta: float, goal: np.ndarray, last: float, blocked,
              settings: PrintSettingsForMotion) -> list[tuple[np.ndarray, float, float]] | None:
    """A quicker way than turning to face the goal, where the goal lies beside the base and is to be reached
    with about the same heading (the next pass along a neighbouring wall): drive along the heading, turn by
    one of SIDESTEP_TURNS, drive slanted to the goal, turn to ``last``. Returns the two drives (start point,
    heading, signed distance; the final turn is the caller's); None where facing the goal is as quick.

    A differential-drive base cannot step sideways: facing a goal a millimetre to its side costs two quarter
    turns (a minute at 0.05 rad/s), while a slant of a few degrees costs seconds.
    """
    if not (math.isfinite(settings.drive_speed) and math.isfinite(settings.turn_speed)):
        return None
    offset = goal - start
    c, s = math.cos(theta), math.sin(theta)
    along, across = c * offset[0] + s * offset[1], -s * offset[0] + c * offset[1]
    if abs(across) < 1e-9:
        return None

    def cost(drives, turns):
        return (sum(abs(d) for d in drives) / settings.drive_speed + sum(abs(t) for t in turns) / settings.turn_speed
                + MOVE_OVERHEAD * (sum(abs(d) > 1e-9 for d in drives) + sum(abs(t) > ANGLE_EPS for t in turns)))

    raw = math.atan2(offset[1], offset[0])
    face = min((_nearest_branch(raw, theta, math.pi) + k * math.pi for k in (-1, 0, 1)), key=lambda h: abs(h - theta))
    best = cost([math.hypot(*offset)], [face - theta, last - face])
    found = None
    for turn in SIDESTEP_TURNS:
        # Forwards turned towards the goal's side, or backwards turned away from it.
        for heading in (theta + math.copysign(float(turn), across), theta - math.copysign(float(turn), across)):
            slant = across / math.sin(heading - theta)
            first = along - slant * math.cos(heading - theta)
            here = cost([first, slant], [heading - theta, last - heading])
            if here >= best:
                continue
            corner = start + first * np.array([c, s])
            route = LineString([start, corner, goal])
            if blocked is not None and not blocked.is_empty and route.intersects(blocked):
                continue
            if not (_pattern_in_image(corner, theta, heading, settings) and _pattern_in_image(goal, heading, last, settings)):
                continue
            best, found = here, [(start, theta, first), (corner, heading, slant)]
    return found


def _leg_heading(raw: float, theta: float, start: np.ndarray, end: np.ndarray | None, last: float,
                 settings: PrintSettingsForMotion) -> float:
    """The heading to drive a leg along, forwards or backwards: the least turn from ``theta`` at ``start`` whose
    pivot keeps the pattern in the image, and (the last leg, ending at ``end``) the final pivot to ``last`` too."""
    near = _nearest_branch(raw, theta, math.pi)
    options = sorted((near, near - math.pi, near + math.pi), key=lambda h: abs(h - theta))
    for heading in options:
        if _pattern_in_image(start, theta, heading, settings) and (
                end is None or _pattern_in_image(end, heading, last, settings)):
            return heading
    return options[0]


PATTERN_STEP = math.radians(2.0)
"""Heading step (rad) at which a pivot's pattern dots are checked against the image."""


def _pattern_in_image(base: np.ndarray, theta0: float, theta1: float, settings: PrintSettingsForMotion) -> bool:
    """Whether the pattern dots stay in the image while the base at ``base`` turns from ``theta0`` to ``theta1``."""
    if settings.image is None:
        return True
    theta = np.linspace(theta0, theta1, max(2, int(abs(theta1 - theta0) / PATTERN_STEP) + 2))
    dots = frame_to_floor(np.full(len(theta), base[0]), np.full(len(theta), base[1]), theta, settings.pattern_dots)
    return bool(shapely.contains_xy(settings.image, dots[..., 0].ravel(), dots[..., 1].ravel()).all())


def entry_pose(moves: Sequence[Move]) -> Pose:
    """The configuration a list of moves starts from."""
    s = moves[0].state(np.array([0.0]))
    return Pose(float(s.x[0]), float(s.y[0]), float(s.theta[0]), float(s.phi[0]), float(s.z[0]))


def material_outline(loops: Sequence[Loop], bead_width: float):
    """Floor area covered by the beads of ``loops``."""
    rings = [shapely.linearrings(np.vstack([l.points, l.points[:1]])) for l in loops]
    return shapely.union_all(shapely.buffer(rings, 0.5 * bead_width, quad_segs=4)) if rings else None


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


def plan_moves(walls: Sequence[LayerWalls], work: Sequence[Sequence[Sequence[Path]]], kin: DiffDriveArm,
               settings: PrintSettingsForMotion, homes: Sequence[Pose]) -> tuple[list[list[Block]], dict[int, float]]:
    """Every move of every robot, as blocks: per robot, per layer one per path, then parking at its home; and the
    wall (mm) that edge passes leave out, per layer index.

    ``work[k][r]`` are the paths robot r prints in the k-th layer. A robot
    with nothing to do in a layer goes home meanwhile (if it is not there).
    While printing, a base keeps clear of everything below and of the whole
    layer (any robot may have printed any of it by then); travel keeps clear
    of the same. With ``settings.edge_passes`` above 1, each run of that many
    layers with the same loops is printed loop by loop and edge by edge
    (:mod:`mslice.edgepass`); the paths of its first layer stand for all.
    """
    robots = len(homes)
    here = list(homes)
    blocks: list[list[Block]] = [[] for _ in range(robots)]
    printed = [False] * robots
    left_out: dict[int, float] = {}
    # Polygons approximate the round keep-out from inside; a millimetre more covers the chords.
    footprint = _Footprint(settings.bead_width, kin.keep_out + TRAVEL_MARGIN)
    for group in pass_groups(walls, settings.edge_passes):
        for position in group:
            footprint.add(walls[position].loops)
        blocked = footprint.blocked
        position, lw = group[0], walls[group[0]]
        layers = [PassLayer(walls[q].layer.index, walls[q].layer.z,
                            bead_area(settings.bead_width, walls[q].layer.height) / settings.filament_area) for q in group]
        for r in range(robots):
            paths = work[position][r]
            if not paths:
                trip = _park(lw.layer.index, here[r], homes[r], blocked, kin, settings)
                if trip:
                    blocks[r].append(Block(position, tuple(trip), opens_layer=True))
                    here[r] = _pose_after(trip[-1])
            for n, path in enumerate(paths):
                travel, body = _reach_and_print(path, lw, here[r], blocked, kin, settings, printed[r])
                if len(layers) > 1:
                    body, gaps = edge_pass_moves(body, layers, settings.bead_width)
                    for index, length in gaps.items():
                        left_out[index] = left_out.get(index, 0.0) + length
                shared = None if path.closed else (position, next(i for i, l in enumerate(lw.loops) if l is path.loop))
                for k, part in enumerate(_at_corners(travel + body)):
                    blocks[r].append(Block(position, part, opens_layer=n == 0 and k == 0, shared=shared))
                here[r] = _pose_after(body[-1])
                printed[r] = True
    for r in range(robots):
        park = _park(-1, here[r], homes[r], footprint.blocked, kin, settings)
        if park:
            blocks[r].append(Block(-1, tuple(park)))
    return blocks, left_out


def _at_corners(moves: Sequence[Move]) -> list[tuple[Move, ...]]:
    """Moves cut before each corner move that follows printing: there the nozzle rests on a vertex, not
    extruding, and a robot may wait for another."""
    parts: list[list[Move]] = [[]]
    for move in moves:
        if parts[-1] and move.kind in ("arc", "pivot") and parts[-1][-1].extruding:
            parts.append([])
        parts[-1].append(move)
    return [tuple(p) for p in parts]


def _park(layer: int, here: Pose, home: Pose, blocked, kin: DiffDriveArm, settings: PrintSettingsForMotion) -> list[Move]:
    """The trip home from ``here``, ending with the arm at its home angle (none if already there)."""
    branches = [home.phi + 2 * math.pi * k for k in range(-2, 3)]
    phi = min((b for b in branches if kin.phi_min - 1e-9 <= b <= kin.phi_max + 1e-9), key=lambda b: abs(b - here.phi),
              default=here.phi)
    if (np.linalg.norm(here.base - home.base) < 1e-6 and abs(_wrap(here.theta - home.theta)) < 1e-9
            and abs(phi - here.phi) < 1e-9):
        return []
    park = Pose(home.x, home.y, _nearest_branch(home.theta, here.theta, 2 * math.pi), phi, here.z)
    return travel_moves(layer, here, park, blocked, kin, settings, retract=True)


def _reach_and_print(path: Path, lw: LayerWalls, here: Pose, blocked, kin: DiffDriveArm,
                     settings: PrintSettingsForMotion, retract: bool) -> tuple[list[Move], list[Move]]:
    """Travel to ``path`` and print it with the least turning on the way and in its first print move: driving it
    forwards or backwards, and (an open path starting near) with the arm turned at its start so that the base only
    drives along its heading."""
    options = []
    failure = None

    def attempt(backwards: bool, entry: float | None) -> None:
        nonlocal failure
        try:
            body = loop_moves(path, lw.layer.z, lw.layer.height, kin, settings, here.theta, here.phi, blocked,
                              backwards=backwards, entry_alpha=entry)
        except MsliceError as exc:
            failure = failure or exc
            return
        travel = travel_moves(lw.layer.index, here, entry_pose(body), blocked, kin, settings, retract=retract)
        lead = next((k for k, m in enumerate(body) if m.extruding), len(body))
        options.append((_turning(travel + body[:lead + 1]), len(options), travel, body))

    for backwards in (False, True):
        attempt(backwards, None)
    if not path.closed and options and min(option[0] for option in options) > ENTRY_TURN:
        for entry in _entry_alphas(path, here, kin):
            for backwards in (False, True):
                attempt(backwards, entry)
    if not options:
        raise failure
    _, _, travel, body = min(options, key=lambda option: option[:2])
    return travel, body


EXIT_TURN = math.radians(10.0)
"""Arm turn from a right angle at an open path's end: the base ends reach * (1 - cos) nearer the wall, so that a
pass along the next wall in (a bead or two further) starts by driving along the heading, not by pivoting. The arm
turns the way that makes the base run ahead of the nozzle: turned the other way over a short blend, the base
nearly stops and its heading swings round (a 10 deg turn over 37 mm turned it by 67 deg, 30 s)."""

EXIT_BLEND = 40.0
"""Length (mm) of wall at an open path's end over which the arm turns by EXIT_TURN."""

ENTRY_TURN = 0.1
"""Turning (rad) on the way to an open path above which starting it with the arm turned is tried too."""


def _entry_alphas(path: Path, here: Pose, kin: DiffDriveArm) -> list[float]:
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
        if abs(_wrap(alpha - perpendicular)) <= float(DEVIATIONS.max()):
            found.append(alpha)
    return found


HEADING_SAMPLES = 65
"""Points along a print move at which its heading is read, for :func:`_turning`."""


def _turning(moves: Sequence[Move]) -> float:
    """Total angle (rad) the base and arm turn in ``moves``: what makes travel slow. A print move counts the
    turns of its heading, which an arm blending fast along a short wall swings round."""
    total = 0.0
    for m in moves:
        if isinstance(m, (Pivot, ArmTurn)):
            total += m.length
        elif m.extruding:
            theta = m.state(np.linspace(0.0, m.length, HEADING_SAMPLES)).theta
            total += float(np.abs(np.diff(theta)).sum())
    return total


class _Footprint:
    """The floor printed so far, and where the base centre may not go because of it.

    Walls stacked on the same walls below add nothing to the footprint, so new
    material already covered (within FOOTPRINT_TOLERANCE) is not merged again:
    polygon unions of long curved walls are the costliest step of planning.
    """

    def __init__(self, bead_width: float, grow: float):
        self.bead_width, self.grow = bead_width, grow
        self.printed = None
        self.blocked = None
        self.covered = None

    def _merged(self, loops: Sequence[Loop]):
        bead = material_outline(loops, self.bead_width)
        if bead is None or (self.covered is not None and shapely.covers(self.covered, bead)):
            return self.printed, False
        return (bead if self.printed is None else shapely.union(self.printed, bead)), True

    def _grown(self, area, distance):
        grown = shapely.buffer(area, distance, quad_segs=8)
        shapely.prepare(grown)
        return grown

    def add(self, loops: Sequence[Loop]) -> None:
        """Count ``loops`` as printed."""
        area, changed = self._merged(loops)
        if changed:
            self.printed = area
            self.blocked = self._grown(area, self.grow + FOOTPRINT_TOLERANCE)
            self.covered = self._grown(area, FOOTPRINT_TOLERANCE)


FOOTPRINT_TOLERANCE = 0.05
"""New walls within this distance (mm) of printed ones add nothing to the footprint; clearances grow by it."""
