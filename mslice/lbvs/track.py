"""Tracking the calibration dots through a camera's frames: pyramidal KLT (OpenCV's ``calcOpticalFlowPyrLK``).

Each frame's bright blobs are found (a threshold, connected components,
their intensity-weighted centres). KLT carries every tracked dot from the
frame before into this one, checked forwards and backwards; the blob it
lands on gives the dot's position (so positions do not drift over a long
track), and a blob two tracks land on, or none, ends them. Blobs no track
claims start new tracks while there is room. OpenCV is an optional
dependency (``pip install 'mslice[track]'``).
"""

from __future__ import annotations

import os
from typing import Iterable

import numpy as np

from ..errors import MsliceError

WINDOW = 15
"""px. KLT's window."""

LEVELS = 3
"""KLT's pyramid levels above the image."""

ROUND_TRIP = 0.5
"""px. Largest forward-backward error of a KLT step that is trusted."""

THRESHOLD = 0.25
"""Share of the frame's brightest blobs' level above which a pixel is part of a blob."""

DARKEST_THRESHOLD = 10
"""Grey level below which a pixel is never part of a blob (sensor noise on a dark floor)."""

SMALLEST_BLOB = 3
"""px. Blobs of fewer pixels are noise."""


def opencv():
    """OpenCV, or a clear error where the optional extra is not installed. OpenCV's and its ffmpeg's own log lines
    are off (unless the user sets them): mslice says in one line of its own what a file it cannot read is."""
    os.environ.setdefault("OPENCV_LOG_LEVEL", "SILENT")
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    try:
        import cv2
    except ImportError:
        raise MsliceError("mslice lbvs track needs OpenCV: pip install 'mslice[track]' "
                          "(opencv-python-headless)") from None
    return cv2


def grey(image: np.ndarray) -> np.ndarray:
    """A frame as 8-bit grey: colour frames by their brightest colour channel (the dots are saturated colours; an
    alpha channel is left out)."""
    image = np.asarray(image)
    if image.ndim == 3:
        image = image[:, :, :3].max(axis=2)
    if image.dtype != np.uint8:
        image = np.clip(image, 0, 255).astype(np.uint8)
    return image


def blobs(image: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The frame's blobs: a label image, the intensity-weighted centre (k, 2) of each label (OpenCV's pixel
    convention: pixel centres on whole numbers) and whether each is usable (whole, not touching the edge)."""
    cv2 = opencv()
    level = float(np.percentile(image, 99.9))
    binary = (image > max(DARKEST_THRESHOLD, THRESHOLD * level)).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(binary, connectivity=8)
    weight = image.astype(np.float64) * (labels > 0)
    rows, cols = np.indices(image.shape)
    total = np.bincount(labels.ravel(), weight.ravel(), minlength=count)
    with np.errstate(invalid="ignore", divide="ignore"):
        centres = np.column_stack([np.bincount(labels.ravel(), (weight * cols).ravel(), minlength=count) / total,
                                   np.bincount(labels.ravel(), (weight * rows).ravel(), minlength=count) / total])
    height, width = image.shape
    x, y, w, h, area = stats.T
    usable = (area >= SMALLEST_BLOB) & (x > 0) & (y > 0) & (x + w < width) & (y + h < height) & (total > 0)
    usable[0] = False
    return labels, centres, usable


def track_frames(frames: Iterable[np.ndarray], max_dots: int, report=None) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Track dots through ``frames``: per observation its frame, track id and pixel (our convention: the image's
    top-left corner at 0, 0), and the number of frames. A blob is a dot where it has SMALLEST_BLOB pixels or more
    above the frame's threshold, clear of the image's edge."""
    cv2 = opencv()
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
    previous = None
    ids = np.zeros(0, dtype=np.int64)
    points = np.zeros((0, 2), dtype=np.float32)
    next_id = 0
    out_frame, out_id, out_u = [], [], []
    k = -1
    for k, frame in enumerate(frames):
        image = grey(frame)
        labels, centres, usable = blobs(image)
        claimed = np.zeros(len(centres), dtype=np.int64)
        keep_ids, keep_labels = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        if previous is not None and len(points):
            ahead, status, _ = cv2.calcOpticalFlowPyrLK(previous, image, points.reshape(-1, 1, 2), None,
                                                        winSize=(WINDOW, WINDOW), maxLevel=LEVELS, criteria=criteria)
            back, status_back, _ = cv2.calcOpticalFlowPyrLK(image, previous, ahead, None, winSize=(WINDOW, WINDOW),
                                                            maxLevel=LEVELS, criteria=criteria)
            ahead, back = ahead.reshape(-1, 2), back.reshape(-1, 2)
            good = (status.ravel() == 1) & (status_back.ravel() == 1)
            good &= np.linalg.norm(back - points, axis=1) < ROUND_TRIP
            col = np.clip(np.round(ahead[:, 0]).astype(int), 0, image.shape[1] - 1)
            row = np.clip(np.round(ahead[:, 1]).astype(int), 0, image.shape[0] - 1)
            label = np.where(good, labels[row, col], 0)
            good &= usable[label]
            np.add.at(claimed, label[good], 1)
            good &= claimed[label] == 1
            keep_ids, keep_labels = ids[good], label[good]
        room = max_dots - len(keep_ids)
        fresh = np.flatnonzero(usable & (claimed == 0))[:max(room, 0)]
        ids = np.concatenate([keep_ids, np.arange(next_id, next_id + len(fresh))])
        next_id += len(fresh)
        found = np.concatenate([keep_labels, fresh])
        points = centres[found].astype(np.float32)
        if len(ids):
            out_frame.append(np.full(len(ids), k, dtype=np.int64))
            out_id.append(ids)
            out_u.append(centres[found] + 0.5)
        previous = image
        if report is not None:
            report("tracking the dots", k + 1, 0)
    if not out_frame:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((0, 2)), k + 1
    return np.concatenate(out_frame), np.concatenate(out_id), np.vstack(out_u), k + 1
