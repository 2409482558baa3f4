"""Straight pieces of wall: which way the arm points along them, cut into the print lines that lay them.

Along a straight piece the arm direction alpha is at a right angle to the
wall, turned by up to 60 deg (DEVIATIONS) where that keeps the base clear of
printed walls; where an end of the piece is a corner that bulges away from
the base, the base must stand on the corner's bisector there, so alpha
blends towards it over as long a share of the piece as stays clear.
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from ..constants import TURN_CHECK_STEP, CLEARANCE_SAMPLES, NO_TURN, SAME_POINT
from ..errors import MsliceError

BLEND_FRACTIONS = (1.0, 0.7, 0.5, 0.35, 0.25, 0.15, 0.08)
"""Shares of a wall piece over which alpha may blend towards a corner's bisector, longest first."""

DEVIATIONS = np.radians([0, 10, -10, 20, -20, 30, -30, 45, -45, 60, -60])
"""Turns of the arm away from a right angle to the wall that may keep the base clear, least first."""


def edge_pieces(layer, start, direction, length, alpha_start, perpendicular, alpha_end, alpha_before, kin, blocked,
                 shares=BLEND_FRACTIONS, hold: str | None = None):
    """Split a straight piece of wall into print lines, (start, length, alpha0, alpha1) each.

    Along the piece alpha is at a right angle to the wall, turned by as little
    as keeps the base out of ``blocked``. Where an end is a corner that bulges
    away from the base, alpha must be the corner's bisector there (``alpha_start``,
    ``alpha_end``) and blends over as long a share of the piece as stays clear.
    The arc-around from ``alpha_before`` at the start vertex must stay clear too.
    ``hold``: alpha first stays all along the piece as it starts ("start": a corner's bisector, or as it came) or
    as it ends ("end": the next corner's bisector), where that is within the largest deviation, so that the base
    drives parallel to the wall over the piece, not across its track as alpha blends.
    """
    d = np.array([math.cos(direction), math.sin(direction)])
    # Where the start is free, alpha may also go on as it came and blend from there.
    starts = [None] if alpha_start is not None or alpha_before is None else [None, alpha_before]
    deviations = DEVIATIONS
    held = {"start": alpha_start if alpha_start is not None else alpha_before, "end": alpha_end}.get(hold)
    if held is not None and abs(held - perpendicular) <= float(DEVIATIONS.max()) + NO_TURN:
        deviations = np.concatenate([[held - perpendicular], DEVIATIONS])
    for deviation, carried in ((dev, c) for c in starts for dev in deviations):
        middle = perpendicular + float(deviation)
        first = alpha_start if alpha_start is not None else (middle if carried is None else carried)
        last = middle if alpha_end is None else alpha_end
        if blocked is not None and alpha_before is not None and not arc_clear(start, alpha_before, first, kin, blocked):
            continue
        blend_in, blend_out = abs(first - middle) > NO_TURN, abs(last - middle) > NO_TURN
        for fraction in shares if (blend_in or blend_out) else (1.0,):
            share = fraction / 2 if blend_in and blend_out else fraction
            cuts = [0.0, share * length if blend_in else 0.0, length - (share * length if blend_out else 0.0), length]
            alphas = [first, middle, middle, last]
            pieces = [(start + a * d, b - a, alphas[k], alphas[k + 1])
                      for k, (a, b) in enumerate(zip(cuts, cuts[1:])) if b - a > SAME_POINT]
            if blocked is None or all(line_clear(p, direction, kin, blocked) for p in pieces):
                return pieces
    x, y = start
    u = np.linspace(0.0, length, CLEARANCE_SAMPLES)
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


def arc_clear(vertex, alpha0, alpha1, kin, blocked) -> bool:
    """Whether the base stays out of ``blocked`` while the arm, nozzle on ``vertex``, turns from ``alpha0`` to ``alpha1``."""
    steps = max(2, int(abs(alpha1 - alpha0) / TURN_CHECK_STEP) + 2)
    base = kin.base_for(np.tile(vertex, (steps, 1)), np.linspace(alpha0, alpha1, steps))
    return not shapely.contains_xy(blocked, base[:, 0], base[:, 1]).any()


def line_clear(piece, direction, kin, blocked) -> bool:
    """Whether the base stays out of ``blocked`` along a piece (start, length, alpha0, alpha1) of wall."""
    start, length, alpha0, alpha1 = piece
    u = np.linspace(0.0, length, CLEARANCE_SAMPLES)
    nozzle = start[None, :] + u[:, None] * np.array([math.cos(direction), math.sin(direction)])[None, :]
    base = kin.base_for(nozzle, alpha0 + (alpha1 - alpha0) * u / length)
    return not shapely.contains_xy(blocked, base[:, 0], base[:, 1]).any()
