"""Corners: what the robot does where the nozzle stands on a vertex between two pieces of wall.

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
"""

from __future__ import annotations

import math

import numpy as np

from ..constants import NO_TURN, SAME_POINT, SHORTEST_PIECE
from ..errors import MsliceError
from .arcs import arc_run
from .kinematics import Kinematics
from .lines import line_clear
from .move import Move, MoveKind
from .moves import ArcAround, Pivot
from .path import Path, PrintSettingsForMotion


def bisectors(path: Path, turns: np.ndarray, perpendicular: np.ndarray, away: np.ndarray, sweeps: dict[int, float],
              kin: Kinematics, bead_width: float) -> dict[int, float]:
    """The arm direction at each corner bulging away from the base (``away``) that no sweep turns: the corner's
    bisector. Raises :class:`MsliceError` where the base, standing there, cannot keep clear of the walls."""
    need = kin.keep_out + 0.5 * bead_width
    found = {}
    for i in np.flatnonzero(away):
        if i in sweeps:
            continue
        best = kin.reach * math.cos(0.5 * turns[i])
        if best < need - SAME_POINT:
            x, y = path.points[i]
            reach = need / math.cos(0.5 * turns[i])
            raise MsliceError(
                f"layer {path.layer} at ({x:.1f}, {y:.1f}) mm: a corner turning {math.degrees(abs(turns[i])):.1f} deg "
                f"away from the base is too sharp from that side: with reach {kin.reach:g} mm the base centre stays at "
                f"most {best:.1f} mm from the walls, it needs {need:.1f} mm (base radius + clearance + half a bead); "
                f"a reach of {reach:.1f} mm or a clearance of {max(kin.clearance - (need - best), 0):.1f} mm would make "
                "it possible"
            )
        found[i] = perpendicular[i] - 0.5 * turns[i]
    return found


def sweep_corners(path: Path, turns, away, lengths, edges: int, kin: Kinematics,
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
        end = arc_run(points, turns, e, settings.arc_tolerance, edges) if lengths[e] > SAME_POINT else None
        if end is None:
            e += 1
        else:
            curved.update(range(e, end))
            e = end
    sweeps = {int(i): kin.reach * math.tan(0.5 * abs(float(turns[i]))) for i in np.flatnonzero(away)
              if (i - 1) % n not in curved and i not in curved}
    for e in range(edges):
        cut_in, cut_out = sweeps.get(e, 0.0), sweeps.get((e + 1) % n, 0.0)
        if cut_in + cut_out < lengths[e] - SHORTEST_PIECE:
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


def overprinted(vertex: np.ndarray, turn: float, settings: PrintSettingsForMotion) -> bool:
    """Whether the corner at ``vertex`` gets an overprint pass."""
    if settings.overprint_length <= 0 or abs(turn) < settings.overprint_angle:
        return False
    return all(math.hypot(vertex[0] - x, vertex[1] - y) > OVERPRINT_SKIP_RADIUS for x, y in settings.overprint_skip)


OVERPRINT_SKIP_RADIUS = 5.0
"""A corner within this distance (mm) of an ``overprint_skip`` point gets no overprint."""


def overprint(layer, vertex, direction, length, alpha, kin, z, feed, theta, passes, blocked) -> list[Move]:
    """Back along the wall from ``vertex`` and forward again, ``passes`` times, laying extra material.

    The arm keeps its direction, so the base drives backwards and forwards along
    a straight track; nothing is added where that track is not clear.
    """
    if length <= SHORTEST_PIECE:
        return []
    back = vertex - length * np.array([math.cos(direction), math.sin(direction)])
    held = alpha - theta
    out = kin.line(layer, vertex, direction + math.pi, length, alpha, alpha, z, feed, theta, held, MoveKind.OVERPRINT)
    home = kin.line(layer, back, direction, length, alpha, alpha, z, feed, theta, held, MoveKind.OVERPRINT)
    if blocked is not None and not line_clear((back, length, alpha, alpha), direction, kin, blocked):
        return []
    heading = float(out.state(np.array([0.0])).theta[0])
    return turn_in_place(layer, vertex, alpha, theta, heading, kin, z) + [out, home] * passes


def turn_in_place(layer, nozzle, alpha, theta, heading, kin, z) -> list[Move]:
    """A compensated pivot from ``theta`` to ``heading`` with the nozzle still at ``nozzle`` (none if already there)."""
    if abs(heading - theta) <= NO_TURN:
        return []
    return [Pivot(layer, kin.base_for(nozzle, alpha)[0], theta, heading - theta, alpha - theta, kin.reach, z, compensate=True)]


def vertex_moves(layer: int, vertex: np.ndarray, alpha_in: float, alpha_out: float, theta: float, kin: Kinematics,
                 z: float, phi_preferred: float) -> list[Move]:
    """Nozzle still at ``vertex``: from arm direction ``alpha_in`` to ``alpha_out`` (pivots and an arc-around)."""
    sweep = alpha_out - alpha_in
    if abs(sweep) <= NO_TURN:
        return []
    sign = 1.0 if sweep > 0 else -1.0
    # The base circles the vertex along its heading, forward or backward, the arm across it.
    heading = kin.heading(alpha_in - sign * math.pi / 2, alpha_in, phi_preferred, theta)
    return turn_in_place(layer, vertex, alpha_in, theta, heading, kin, z) + [
        ArcAround(layer, vertex.copy(), alpha_in, sweep, kin.reach, z, heading)]

