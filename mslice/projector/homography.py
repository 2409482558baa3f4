"""The projector's mapping: floor millimetres to projector pixels through a homography.

The homography comes from the profile, either as a 3x3 matrix or from the
floor positions of the image's four corners (top-left, top-right,
bottom-right, bottom-left), which a person can measure with a tape. Pixel
(0, 0) is the top-left corner of the top-left pixel; pixel centres sit at
half-integers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..constants import CORNER_FIT, HOMOGRAPHY_RANK, PIXEL_SIZE_GRID, SINGULAR
from ..errors import MsliceError
from ..profile import ProjectorSettings


@dataclass(frozen=True, eq=False)
class Homography:
    """``matrix`` maps floor (x, y, 1) in mm to projector (u, v, w) with pixel = (u/w, v/w)."""

    matrix: np.ndarray

    def to_pixels(self, points) -> np.ndarray:
        """Projector pixels (n, 2) of floor points (n, 2) in mm."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        h = np.column_stack([p, np.ones(len(p))]) @ self.matrix.T
        return h[:, :2] / h[:, 2:3]

    def to_floor(self, pixels) -> np.ndarray:
        """Floor points (n, 2) in mm of projector pixels (n, 2)."""
        q = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        h = np.column_stack([q, np.ones(len(q))]) @ np.linalg.inv(self.matrix).T
        return h[:, :2] / h[:, 2:3]

    def pixel_size(self, resolution: tuple[int, int]) -> tuple[float, float, float]:
        """Floor size (mm) of one pixel's side: smallest, mean and largest over the image."""
        w, h = resolution
        u, v = np.meshgrid(np.linspace(0.5, w - 0.5, PIXEL_SIZE_GRID), np.linspace(0.5, h - 0.5, PIXEL_SIZE_GRID))
        centres = np.column_stack([u.ravel(), v.ravel()])
        right = self.to_floor(centres + [1.0, 0.0]) - self.to_floor(centres)
        down = self.to_floor(centres + [0.0, 1.0]) - self.to_floor(centres)
        sides = np.concatenate([np.linalg.norm(right, axis=1), np.linalg.norm(down, axis=1)])
        return float(sides.min()), float(sides.mean()), float(sides.max())


def fit_homography(floor_corners, resolution: tuple[int, int]) -> Homography:
    """The homography that puts the image corners on the given floor points (mm).

    ``floor_corners``: (4, 2) floor positions of the image's top-left,
    top-right, bottom-right and bottom-left corners.
    """
    floor = np.asarray(floor_corners, dtype=np.float64).reshape(4, 2)
    w, h = resolution
    image = np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])
    rows = []
    for (x, y), (u, v) in zip(floor, image):
        rows.append([x, y, 1, 0, 0, 0, -u * x, -u * y, -u])
        rows.append([0, 0, 0, x, y, 1, -v * x, -v * y, -v])
    a = np.array(rows)
    _, s, vt = np.linalg.svd(a)
    if s[-2] < HOMOGRAPHY_RANK * s[0]:
        raise MsliceError("the four floor corners do not define a projection (three of them lie on one line)")
    matrix = vt[-1].reshape(3, 3)
    matrix = matrix / matrix[2, 2]
    mapped = Homography(matrix).to_pixels(floor)
    if not np.allclose(mapped, image, atol=CORNER_FIT * max(w, h)):
        raise MsliceError("the four floor corners do not define a projection")
    _check_orientation(floor)
    return Homography(matrix)


def _check_orientation(floor: np.ndarray) -> None:
    """The corners must go round the image in order (no crossing edges)."""
    edges = np.roll(floor, -1, axis=0) - floor
    cross = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    if not ((cross > 0).all() or (cross < 0).all()):
        raise MsliceError("the floor corners must be given in order round the image: top-left, top-right, "
                          "bottom-right, bottom-left (they cross or fold)")


def homography_for(projector: ProjectorSettings) -> Homography:
    """The profile's homography: its matrix if given, else fitted to its floor corners."""
    if projector.homography:
        matrix = np.asarray(projector.homography, dtype=np.float64)
        if matrix.shape != (3, 3):
            raise MsliceError(f"[projector] homography must be 3 rows of 3 numbers, got shape {matrix.shape}")
        if abs(np.linalg.det(matrix)) < SINGULAR:
            raise MsliceError("[projector] homography is singular")
        return Homography(matrix / matrix[2, 2] if matrix[2, 2] != 0 else matrix)
    return fit_homography(projector.floor_corners, projector.resolution)
