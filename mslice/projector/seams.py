"""Where two projectors' images overlap, how well their fits agree: the check a tiled floor's calibration needs.

A robot handed from one projector to the other sees its pattern jump by how
far apart the two put the same floor point. Two things tell that from the
surveys. A floor mark measured under both projectors (a point of each
survey, within SAME_MARK of each other) is drawn by each where its own fit
puts it: the distance between
the two is the misregistration there, measured. Everywhere else in the
overlap, each fit's own uncertainty (its survey's scatter carried through the
fit) bounds how far it may put a point from the truth, and the two together
how far apart the projectors may draw it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from .homography import PointFit

SEAM_TOLERANCE = 0.3
"""px. How far apart two projectors may put the same floor point: far under a pixel, so that a pattern handed over
does not visibly jump (0.3 px is 0.9 mm of the prototype's floor)."""

SAME_MARK = 20.0
"""mm. Floor points of two surveys this close are taken for the same mark measured under both projectors (marks are
laid well apart; two readings of one mark differ by the tapes' error, which is what the check is to find)."""

OVERLAP_GRID = 20.0
"""mm. Spacing of the floor points at which the fits' uncertainties are set against each other in an overlap."""


@dataclass(frozen=True)
class Seam:
    """Two tiles' overlap (tiles from 0): its area (mm^2); the marks measured under both, each as (x, y, mm apart, px
    apart); and the fits' combined uncertainty there, median and largest over the overlap (mm and px)."""

    tiles: tuple[int, int]
    area: float
    marks: tuple[tuple[float, float, float, float], ...]
    spread_mm: tuple[float, float]
    spread_px: tuple[float, float]

    @property
    def worst_px(self) -> float:
        """The larger of the worst measured mark and the largest uncertainty (px)."""
        return max([self.spread_px[1]] + [m[3] for m in self.marks])


def seams(fits: list[PointFit], surveys: list[tuple[np.ndarray, np.ndarray]], resolution: tuple[int, int]
          ) -> list[Seam]:
    """Every pair of tiles whose fitted images overlap, checked (``surveys``: each tile's floor points and pixels)."""
    width, height = resolution
    corners = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
    images = [shapely.polygons(f.homography.to_floor(corners)) for f in fits]
    out = []
    for a in range(len(fits)):
        for b in range(a + 1, len(fits)):
            overlap = shapely.intersection(images[a], images[b])
            if overlap.area <= 0.0:
                continue
            out.append(_seam(a, b, overlap, fits, surveys))
    return out


def _seam(a: int, b: int, overlap, fits: list[PointFit], surveys) -> Seam:
    fa, fb = fits[a], fits[b]
    marks = []
    (floor_a, pixels_a), (floor_b, pixels_b) = surveys[a], surveys[b]
    for i, point in enumerate(floor_a):
        near = np.linalg.norm(floor_b - point, axis=1)
        j = int(np.argmin(near))
        if near[j] > SAME_MARK or i in fa.outliers or j in fb.outliers:
            continue
        where_a = fa.homography.to_floor(pixels_a[i:i + 1])[0]
        where_b = fb.homography.to_floor(pixels_b[j:j + 1])[0]
        apart_px = float(np.linalg.norm(fa.homography.to_pixels(where_b[None])[0] - pixels_a[i]))
        marks.append((float(point[0]), float(point[1]), float(np.linalg.norm(where_a - where_b)), apart_px))
    x0, y0, x1, y1 = overlap.bounds
    xs, ys = np.meshgrid(np.arange(x0, x1 + OVERLAP_GRID, OVERLAP_GRID), np.arange(y0, y1 + OVERLAP_GRID, OVERLAP_GRID))
    grid = np.column_stack([xs.ravel(), ys.ravel()])
    grid = grid[shapely.contains_xy(overlap, grid[:, 0], grid[:, 1])]
    if len(grid) == 0:
        grid = shapely.get_coordinates(overlap.representative_point())
    spread = np.hypot(fa.floor_spread(fa.homography.to_pixels(grid)), fb.floor_spread(fb.homography.to_pixels(grid)))
    size = _pixel_size(fa, grid)
    return Seam((a, b), float(overlap.area), tuple(marks), (float(np.median(spread)), float(spread.max())),
                (float(np.median(spread / size)), float((spread / size).max())))


def _pixel_size(fit: PointFit, floor: np.ndarray) -> np.ndarray:
    """The floor size (mm) of one of the fit's pixels at each floor point."""
    pixels = fit.homography.to_pixels(floor)
    step = fit.homography.to_floor(pixels + [1.0, 0.0]) - fit.homography.to_floor(pixels)
    return np.linalg.norm(step, axis=1)
