"""The calibration pattern: random coloured dots over the projected floor, for learning a robot's camera.

The dots are drawn as filled discs on black at uniformly random pixel
positions, each in a random saturated colour; where each one lands on the
floor follows from the homography.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import MsliceError
from .homography import Homography


MAX_DOTS = 1_000_000
"""Most dots a calibration pattern may have: the paper projects 10,000, and a million fill an 800 x 600 image
(480,000 pixels) twice over."""


@dataclass(frozen=True, eq=False)
class CalibrationPattern:
    """Random coloured dots covering the projected floor: floor (n, 2) mm, pixels (n, 2), colours (n, 3) 0-255."""

    floor: np.ndarray
    pixels: np.ndarray
    colours: np.ndarray
    radius: float


def calibration_pattern(homography: Homography, resolution: tuple[int, int], *, dots: int, seed: int,
                        radius: float = 2.0) -> CalibrationPattern:
    """``dots`` dots at uniformly random pixel positions, each a random saturated colour; seeded."""
    if dots < 1:
        raise MsliceError(f"--dots must be at least 1, got {dots}")
    if dots > MAX_DOTS:
        raise MsliceError(f"--dots must be at most {MAX_DOTS}, got {dots}")
    if seed < 0:
        raise MsliceError(f"--seed must be a whole number from 0 up, got {seed}")
    w, h = resolution
    largest = 0.25 * min(w, h) - 1.0
    if not (math.isfinite(radius) and 0 < radius <= largest):
        raise MsliceError(f"--radius must be more than 0 and at most {largest:g} px (a quarter of the image's "
                          f"shorter side), got {radius:g}")
    rng = np.random.default_rng(seed)
    margin = radius + 1.0
    pixels = np.column_stack([rng.uniform(margin, w - margin, dots), rng.uniform(margin, h - margin, dots)])
    hue = rng.uniform(0.0, 1.0, dots)
    colours = np.round(255 * _saturated(hue)).astype(np.uint8)
    return CalibrationPattern(homography.to_floor(pixels), pixels, colours, radius)


def _saturated(hue: np.ndarray) -> np.ndarray:
    """Fully saturated, full-value RGB (0..1) for hues in [0, 1)."""
    k = (np.array([5.0, 3.0, 1.0])[None, :] + 6.0 * hue[:, None]) % 6.0
    return 1.0 - np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)


def render_dots(pattern: CalibrationPattern, resolution: tuple[int, int]) -> np.ndarray:
    """The pattern as an image (height, width, 3) uint8 on black: each dot a filled disc."""
    w, h = resolution
    image = np.zeros((h, w, 3), dtype=np.uint8)
    r = pattern.radius
    span = int(np.ceil(r))
    offsets = np.array([(dx, dy) for dy in range(-span - 1, span + 2) for dx in range(-span - 1, span + 2)])
    for (u, v), colour in zip(pattern.pixels, pattern.colours):
        cells = np.floor([u, v]).astype(int) + offsets
        centres = cells + 0.5
        inside = np.hypot(centres[:, 0] - u, centres[:, 1] - v) <= r
        cells = cells[inside & (cells[:, 0] >= 0) & (cells[:, 0] < w) & (cells[:, 1] >= 0) & (cells[:, 1] < h)]
        image[cells[:, 1], cells[:, 0]] = colour
    return image
