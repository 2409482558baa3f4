"""The projector's mapping: floor millimetres to projector pixels through a homography.

The homography comes from the profile, either as a 3x3 matrix or from the
floor positions of the image's four corners (top-left, top-right,
bottom-right, bottom-left), which a person can measure with a tape. More
measured points than four (:func:`fit_points`) give a least-squares fit, each
point's residual, and the points that disagree with the others named. Pixel
(0, 0) is the top-left corner of the top-left pixel; pixel centres sit at
half-integers.
"""

from __future__ import annotations

import math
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


OUTLIER_SIGMAS = 6.0
"""A measured point this many times the others' scatter from where their fit puts it is an outlier: a tape read
wrong, not noise (with 12 points and 0.5 mm noise, 2 clean surveys in 100 lose a point and a 20 mm misreading is
named alone in 96: bench/bench_survey.py)."""

SCATTER_FLOOR = 0.05
"""mm. The least scatter a survey is taken to have: a fit through exact points does not call every point an
outlier."""

REFINE_STEPS = 30
"""Gauss-Newton steps at most that refine a fit's floor error from its linear start."""

REFINE_DONE = 1e-12
"""A Gauss-Newton step smaller than this share of the parameters ends the refinement."""

JACOBIAN_STEP = 1e-7
"""Share of a parameter (of at least JACOBIAN_FLOOR) the refinement's finite differences move it by."""

JACOBIAN_FLOOR = 1e-3
"""The least parameter size a finite-difference step is a share of (the parameters are of order 1 or more in
normalised units; some are near 0)."""

LEAST_POINTS = 4
"""Points that fix a homography (eight unknowns, two equations each)."""

REDUNDANT_POINTS = 6
"""Points a fit needs before one of them can be judged by the others."""


@dataclass(frozen=True, eq=False)
class PointFit:
    """A homography fitted to measured floor points of known pixels, and how well each point agrees with it.

    floor_error (mm), pixel_error (px): each point's distance from where the fit puts it, in the floor and in the
    image; held_out (mm): its distance from where the fit of the other points puts it (NaN with too few points to
    tell); outliers: the points left out of the fit, in the order they were found.
    """

    homography: Homography
    floor_error: np.ndarray
    pixel_error: np.ndarray
    held_out: np.ndarray
    outliers: tuple[int, ...]
    normal: np.ndarray | None = None
    """The kept points' normal matrix (8, 8), J^T J of the pixel-to-floor fit's floor residuals in its eight
    parameters: with the scatter, what fixes how far off the fit may put any pixel."""

    @property
    def scatter(self) -> float:
        """The kept points' floor error, root mean square over the equations left once the fit's eight are taken
        (mm): what the measurements' noise is."""
        kept = np.delete(self.floor_error, list(self.outliers))
        spare = 2 * len(kept) - 8
        return float(math.sqrt((kept ** 2).sum() / spare)) if spare > 0 else 0.0

    def floor_spread(self, pixels) -> np.ndarray:
        """How far (mm, RMS over both axes) the fit may put each of ``pixels`` (n, 2) from where it truly lands on
        the floor: the measurements' scatter carried through the fit (its parameters' covariance, scatter^2 times
        the inverse normal matrix)."""
        pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        if self.normal is None:
            return np.zeros(len(pixels))
        inverse = np.linalg.inv(self.homography.matrix)
        params = (inverse / inverse[2, 2]).ravel()[:8]
        jacobian = _parameter_jacobian(params, pixels)
        covariance = max(self.scatter, SCATTER_FLOOR) ** 2 * np.linalg.pinv(self.normal)
        spread = np.einsum("nij,jk,nik->n", jacobian, covariance, jacobian)
        return np.sqrt(np.maximum(spread, 0.0))


def fit_points(floor, pixels) -> PointFit:
    """The homography that best puts the pixels (n, 2) on their measured floor points (n, 2, mm), n >= 4.

    The floor points are what was measured (a tape's error), the pixels exact (the projector lit them), so the fit
    minimises the floor distance: a linear (normalised DLT) start, refined by Gauss-Newton. With six or more
    points each is also judged by the fit of the others; the worst, while it lies OUTLIER_SIGMAS times their
    scatter away, is left out and the rest fitted again.
    """
    floor = np.asarray(floor, dtype=np.float64).reshape(-1, 2)
    pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    if len(floor) < LEAST_POINTS:
        raise MsliceError(f"a homography needs at least {LEAST_POINTS} measured points, got {len(floor)}")
    keep = list(range(len(floor)))
    outliers: list[int] = []
    while len(keep) >= REDUNDANT_POINTS:
        worst = max(((_held_out(floor, pixels, keep, i), i) for i in keep), key=lambda found: found[0][0])
        (score, _), i = worst
        if score <= OUTLIER_SIGMAS:
            break
        outliers.append(i)
        keep.remove(i)
    inverse = _floor_fit(pixels[keep], floor[keep])
    jacobian = _parameter_jacobian((inverse / inverse[2, 2]).ravel()[:8], pixels[keep]).reshape(-1, 8)
    matrix = np.linalg.inv(inverse)
    homography = Homography(matrix / matrix[2, 2])
    floor_error = np.linalg.norm(_mapped(inverse, pixels) - floor, axis=1)
    pixel_error = np.linalg.norm(homography.to_pixels(floor) - pixels, axis=1)
    held_out = np.full(len(floor), np.nan)
    if len(keep) >= REDUNDANT_POINTS - 1:
        for i in range(len(floor)):
            held_out[i] = _held_out(floor, pixels, keep, i)[1]
    return PointFit(homography, floor_error, pixel_error, held_out, tuple(outliers), jacobian.T @ jacobian)


def _held_out(floor: np.ndarray, pixels: np.ndarray, keep: list[int], i: int) -> tuple[float, float]:
    """Point ``i`` against the fit of the others of ``keep``: its distance (mm) over their scatter, and the
    distance."""
    rest = [j for j in keep if j != i]
    inverse = _floor_fit(pixels[rest], floor[rest])
    residual = _mapped(inverse, pixels[rest]) - floor[rest]
    spare = 2 * len(rest) - 8
    scatter = math.sqrt((residual ** 2).sum() / spare) if spare > 0 else 0.0
    off = float(np.linalg.norm(_mapped(inverse, pixels[i:i + 1])[0] - floor[i]))
    return off / max(scatter, SCATTER_FLOOR), off


def _parameter_jacobian(params: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """How each pixel's floor point moves (n, 2, 8) with the eight parameters of the pixel-to-floor homography."""
    h = np.column_stack([pixels, np.ones(len(pixels))])
    g = np.append(params, 1.0).reshape(3, 3)
    w = h @ g[2]
    floor = (h @ g[:2].T) / w[:, None]
    out = np.zeros((len(pixels), 2, 8))
    for row in range(2):
        out[:, row, 3 * row:3 * row + 3] = h / w[:, None]
        out[:, row, 6:8] = -floor[:, row:row + 1] * h[:, :2] / w[:, None]
    return out


def _mapped(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    h = np.column_stack([points, np.ones(len(points))]) @ matrix.T
    return h[:, :2] / h[:, 2:3]


def _normaliser(points: np.ndarray) -> np.ndarray:
    """The similarity that centres the points on the origin at a mean distance of sqrt(2) (Hartley's)."""
    centre = points.mean(axis=0)
    spread = float(np.linalg.norm(points - centre, axis=1).mean())
    if spread <= 0:
        raise MsliceError("the measured points all lie on one spot")
    k = math.sqrt(2) / spread
    return np.array([[k, 0.0, -k * centre[0]], [0.0, k, -k * centre[1]], [0.0, 0.0, 1.0]])


def _floor_fit(pixels: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """The pixel-to-floor homography of least floor error (3, 3; its last entry 1)."""
    into, out = _normaliser(pixels), _normaliser(floor)
    a, b = _mapped(into, pixels), _mapped(out, floor)
    rows = []
    for (x, y), (u, v) in zip(a, b):
        rows.append([x, y, 1, 0, 0, 0, -u * x, -u * y, -u])
        rows.append([0, 0, 0, x, y, 1, -v * x, -v * y, -v])
    _, s, vt = np.linalg.svd(np.array(rows))
    if s[7] < HOMOGRAPHY_RANK * s[0]:
        raise MsliceError("the measured points do not define a projection (too many of them lie on one line)")
    start = np.linalg.inv(out) @ vt[-1].reshape(3, 3) @ into
    if abs(start[2, 2]) < SINGULAR:
        raise MsliceError("the measured points do not define a projection")
    params = (start / start[2, 2]).ravel()[:8]

    def residual(p: np.ndarray) -> np.ndarray:
        return (_mapped(np.append(p, 1.0).reshape(3, 3), pixels) - floor).ravel()

    for _ in range(REFINE_STEPS):
        r = residual(params)
        jacobian = np.empty((len(r), 8))
        for k in range(8):
            step = JACOBIAN_STEP * max(abs(params[k]), JACOBIAN_FLOOR)
            moved = params.copy()
            moved[k] += step
            jacobian[:, k] = (residual(moved) - r) / step
        change = np.linalg.lstsq(jacobian, -r, rcond=None)[0]
        params = params + change
        if np.abs(change).max() <= REFINE_DONE * max(1.0, float(np.abs(params).max())):
            break
    return np.append(params, 1.0).reshape(3, 3)


def _check_orientation(floor: np.ndarray) -> None:
    """The corners must go round the image in order (no crossing edges)."""
    edges = np.roll(floor, -1, axis=0) - floor
    cross = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    if not ((cross > 0).all() or (cross < 0).all()):
        raise MsliceError("the floor corners must be given in order round the image: top-left, top-right, "
                          "bottom-right, bottom-left (they cross or fold)")


def homography_for(projector: ProjectorSettings) -> Homography:
    """The profile's one projector's homography: its matrix if given, else fitted to its floor corners."""
    if projector.homography:
        return _given(projector.homography, "[projector] homography")
    return fit_homography(projector.floor_corners, projector.resolution)


def tiles_for(projector: ProjectorSettings) -> tuple[Homography, ...]:
    """Every projector lighting the floor, in the profile's order: each tile's matrix if given, else fitted to its
    corners; one projector where the profile gives no tiles."""
    if not projector.tiles:
        return (homography_for(projector),)
    if projector.tile_homographies:
        return tuple(_given(m, f"[projector] tile_homographies[{k}]") for k, m in enumerate(projector.tile_homographies))
    fitted = []
    for k, corners in enumerate(projector.tiles):
        try:
            fitted.append(fit_homography(corners, projector.resolution))
        except MsliceError as error:
            raise MsliceError(f"[projector] tiles[{k}]: {error}") from None
    return tuple(fitted)


def _given(rows, where: str) -> Homography:
    matrix = np.asarray(rows, dtype=np.float64)
    if matrix.shape != (3, 3):
        raise MsliceError(f"{where} must be 3 rows of 3 numbers, got shape {matrix.shape}")
    if abs(np.linalg.det(matrix)) < SINGULAR:
        raise MsliceError(f"{where} is singular")
    return Homography(matrix / matrix[2, 2] if matrix[2, 2] != 0 else matrix)
