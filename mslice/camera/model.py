"""The robot's camera: where a point of the floor appears in its image, and which floor point a pixel sees.

The camera is fixed on the robot (``camera.mount``, ``camera.mount_angles``
in the robot frame: x forward, y left, z up), so a point of the floor has
coordinates in the robot frame that change as the robot moves, and a pixel
of the image. The camera frame is OpenCV's: x right, y down, z along the
optical axis. Three lenses: ``pinhole``; ``radtan``, radial-tangential
distortion ``[k1, k2, p1, p2]`` of the normalised image point; ``fisheye``,
equidistant (the angle off the axis, distorted by ``[k1, k2, k3, k4]``, is the
distance from the principal point). Pixel (0, 0) is the top-left corner of
the top-left pixel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..constants import DIVISOR_FLOOR
from ..errors import MsliceError
from ..geometry import floor_to_frame, point_segment, sight_stretch
from ..profile import CameraSettings

UNDISTORT_STEPS = 30
"""Newton steps taken to undo a lens's distortion; each squares the error, a handful already reach 1e-12."""

VIEW_REACH = 3000.0
"""mm. Floor points farther than this from the camera are not looked for (a few pixels wide at most, on any lens)."""

UNDISTORT_DIFFERENCE = 1e-7
"""Step (in normalised image units, about 5e-5 px) of the finite differences in that Newton's method."""


@dataclass(frozen=True, eq=False)
class Camera:
    """A calibrated camera on the robot: lens, intrinsics and mount."""

    model: str
    resolution: tuple[int, int]
    focal: tuple[float, float]
    centre: tuple[float, float]
    distortion: tuple[float, ...]
    position: np.ndarray
    """(3,) mm: the optical centre in the robot frame."""
    rotation: np.ndarray
    """(3, 3): camera axes (columns: right, down, forward) in the robot frame."""
    largest_angle: float
    """rad: the largest angle off the optical axis the lens takes in (half its widest field of view)."""

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (n, 2) of points (n, 3) in the robot frame, and whether each is in front of the lens (within
        its field of view): pixels of the others are meaningless."""
        q = (np.asarray(points, dtype=np.float64) - self.position) @ self.rotation
        r = np.hypot(q[:, 0], q[:, 1])
        off_axis = np.arctan2(r, q[:, 2])
        seen = off_axis < self.largest_angle
        with np.errstate(divide="ignore", invalid="ignore"):
            x, y = q[:, 0] / q[:, 2], q[:, 1] / q[:, 2]
            if self.model == "fisheye":
                k1, k2, k3, k4 = self.distortion or (0.0, 0.0, 0.0, 0.0)
                t = off_axis
                scale = np.where(r > 0, t * (1 + k1 * t**2 + k2 * t**4 + k3 * t**6 + k4 * t**8)
                                 / np.maximum(r, DIVISOR_FLOOR), 1.0)
                x, y = q[:, 0] * scale, q[:, 1] * scale
            elif self.model == "radtan":
                x, y = _radtan(x, y, self.distortion or (0.0, 0.0, 0.0, 0.0))
        pixels = np.column_stack([self.focal[0] * x + self.centre[0], self.focal[1] * y + self.centre[1]])
        return np.where(seen[:, None], pixels, np.nan), seen

    def rays(self, pixels: np.ndarray) -> np.ndarray:
        """Unit directions (n, 3) in the robot frame of the light arriving at each pixel (n, 2)."""
        pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        x = (pixels[:, 0] - self.centre[0]) / self.focal[0]
        y = (pixels[:, 1] - self.centre[1]) / self.focal[1]
        if self.model == "fisheye":
            direction = _fisheye_ray(x, y, self.distortion or (0.0, 0.0, 0.0, 0.0))
        else:
            if self.model == "radtan":
                x, y = _undistort(x, y, self.distortion or (0.0, 0.0, 0.0, 0.0))
            direction = np.column_stack([x, y, np.ones(len(x))])
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        return direction @ self.rotation.T

    def floor_points(self, pixels: np.ndarray) -> np.ndarray:
        """The floor points (n, 2) in the robot frame that pixels (n, 2) see; NaN where a pixel looks above the
        horizon or beyond the lens's field of view."""
        rays = self.rays(pixels)
        inside = rays @ self.rotation[:, 2] > math.cos(self.largest_angle)
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = np.where((rays[:, 2] < 0) & inside, -self.position[2] / rays[:, 2], np.nan)
        return self.position[:2] + depth[:, None] * rays[:, :2]

    def interaction(self, pixels: np.ndarray, step: float = 0.01) -> np.ndarray:
        """The true interaction matrices (n, 2, 2) at pixels (n, 2): pixel velocity of the floor point seen there
        per unit of base speed v (mm/s) and turn rate omega (rad/s). A static floor point at p in the robot frame
        moves at (-v + omega p_y, -omega p_x) in it; the lens maps that through its Jacobian (central differences
        of ``step`` mm)."""
        p = self.floor_points(pixels)
        jacobian = np.empty((len(p), 2, 2))
        for axis in range(2):
            shift = np.zeros(2)
            shift[axis] = step
            ahead = self.project(on_floor(p + shift))[0]
            behind = self.project(on_floor(p - shift))[0]
            jacobian[:, :, axis] = (ahead - behind) / (2 * step)
        motion = np.zeros((len(p), 2, 2))
        motion[:, 0, 0] = -1.0
        motion[:, 0, 1] = p[:, 1]
        motion[:, 1, 1] = -p[:, 0]
        return jacobian @ motion

    def in_image(self, pixels: np.ndarray, margin) -> np.ndarray:
        """How far inside the image's edge (px) each pixel is, less ``margin`` (px, per pixel or one for all):
        negative where it is nearer the edge than that, or not seen at all."""
        width, height = self.resolution
        inside = np.minimum.reduce([pixels[:, 0], width - pixels[:, 0], pixels[:, 1], height - pixels[:, 1]])
        return np.where(np.isfinite(inside), inside - margin, -np.inf)


def on_floor(p: np.ndarray) -> np.ndarray:
    """Points (n, 3) on the floor at plan positions ``p`` (n, 2)."""
    return np.column_stack([p, np.zeros(len(p))])


def behind_body(camera: Camera, points: np.ndarray, radius: float, body_height: float) -> np.ndarray:
    """Whether the line from the camera to each floor point (n, 2) in the robot frame passes through the robot's own
    body, a cylinder of ``radius`` about the origin up to ``body_height`` (the floor under it hidden too): exactly,
    wherever the camera sits, over the body or beside it, above its top or below."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    eye = np.broadcast_to(camera.position[:2], points.shape)
    start, end, stands = sight_stretch(eye, float(camera.position[2]), points, 0.0, body_height)
    return stands & (point_segment(np.zeros_like(points), start, end) < radius)


def sees(camera: Camera, points: np.ndarray, radius: float = 0.0, body_height: float = 0.0,
         margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (n, 2) of floor points (n, 2) in the robot frame, and whether the camera sees each: in front of the
    lens, inside the image by ``margin`` px, not hidden by the robot's own body (``radius``, ``body_height``)."""
    pixels, ahead = camera.project(on_floor(np.asarray(points, dtype=np.float64)))
    visible = ahead & (camera.in_image(pixels, margin) >= 0)
    if body_height > 0:
        visible &= ~behind_body(camera, points, radius, body_height)
    return pixels, visible


def dot_across(camera: Camera, points: np.ndarray, radius: float) -> np.ndarray:
    """The pixels a floor dot of ``radius`` at each point (..., 2) of the robot frame spans along the robot's x:
    the margin by which a dot is inside the image to be seen whole (invariant 9)."""
    flat = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    ahead = camera.project(on_floor(flat + [radius, 0.0]))[0]
    behind = camera.project(on_floor(flat - [radius, 0.0]))[0]
    return np.linalg.norm(ahead - behind, axis=1).reshape(np.shape(points)[:-1])


def visible_dots(camera: Camera, pose, dots: np.ndarray, body: tuple[float, float] = (0.0, 0.0), margin: float = 0.0,
                 view: tuple[np.ndarray, float] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which of the floor ``dots`` (n, 2) the camera sees from the robot at ``pose`` (x, y, theta), past its
    ``body`` (base radius, body height) and ``margin`` px inside the image: their indices (ascending), positions in
    the robot frame and pixels. ``view``: the camera's :func:`footprint` within VIEW_REACH, if already known."""
    centre, reach = view if view is not None else footprint(camera, VIEW_REACH)
    local = floor_to_frame(*pose, dots)[0]
    near = np.flatnonzero(np.linalg.norm(local - centre, axis=1) < reach)
    pixels, seen = sees(camera, local[near], *body, margin=margin)
    return near[seen], local[near][seen], pixels[seen]


def footprint(camera: Camera, reach: float) -> tuple[np.ndarray, float]:
    """A disc (centre in the robot frame, radius) holding all the floor the camera sees within ``reach`` mm of it."""
    width, height = camera.resolution
    u, v = np.meshgrid(np.linspace(0.0, width, 65), np.linspace(0.0, height, 49))
    floor = camera.floor_points(np.column_stack([u.ravel(), v.ravel()]))
    floor = floor[np.isfinite(floor).all(axis=1)]
    floor = floor[np.linalg.norm(floor - camera.position[:2], axis=1) < reach]
    if len(floor) == 0:
        return camera.position[:2].copy(), 0.0
    centre = 0.5 * (floor.min(axis=0) + floor.max(axis=0))
    # The grid's spacing at the farthest floor seen, to spare.
    return centre, float(np.linalg.norm(floor - centre, axis=1).max()) * 1.05 + 50.0


def _radtan(x, y, coefficients):
    k1, k2, p1, p2 = coefficients
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 * r2
    return (x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
            y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y)


def _undistort(xd, yd, coefficients):
    """The undistorted normalised point whose radial-tangential distortion is (xd, yd): Newton's method with a
    numerical Jacobian, from the distorted point."""
    x, y = xd.copy(), yd.copy()
    h = UNDISTORT_DIFFERENCE
    for _ in range(UNDISTORT_STEPS):
        fx, fy = _radtan(x, y, coefficients)
        rx, ry = fx - xd, fy - yd
        ax, ay = _radtan(x + h, y, coefficients)
        bx, by = _radtan(x, y + h, coefficients)
        j11, j21, j12, j22 = (ax - fx) / h, (ay - fy) / h, (bx - fx) / h, (by - fy) / h
        det = j11 * j22 - j12 * j21
        x = x - (j22 * rx - j12 * ry) / det
        y = y - (j11 * ry - j21 * rx) / det
    return x, y


def _fisheye_ray(x, y, coefficients):
    """Directions in the camera frame of equidistant fisheye image points (normalised: divided by the focal
    length): the distorted angle off the axis is their distance from the centre, solved for the angle."""
    k1, k2, k3, k4 = coefficients
    distorted = np.hypot(x, y)
    angle = distorted.copy()
    for _ in range(UNDISTORT_STEPS):
        t2 = angle * angle
        value = angle * (1 + k1 * t2 + k2 * t2**2 + k3 * t2**3 + k4 * t2**4) - distorted
        slope = 1 + 3 * k1 * t2 + 5 * k2 * t2**2 + 7 * k3 * t2**3 + 9 * k4 * t2**4
        angle = angle - value / slope
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(distorted > 0, np.sin(angle) / distorted, 0.0)
    return np.column_stack([x * scale, y * scale, np.cos(angle)])


def largest_angle(settings: CameraSettings) -> float:
    """rad: the largest angle off the optical axis the lens takes in: half a fisheye's widest field of view, a
    right angle for the others (their image bounds what they see)."""
    return 0.5 * max(settings.fov) if settings.model == "fisheye" else 0.5 * math.pi


def mounted(model: str, resolution: tuple[int, int], focal: tuple[float, float], centre: tuple[float, float],
            distortion: tuple[float, ...], mount, angles, largest: float) -> Camera:
    """A camera of lens ``model`` with these intrinsics and distortion, at ``mount`` (x, y, height, mm) in the robot
    frame, turned by ``angles`` (yaw, pitch down, roll; rad)."""
    yaw, pitch, roll = (float(a) for a in angles)
    forward = np.array([math.cos(yaw) * math.cos(pitch), math.sin(yaw) * math.cos(pitch), -math.sin(pitch)])
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    down = np.cross(forward, right)
    right, down = math.cos(roll) * right + math.sin(roll) * down, -math.sin(roll) * right + math.cos(roll) * down
    return Camera(model, tuple(resolution), (float(focal[0]), float(focal[1])), (float(centre[0]), float(centre[1])),
                  tuple(float(d) for d in distortion), np.array(mount, dtype=np.float64),
                  np.column_stack([right, down, forward]), largest)


def intrinsics(settings: CameraSettings) -> tuple[float, float, float, float]:
    """The lens's [fx, fy, cx, cy] (px): the profile's, or from its field of view, centred."""
    width, height = settings.resolution
    if settings.intrinsics:
        fx, fy, cx, cy = settings.intrinsics
        return float(fx), float(fy), float(cx), float(cy)
    if settings.model == "fisheye":
        return width / settings.fov[0], height / settings.fov[1], width / 2, height / 2
    return (width / 2) / math.tan(settings.fov[0] / 2), (height / 2) / math.tan(settings.fov[1] / 2), width / 2, height / 2


def camera_for(settings: CameraSettings) -> Camera:
    """The camera a profile describes; intrinsics from the field of view where none are given."""
    fx, fy, cx, cy = intrinsics(settings)
    half = largest_angle(settings)
    if settings.model == "fisheye" and half >= math.pi:
        raise MsliceError(f"[camera] fov {list(settings.fov)}: a fisheye lens takes in less than 2 pi rad")
    if settings.mount[2] <= 0:
        raise MsliceError(f"[camera] mount {list(settings.mount)}: the camera stands {settings.mount[2]:g} mm above the "
                          "floor; it must stand above it to see the pattern")
    camera = mounted(settings.model, tuple(settings.resolution), (fx, fy), (cx, cy), tuple(settings.distortion),
                     settings.mount, settings.mount_angles, half)
    if footprint(camera, VIEW_REACH)[1] == 0.0:
        raise MsliceError(f"[camera] mount_angles {list(settings.mount_angles)}: no pixel of the camera sees the floor "
                          f"within {VIEW_REACH / 1000:g} m (it looks at or above the horizon); pitch it down")
    return camera


def dots_in_view(camera: Camera, dots: np.ndarray) -> np.ndarray:
    """Pixels (k, 2) of pattern dots (k, 2) on the floor, given in the robot frame: where the camera sees its own
    pattern whenever the robot keeps to its plan."""
    return camera.project(on_floor(np.asarray(dots, dtype=np.float64)))[0]
