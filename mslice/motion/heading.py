"""Which way a differential-drive base faces: the heading to drive along, and how much a run of moves turns."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..constants import TURNING_SAMPLES
from ..geometry import nearest_branch, wrap_angle
from .move import Move


def choose_heading(raw: float, alpha: float, phi_preferred: float, current: float, alpha_end: float | None = None,
                   turn: float = 0.0) -> float:
    """The heading ``raw + k * pi`` to drive along: the arm angle alpha - heading as near ``phi_preferred``
    (modulo a turn) as the choice allows, and of those the one nearest ``current``. A move whose arm ends along
    ``alpha_end``, its heading turned by ``turn``, counts how far the arm is off at both ends: one that starts with
    the arm along its track (blending from a corner's bisector) is otherwise as near either way at its start, and
    may end with the arm on the wrong side all along the wall."""
    base = nearest_branch(raw, current, math.pi)
    options = [base + k * math.pi for k in (-2, -1, 0, 1, 2)]

    def off(h: float) -> float:
        start = abs(wrap_angle(alpha - h - phi_preferred))
        return round(start + (0.0 if alpha_end is None else abs(wrap_angle(alpha_end - h - turn - phi_preferred))), 6)

    return min(options, key=lambda h: (off(h), abs(h - current)))


def turning(moves: Sequence[Move]) -> float:
    """Total angle (rad) the base and arm turn in ``moves``: what makes travel slow. A print move counts the
    turns of its heading, which an arm blending fast along a short wall swings round."""
    total = 0.0
    for m in moves:
        if m.in_place:
            total += m.length
        elif m.extruding:
            theta = m.state(np.linspace(0.0, m.length, TURNING_SAMPLES)).theta
            total += float(np.abs(np.diff(theta)).sum())
    return total
