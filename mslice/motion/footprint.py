"""The floor printed so far, and where a base centre may not go because of it."""

from __future__ import annotations

from typing import Sequence

import shapely

from ..geometry import closed
from ..slicing.walls import Loop

FOOTPRINT_TOLERANCE = 0.05
"""New walls within this distance (mm) of printed ones add nothing to the footprint; clearances grow by it."""

TRAVEL_MARGIN = 1.0
"""Extra distance (mm) travel keeps beyond the clearance: polygons approximate the round keep-out from inside, and a
millimetre more covers the chords."""

SHADE_MARGIN = 0.5
"""Extra distance (mm) the pattern dots keep from printed material: polygons approximate round outlines from inside,
and dots move a little between the poses at which planning tests them."""


def material_outline(loops: Sequence[Loop], bead_width: float):
    """Floor area covered by the beads of ``loops``."""
    rings = [shapely.linearrings(closed(l.points)) for l in loops]
    return shapely.union_all(shapely.buffer(rings, 0.5 * bead_width, quad_segs=4)) if rings else None


class Footprint:
    """The floor printed so far, and where the base centre may not go because of it.

    Walls stacked on the same walls below add nothing to the footprint, so new
    material already covered (within FOOTPRINT_TOLERANCE) is not merged again:
    polygon unions of long curved walls are the costliest step of planning.
    """

    def __init__(self, bead_width: float, grow: float, dot_radius: float = 0.0):
        self.bead_width, self.grow, self.dot_radius = bead_width, grow, dot_radius
        self.printed = None
        self.blocked = None
        self.covered = None
        self.shade = None
        """Where a pattern dot's centre may not go: the printed floor grown by a dot's radius and SHADE_MARGIN."""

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
            self.shade = self._grown(area, self.dot_radius + SHADE_MARGIN)

