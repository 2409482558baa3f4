"""The bead: its cross-section, and how much filament a length of it takes.

One definition serves every stage that turns path length into material (the
G-code writers, motion planning, the checker and the job report), so volumes
agree everywhere.
"""

from __future__ import annotations

import math


def bead_area(width: float, height: float) -> float:
    """Cross-section of a bead (mm^2): a rectangle with semicircular sides, as slicers model it.

    ``width`` must be at least ``height``; the profile loader guarantees that.
    """
    return (width - height) * height + math.pi * height * height / 4.0


def filament_area(diameter: float) -> float:
    """Cross-section (mm^2) of filament of ``diameter`` mm."""
    return math.pi * diameter**2 / 4


def filament_length(volume: float, diameter: float) -> float:
    """Length of filament (mm) of ``diameter`` that holds ``volume`` (mm^3)."""
    return volume / filament_area(diameter)


def filament_per_mm(width: float, height: float, diameter: float) -> float:
    """Filament (mm) a bead of ``width`` and ``height`` takes per mm of wall."""
    return bead_area(width, height) / filament_area(diameter)
