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


class Segments:
    """Segments from (ax, ay) to (bx, by), one per row, as 1-D arrays: what measuring points against them needs,
    worked out once for every point measured."""

    def __init__(self, ax, ay, bx, by):
        self.ax, self.ay, self.bx, self.by = ax, ay, bx, by
        self.abx, self.aby = bx - ax, by - ay
        self.span = np.maximum(self.abx * self.abx + self.aby * self.aby, DIVISOR_FLOOR)

    @classmethod
    def of(cls, a: np.ndarray, b: np.ndarray) -> "Segments":
        """The segments from rows of ``a`` (n, 2) to rows of ``b``."""
        return cls(a[:, 0], a[:, 1], b[:, 0], b[:, 1])

    def distance(self, px, py) -> np.ndarray:
        """Distance from point (px, py) to the segment, row by row (points of shape (..., n) broadcast against
        the n segments)."""
        t = np.clip(((px - self.ax) * self.abx + (py - self.ay) * self.aby) / self.span, 0.0, 1.0)
        dx, dy = px - (self.ax + t * self.abx), py - (self.ay + t * self.aby)
        return np.sqrt(dx * dx + dy * dy)

    def side(self, px, py) -> np.ndarray:
        """Twice the signed area of the triangle from the segment to (px, py): positive on its left."""
        return self.abx * (py - self.ay) - self.aby * (px - self.ax)

    def straddled_by(self, px, py, qx, qy) -> np.ndarray:
        """Whether points p and q lie on either side of the segment's line, each farther from it than SAME_POINT:
        ends on the line (as of collinear segments, whose sides are round-off) straddle nothing."""
        reach = SAME_POINT * np.sqrt(self.span)  # a side is the distance from the line times the segment's length
        p, q = self.side(px, py), self.side(qx, qy)
        return (p * q < 0) & (np.abs(p) > reach) & (np.abs(q) > reach)

    def crossed_by(self, other: "Segments") -> np.ndarray:
        """Whether the two segments cross (each one's ends strictly on either side of the other), row by row;
        segments that only touch, or lie on one line, do not (their distance is that of their ends)."""
        return (self.straddled_by(other.ax, other.ay, other.bx, other.by)
                & other.straddled_by(self.ax, self.ay, self.bx, self.by))


def point_segment(p, a, b) -> np.ndarray:
    """Distance from points p to segments ab, row by row."""
    return Segments.of(a, b).distance(p[:, 0], p[:, 1])


def segment_segment(a, b, c, d) -> np.ndarray:
    """Least distance between segments ab and cd, row by row (they cross: zero)."""
    one, two = Segments.of(a, b), Segments.of(c, d)
    least = np.minimum.reduce([two.distance(a[:, 0], a[:, 1]), two.distance(b[:, 0], b[:, 1]),
                               one.distance(c[:, 0], c[:, 1]), one.distance(d[:, 0], d[:, 1])])
    return np.where(one.crossed_by(two), 0.0, least)


def sight_stretch(eye: np.ndarray, height: float, target: np.ndarray, low, high) -> tuple[np.ndarray, np.ndarray,
                                                                                            np.ndarray]:
    """The stretch in plan of each line of sight from ``eye`` (n, 2) at ``height`` down to the floor point
    ``target`` (n, 2) where the line stands between heights ``low`` and ``high`` (scalars or (n,)): its start and
    end (n, 2), and whether the line is at those heights at all. A shape standing from ``low`` to ``high`` hides
    the target exactly where it comes, in plan, within its own extent of this stretch."""
    first = np.clip(1.0 - np.asarray(high, dtype=np.float64) / height, 0.0, 1.0)
    last = np.clip(1.0 - np.asarray(low, dtype=np.float64) / height, 0.0, 1.0)
    step = target - eye
    return eye + np.reshape(first, (-1, 1)) * step, eye + np.reshape(last, (-1, 1)) * step, first < last
