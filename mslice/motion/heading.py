"""Which way a differential-drive base faces: the heading to drive along, and how much a run of moves turns."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..constants import TURNING_SAMPLES
from ..geometry import nearest_branch, wrap_angle
from .move import Move


def choose_heading(raw: float, alpha: float, phi_preferred: float, current: float) -> float:
    """The heading ``raw + k * pi`` to drive along: the arm angle alpha - heading as near ``phi_preferred``
    (modulo a turn) as the choice allows, and of those the one nearest ``current``."""
    base = nearest_branch(raw, current, math.pi)
    options = [base + k * math.pi for k in (-2, -1, 0, 1, 2)]
    return min(options, key=lambda h: (round(abs(wrap_angle(alpha - h - phi_preferred)), 6), abs(h - current)))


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
