"""Plane geometry every stage shares: angles, rings and frames.

A ring is a closed polyline given as (n, 2) points without its first point
repeated; a path is open. Angles are radians, lengths millimetres.
"""

from __future__ import annotations

import math

import numpy as np

from .constants import DIVISOR_FLOOR, SAME_POINT

TAU = 2.0 * math.pi


def wrap_angle(angle):
    """``angle`` moved by whole turns into [-pi, pi); floats and arrays alike."""
    return (angle + math.pi) % TAU - math.pi


def nearest_branch(angle: float, reference: float, period: float) -> float:
    """``angle + k * period`` closest to ``reference``."""
    return angle + period * round((reference - angle) / period)


def vertex_turns(points: np.ndarray) -> np.ndarray:
    """Signed turn (rad, left positive) at each vertex of a ring, from the edge into it to the edge out of it."""
    step = np.roll(points, -1, axis=0) - points
    heading = np.arctan2(step[:, 1], step[:, 0])
    return wrap_angle(heading - np.roll(heading, 1))


def closed(points: np.ndarray) -> np.ndarray:
    """A ring's points with its first point repeated at the end."""
    return np.vstack([points, points[:1]])


def ring_length(points: np.ndarray) -> float:
    """Length of a ring, closing edge included."""
    return float(np.linalg.norm(np.diff(closed(points), axis=0), axis=1).sum())


def path_length(points: np.ndarray, is_closed: bool) -> float:
    """Length of a ring (``is_closed``) or an open path."""
    return ring_length(points) if is_closed else float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def cumulative(points: np.ndarray, is_closed: bool = True) -> np.ndarray:
    """Distance along a ring (or an open path) at each vertex, from 0; a ring's last entry is its full length."""
    pts = closed(points) if is_closed else points
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])


def point_at(points: np.ndarray, s) -> np.ndarray:
    """Points (n, 2) at distances ``s`` along a ring, taken modulo its length."""
    pts = closed(points)
    along = cumulative(points)
    s = np.mod(np.asarray(s, dtype=np.float64), along[-1]).reshape(-1)
    return np.column_stack([np.interp(s, along, pts[:, 0]), np.interp(s, along, pts[:, 1])])


def sub_path(points: np.ndarray, a: float, b: float) -> np.ndarray:
    """The stretch of a ring from distance ``a`` to ``b`` > ``a`` along it (wrapping round), its vertices kept."""
    along = cumulative(points)
    length = along[-1]
    laps = np.concatenate([along[:-1] + k * length for k in range(-1, 3)])
    inner = laps[(laps > a + SAME_POINT) & (laps < b - SAME_POINT)]
    return point_at(points, np.concatenate([[a], inner, [b]]))


def signed_area(points: np.ndarray) -> float:
    """Area of a ring by the shoelace formula: positive counter-clockwise."""
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def frame_to_floor(x, y, theta, points) -> np.ndarray:
    """Floor positions (poses, points, 2) of ``points`` (k, 2) given in a frame at each pose (x, y, theta)."""
    x, y, theta = (np.asarray(a, dtype=np.float64).reshape(-1)[:, None] for a in (x, y, theta))
    points = np.asarray(points, dtype=np.float64)
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([x + c * points[None, :, 0] - s * points[None, :, 1],
                     y + s * points[None, :, 0] + c * points[None, :, 1]], axis=-1)


def floor_to_frame(x, y, theta, points) -> np.ndarray:
    """Positions (poses, points, 2) in a frame at each pose (x, y, theta) of floor ``points`` (k, 2): the inverse of
    :func:`frame_to_floor`."""
    x, y, theta = (np.asarray(a, dtype=np.float64).reshape(-1)[:, None] for a in (x, y, theta))
    points = np.asarray(points, dtype=np.float64)
    dx, dy = points[None, :, 0] - x, points[None, :, 1] - y
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def lengths(v: np.ndarray) -> np.ndarray:
    """Length of each row of ``v`` (n, 2): ``np.linalg.norm(v, axis=1)`` to the bit, without its overhead."""
    return np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1])


def point_segment(p, a, b) -> np.ndarray:
    """Distance from points p to segments ab, row by row."""
    ax, ay = a[:, 0], a[:, 1]
    abx, aby = b[:, 0] - ax, b[:, 1] - ay
    t = np.clip(((p[:, 0] - ax) * abx + (p[:, 1] - ay) * aby) / np.maximum(abx * abx + aby * aby, DIVISOR_FLOOR),
                0.0, 1.0)
    dx, dy = p[:, 0] - (ax + t * abx), p[:, 1] - (ay + t * aby)
    return np.sqrt(dx * dx + dy * dy)


def segment_segment(a, b, c, d) -> np.ndarray:
    """Least distance between segments ab and cd, row by row (they cross: zero)."""
    def orient(p, q, r):
        return (q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0])

    crossing = (orient(a, b, c) * orient(a, b, d) < 0) & (orient(c, d, a) * orient(c, d, b) < 0)
    least = np.minimum.reduce([point_segment(a, c, d), point_segment(b, c, d), point_segment(c, a, b), point_segment(d, a, b)])
    return np.where(crossing, 0.0, least)
