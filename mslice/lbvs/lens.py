"""The lens fit: the camera's own parameters found from the recorded flow, a self-calibration from motion.

A camera fixed on a differential-drive base has an interaction matrix fixed
by its lens (focal lengths, principal point, distortion) and its mount
(position and angles in the robot frame): the floor point a pixel sees, and
how that pixel moves as the floor moves rigidly under the robot. This fit
starts from the lens family and the figures the robot's profile gives, and
moves every one of them (the mount's angles too: a camera knocked askew is
found, not assumed) to explain the recorded flows best, by nonlinear least
squares (``scipy.optimize.least_squares``, a robust loss against the odd
mistracked dot). It is exact for every lens family mslice models wherever the
lens is what its family says, and it extrapolates to the image's edge the way
the optics do.

Flows from one floor plane do not pin every parameter down (a camera a bit
higher with a longer lens sees the floor nearly alike): each parameter is
held to the profile's value by a weak prior of PRIOR_SPREAD, which only
decides between figures the flows cannot tell apart.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ..camera.model import Camera, intrinsics, largest_angle, mounted
from ..errors import MsliceError
from ..profile import CameraSettings
from .recording import FlowSamples

NAMES = ("fx", "fy", "cx", "cy", "d1", "d2", "d3", "d4", "mount_x", "mount_y", "mount_z", "yaw", "pitch", "roll")
"""The lens fit's parameters, in order: intrinsics (px), distortion (the family's four), mount (mm, rad)."""

CELLS = (64, 48)
"""Cells across and down the image into which the flow samples are gathered: each cell's samples fix the
interaction matrix at their mean pixel (4 numbers, by linear least squares, with how firmly), so that the
nonlinear fit weighs every sample of the recording at the cost of a few thousand matrices."""

CELL_SAMPLES = 20
"""Fewest flow samples a cell needs to be fitted on."""

CELL_CONDITION = 1e-3
"""Least determinant of a cell's normalised motions, per squared sample: below it the cell's samples drove
without turning or turned without driving, and one column of its flow is not seen there."""

ROBUST = 3.0
"""Cell residuals beyond this (in the units of a sample's flow error, px) count less (soft L1 loss)."""


def prior_spread(resolution: tuple[int, int]) -> np.ndarray:
    """How far (one standard deviation) each parameter may plausibly be from the profile's figure: a tenth of the
    focal length and of the image for intrinsics, 0.2 for distortion, 50 mm for the mount, 0.3 rad (17 deg) for
    its angles."""
    width, height = resolution
    return np.array([0.1 * width, 0.1 * height, 0.1 * width, 0.1 * height, 0.2, 0.2, 0.2, 0.2,
                     50.0, 50.0, 50.0, 0.3, 0.3, 0.3])


@dataclass(frozen=True, eq=False)
class LensFit:
    """The fitted camera: its lens family, image size, the NAMES parameters and the largest angle its lens takes
    in (the profile's)."""

    model: str
    resolution: tuple[int, int]
    parameters: np.ndarray
    largest: float

    def camera(self) -> Camera:
        p = self.parameters
        distortion = tuple(p[4:8]) if self.model != "pinhole" else ()
        return mounted(self.model, self.resolution, (p[0], p[1]), (p[2], p[3]), distortion, p[8:11], p[11:14],
                       self.largest)

    def matrices(self, u: np.ndarray) -> np.ndarray:
        """``L_e`` (n, 2, 2) at pixels ``u`` (n, 2): the fitted camera's own; NaN where a pixel sees no floor."""
        return self.camera().interaction(np.asarray(u, dtype=np.float64).reshape(-1, 2))

    def settings(self) -> dict:
        """The fitted figures as the profile's ``[camera]`` keys name them."""
        p = [float(v) for v in self.parameters]
        return {"intrinsics": p[0:4], "distortion": p[4:8] if self.model != "pinhole" else [], "mount": p[8:11],
                "mount_angles": p[11:14]}


def nominal_parameters(settings: CameraSettings) -> np.ndarray:
    """The NAMES parameters a profile's ``[camera]`` gives."""
    distortion = list(settings.distortion) or [0.0] * 4
    return np.array([*intrinsics(settings), *distortion, *settings.mount, *settings.mount_angles], dtype=np.float64)


def profile_figures(settings: CameraSettings) -> dict:
    """A profile's ``[camera]`` as :meth:`LensFit.settings` gives a fit's figures (intrinsics from the field of
    view where the profile gives none), to set the two side by side."""
    return LensFit(settings.model, tuple(settings.resolution), nominal_parameters(settings),
                   largest_angle(settings)).settings()


def fit_lens(samples: FlowSamples, nominal: CameraSettings, resolution: tuple[int, int]) -> LensFit:
    """The lens fit (see the module) on ``samples``, from the profile's camera ``nominal``."""
    if tuple(nominal.resolution) != tuple(resolution):
        raise MsliceError(f"the profile's camera takes {nominal.resolution[0]}x{nominal.resolution[1]} px, the "
                          f"recording is of {resolution[0]}x{resolution[1]} px: give the robot's own profile (-p)")
    start = nominal_parameters(nominal)
    spread = prior_spread(resolution)
    free = np.ones(len(NAMES), dtype=bool)
    if nominal.model == "pinhole":
        free[4:8] = False
    centres, measured, firmness = cell_matrices(samples, resolution)
    largest = largest_angle(nominal)

    def lens(x: np.ndarray) -> LensFit:
        p = start.copy()
        p[free] = x
        return LensFit(nominal.model, tuple(resolution), p, largest)

    def residuals(x: np.ndarray) -> np.ndarray:
        # A pixel the trial camera sees no floor at predicts no flow: a large, smooth misfit, not a hole.
        predicted = np.nan_to_num(lens(x).matrices(centres), nan=0.0)
        misfit = np.einsum("nrc,ncd->nrd", predicted - measured, firmness)
        prior = (x - start[free]) / spread[free]
        return np.concatenate([misfit.ravel(), prior])

    solved = least_squares(residuals, start[free], x_scale=spread[free], loss="soft_l1", f_scale=ROBUST,
                           method="trf", max_nfev=60 * int(free.sum()))
    return lens(solved.x)


def cell_matrices(samples: FlowSamples, resolution: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per cell of CELLS with enough samples: their mean pixel (k, 2), the matrix ``L`` that maps their motions to
    their flows best (k, 2, 2), and a factor ``R`` (k, 2, 2) of the motions' Gram matrix ``G = R R^T``, so that
    ``||(L' - L) R||^2`` is what any other matrix ``L'`` adds to the cell's sum of squared flow errors."""
    width, height = resolution
    cols, rows = CELLS
    cell = (np.clip((samples.u[:, 1] / height * rows).astype(int), 0, rows - 1) * cols
            + np.clip((samples.u[:, 0] / width * cols).astype(int), 0, cols - 1))
    count = np.bincount(cell, minlength=rows * cols)
    sums = lambda values: np.stack([np.bincount(cell, v, minlength=rows * cols) for v in values], axis=1)  # noqa: E731
    w, f = samples.w, samples.f
    gram = sums([w[:, 0] * w[:, 0], w[:, 0] * w[:, 1], w[:, 1] * w[:, 1]])
    cross = sums([f[:, 0] * w[:, 0], f[:, 0] * w[:, 1], f[:, 1] * w[:, 0], f[:, 1] * w[:, 1]])
    centre = sums([samples.u[:, 0], samples.u[:, 1]]) / np.maximum(count, 1)[:, None]
    g = np.stack([np.stack([gram[:, 0], gram[:, 1]], axis=1), np.stack([gram[:, 1], gram[:, 2]], axis=1)], axis=1)
    scale = np.sqrt(np.mean(w**2, axis=0))
    # Enough samples, and motions that both drove and turned there (else one column is not seen in that cell).
    normalised = g / np.outer(scale, scale)
    det = normalised[:, 0, 0] * normalised[:, 1, 1] - normalised[:, 0, 1] ** 2
    keep = (count >= CELL_SAMPLES) & (det > CELL_CONDITION * np.maximum(count, 1) ** 2)
    g, b = g[keep], cross[keep].reshape(-1, 2, 2)
    measured = np.einsum("nrc,ncd->nrd", b, np.linalg.inv(g))
    return centre[keep], measured, np.linalg.cholesky(g)
