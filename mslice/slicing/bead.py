"""The bead: its cross-section, and how much filament a length of it takes.

One definition serves every stage that turns path length into material (the
G-code writer, the job report, and later the extrusion schedule), so volumes
agree everywhere.
"""

from __future__ import annotations

import math


def bead_area(width: float, height: float) -> float:
    """Cross-section of a bead (mm^2): a rectangle with semicircular sides, as slicers model it.

    ``width`` must be at least ``height``; the profile loader guarantees that.
    """
    return (width - height) * height + math.pi * height * height / 4.0


def filament_length(volume: float, filament_diameter: float) -> float:
    """Length of filament (mm) that holds ``volume`` (mm^3)."""
    return volume / (math.pi * filament_diameter * filament_diameter / 4.0)
