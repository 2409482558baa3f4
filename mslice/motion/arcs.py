"""Curved runs of wall fitted with circular arcs, along which the whole robot turns rigidly about the arc's centre.

A run of vertices that all turn the same way by a little (or not at all)
is one arc where a circle through its ends passes within the arc tolerance
of its vertices and of the middles of its edges; the nozzle then runs the
circle (``PrintArc``) with the arm at a fixed angle to the tangent, and the
base drives a concentric circle at constant speed and turn rate.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import shapely

from ..constants import ARC_CLEARANCE_SAMPLES, SAME_POINT, STRAIGHT_TURN
from ..geometry import nearest_branch, wrap_angle
from .kinematics import Kinematics
from .lines import DEVIATIONS, arc_clear
from .moves import PrintArc

MAX_ARC_TURN = math.radians(12.0)
"""Vertices turning less than this, all the same way, may belong to one fitted arc."""

MAX_ARC_SWEEP = math.radians(270.0)
"""Most a fitted arc may turn in all."""


def arc_run(points: np.ndarray, turns: np.ndarray, start: int, tolerance: float, edges: int) -> int | None:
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
        fit = fit_arc(points, start, int(ends[k]))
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


def fit_arc(points: np.ndarray, start: int, end: int):
    """Circle through points ``start`` and ``end`` (mod n) closest to those between: (centre, radius, worst gap)."""
    n = len(points)
    idx = np.arange(start, end + 1) % n
    a, b = points[idx[0]], points[idx[-1]]
    chord = b - a
    length = float(np.linalg.norm(chord))
    if length < SAME_POINT:
        return None
    mid = 0.5 * (a + b)
    normal = np.array([-chord[1], chord[0]]) / length
    inner = points[idx[1:-1]]
    rel = inner - mid
    h2 = 0.25 * length * length
    along = rel @ normal
    if float(np.dot(along, along)) < SAME_POINT**2:
        return None
    t = float(np.dot(np.einsum("ij,ij->i", rel, rel) - h2, along) / (2.0 * np.dot(along, along)))
    centre = mid + t * normal
    radius = math.sqrt(h2 + t * t)
    # Gaps at the vertices and at the middles of the edges (the chords bulge least there).
    probes = np.vstack([points[idx], 0.5 * (points[idx[:-1]] + points[idx[1:]])])
    gap = float(np.abs(np.linalg.norm(probes - centre, axis=1) - radius).max())
    return centre, radius, gap


SLOWEST_BASE = 0.05
"""mm of base travel per mm of nozzle below which an arc's arm angle is not taken: the base would all but stand
while its heading swings."""


def print_arc(layer, points, start, end, side, direction, alpha_before, kin, z, feed, theta, blocked, prefer=(),
               exit_turn=0.0):
    """The fitted arc from vertex ``start`` to ``end`` as a PrintArc, arm turned as little as keeps the base clear.

    ``prefer``: arm directions at its start tried first; ``exit_turn``: the
    arm turned by this first (an open path's end, see EXIT_TURN).
    """
    n = len(points)
    centre, radius, _ = fit_arc(points, start, end)
    idx = np.arange(start, end + 1) % n
    rel = points[idx] - centre
    psi = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
    sweep = float(psi[-1] - psi[0])
    sign = 1.0 if sweep >= 0 else -1.0
    # Keep the branch of the tangent near the straight edge's direction, so alpha stays continuous.
    psi0 = nearest_branch(float(psi[0]), direction - sign * math.pi / 2, 2 * math.pi)
    square = PrintArc(layer, centre, radius, psi0, sweep, side * math.pi / 2, kin.reach, z, feed, theta)
    first = []
    for entry in prefer:
        if entry is None:
            first.append(exit_turn)
            continue
        turn = wrap_angle(entry - float(square.alpha_at(0.0)))
        if abs(turn) <= float(DEVIATIONS.max()):
            first.append(turn)
    if exit_turn and not prefer:
        first.append(exit_turn)
    for deviation in first + list(DEVIATIONS):
        arc = PrintArc(layer, centre, radius, psi0, sweep, side * math.pi / 2 + float(deviation), kin.reach, z, feed, theta)
        alpha0 = float(arc.alpha_at(0.0))
        b = arc.base_velocity()
        if float(np.linalg.norm(b)) < SLOWEST_BASE:
            continue
        if blocked is not None:
            if alpha_before is not None and not arc_clear(points[start], alpha_before, alpha0, kin, blocked):
                continue
            s = arc.state(np.linspace(0.0, arc.length, ARC_CLEARANCE_SAMPLES))
            if shapely.contains_xy(blocked, s.x, s.y).any():
                continue
        return arc
    return None


def turned(arc: PrintArc, kin: Kinematics, theta: float, phi_preferred: float) -> PrintArc:
    """The arc with the starting heading the robot kind takes for it, coming from ``theta``."""
    b = arc.base_velocity()
    heading = kin.heading(math.atan2(b[1], b[0]), float(arc.alpha_at(0.0)), phi_preferred, theta)
    return dataclasses.replace(arc, theta0=heading)

