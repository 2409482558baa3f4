"""Camera frames drawn from the camera model: what the robot's camera would record of dots on the floor.

Each dot is drawn as a Gaussian blob whose shape is the dot's disc mapped
through the lens at its centre (the projection's Jacobian there), so its
intensity-weighted centre is exactly where the model projects the dot's
centre: frames to test a tracker against known positions.
"""

from __future__ import annotations

import numpy as np

from .model import Camera, on_floor, visible_dots

BLOB_EXTENT = 4.0
"""Standard deviations each blob is drawn out to."""

WINDOW_GROWTH = 1.5
"""Ratio of the window sizes blobs are drawn in, group by group."""

LARGEST_BLOB = 40.0
"""px. Largest standard deviation a blob is drawn with (dots close to a wide lens)."""


def render_frame(camera: Camera, pose: tuple[float, float, float], dots: np.ndarray, dot_radius: float,
                 body: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """A grey image (height, width), uint8, of floor ``dots`` (n, 2) mm as the camera sees them from the robot at
    ``pose`` (x, y, theta); ``body``: the robot's base radius and body height, which hide dots behind them."""
    width, height = camera.resolution
    _, local, centre = visible_dots(camera, pose, dots, body)
    step = 0.5 * dot_radius
    offsets = np.array([[step, 0.0], [0.0, step], [-step, 0.0], [0.0, -step]])
    around = camera.project(on_floor((local[:, None, :] + offsets[None, :, :]).reshape(-1, 2)))[0].reshape(-1, 4, 2)
    keep = np.isfinite(around).all(axis=(1, 2))
    around, centre = around[keep], centre[keep]
    jacobian = np.stack([around[:, 0] - around[:, 2], around[:, 1] - around[:, 3]], axis=2) / (2 * step)
    # A disc of radius r has the second moments of a Gaussian of sigma r / 2; a pixel adds its own area's.
    covariance = (0.5 * dot_radius) ** 2 * jacobian @ jacobian.transpose(0, 2, 1) + np.eye(2) / 12.0
    spread = np.sqrt(np.clip(np.einsum("kii->ki", covariance), 0.0, LARGEST_BLOB**2)).max(axis=1)
    inverse = np.linalg.inv(covariance)
    image = np.zeros(height * width, dtype=np.float64)
    # Blobs drawn in groups of about the same size, each in a window of its largest extent.
    sizes = np.ceil(BLOB_EXTENT * spread).astype(int)
    groups = np.ceil(np.log(np.maximum(sizes, 1)) / np.log(WINDOW_GROWTH)).astype(int)
    for group in np.unique(groups):
        members = np.flatnonzero(groups == group)
        half = int(sizes[members].max())
        c, m = centre[members], inverse[members]
        steps = np.arange(-half, half + 1)
        cols = np.floor(c[:, 0]).astype(int)[:, None] + steps[None, :]
        rows = np.floor(c[:, 1]).astype(int)[:, None] + steps[None, :]
        du, dv = (cols + 0.5 - c[:, 0, None])[:, None, :], (rows + 0.5 - c[:, 1, None])[:, :, None]
        value = np.exp(-0.5 * (m[:, 0, 0, None, None] * du**2 + 2 * m[:, 0, 1, None, None] * du * dv
                               + m[:, 1, 1, None, None] * dv**2))
        inside = ((cols >= 0) & (cols < width))[:, None, :] & ((rows >= 0) & (rows < height))[:, :, None]
        flat = rows[:, :, None] * width + cols[:, None, :]
        image += np.bincount(flat[inside], value[inside], minlength=height * width)
    return np.round(255.0 * np.clip(image.reshape(height, width), 0.0, 1.0)).astype(np.uint8)
