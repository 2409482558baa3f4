"""Servo patterns: the dots the projector draws for each robot, on the schedule's clock.

Each robot watches its own pattern: ``pattern_dots`` dots ``pattern_spacing``
apart, laid out in the robot frame around ``pattern_offset`` (in its
camera's view), in a colour of its own. The pattern *is* the motion command,
so its track is the schedule's base pose, sampled at the projector's frame
rate and mapped to pixels through the homography.
"""

from __future__ import annotations

import colorsys
import dataclasses
import functools
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..constants import FLOOR_GUARD, SAME_TIME
from ..errors import MsliceError
from ..geometry import frame_to_floor
from ..motion.timing import Trajectory
from ..pool import in_pieces
from ..profile import Profile
from .homography import Homography, tiles_for
from .tiles import Tiles


def dot_layout(count: int, spacing: float) -> np.ndarray:
    """Dot offsets (count, 2) in the pattern frame: a row along x with a shorter arm along y.

    Three dots in a row ahead of the centre and the rest to the side make the
    pattern asymmetric, so that its heading can be read from it.
    """
    steps = [(0, 0), (1, 0), (2, 0), (0, 1), (-1, 0), (0, -1), (3, 0), (0, 2), (-2, 0), (0, -2)]
    while len(steps) < count:
        k = len(steps) // 4 + 1
        steps += [(k + 2, 0), (0, k + 1), (-(k + 1), 0), (0, -(k + 1))]
    return spacing * np.array(steps[:count], dtype=np.float64)


def robot_colours(robots: int, chosen: Sequence[Sequence[int]] = ()) -> list[tuple[int, int, int]]:
    """The pattern colours (8-bit RGB) of robots 1 to ``robots``: the ``chosen`` ones (``projector.pattern_colours``)
    if any, else saturated colours with their hues spread evenly round the wheel."""
    if chosen:
        if len(chosen) < robots:
            raise MsliceError(f"[projector] pattern_colours gives {len(chosen)} colour(s) for {robots} robots: give one "
                              "per robot, or none")
        return [tuple(int(c) for c in colour) for colour in chosen[:robots]]
    return [_spread_colour(robot, robots) for robot in range(robots)]


def _spread_colour(robot: int, robots: int) -> tuple[int, int, int]:
    """The colour of the robot at place ``robot`` (from 0) of ``robots``: hues spread round the wheel."""
    hue = (robot / max(robots, 2)) % 1.0
    r, g, b = colorsys.hsv_to_rgb(hue, 1.0, 1.0)
    return round(255 * r), round(255 * g), round(255 * b)


@dataclass(frozen=True, eq=False)
class Track:
    """A robot's pattern at each projector frame: floor pose of the pattern frame and its pixels.

    frame, t (s); x, y (mm), theta (rad): the pattern centre and heading on the floor;
    u, v (px), angle (rad): the same in the image of the projector drawing it; tile: that projector (from 0, in the
    profile's order; -1 where none holds the whole pattern), all 0 with one projector; blend: see below.
    """

    frame: np.ndarray
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    u: np.ndarray
    v: np.ndarray
    angle: np.ndarray
    tile: np.ndarray | None = None
    blend: np.ndarray | None = None
    """The share of the frame's pattern drawn by the tile it is cross-fading to (0 to 1; 0 outside cross-fades)."""

    def __post_init__(self):
        if self.tile is None:
            object.__setattr__(self, "tile", np.zeros(len(self.frame), dtype=np.int64))
        if self.blend is None:
            object.__setattr__(self, "blend", np.zeros(len(self.frame)))

    def part(self, rows: slice) -> "Track":
        """The frames ``rows`` of the track."""
        return Track(*(getattr(self, f.name)[rows] for f in dataclasses.fields(self)))


def base_pose_at(traj: Trajectory, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The schedule's base pose at times ``t``, linearly between its samples, held after its end."""
    t = np.clip(t, traj.t[0], traj.t[-1])
    return np.interp(t, traj.t, traj.x), np.interp(t, traj.t, traj.y), np.interp(t, traj.t, traj.theta)


def pattern_pose(x, y, theta, offset) -> tuple[np.ndarray, np.ndarray]:
    """Pattern centres (n, 2) on the floor for base poses, the pattern's centre at ``offset`` in the robot frame (one
    (x, y), or one per pose (n, 2)); the pattern heading is the base heading."""
    theta = np.asarray(theta, dtype=np.float64)
    offset = np.broadcast_to(np.asarray(offset, dtype=np.float64), (len(theta), 2))
    c, s = np.cos(theta), np.sin(theta)
    return np.column_stack([np.asarray(x) + c * offset[:, 0] - s * offset[:, 1],
                            np.asarray(y) + s * offset[:, 0] + c * offset[:, 1]]), theta


def frame_count(duration: float, frame_rate: float) -> int:
    """Projector frames from t = 0 to ``duration`` (the plan's makespan), both ends included."""
    return int(np.floor(duration * frame_rate + FLOOR_GUARD)) + 1


def pattern_track(traj: Trajectory, homography: Homography, offset, frame_rate: float, duration: float,
                  jobs: int = 1) -> Track:
    """The pattern at every projector frame from t = 0 to ``duration`` (the plan's makespan), in pieces of frames on
    up to ``jobs`` processes (the same track whatever their number); ``offset``: where it is drawn in the robot
    frame, (x, y) throughout or, called with the frames' times, (n, 2) at each."""

    def rows(part: slice) -> tuple[np.ndarray, ...]:
        frames = np.arange(part.start, part.stop)
        t = frames / frame_rate
        x, y, theta = base_pose_at(traj, t)
        centre, heading = pattern_pose(x, y, theta, offset(t) if callable(offset) else offset)
        pixels, angle = image_pose(homography, centre, heading)
        return frames, t, centre[:, 0], centre[:, 1], heading, pixels[:, 0], pixels[:, 1], angle

    return Track(*in_pieces(rows, frame_count(duration, frame_rate), jobs))


def image_pose(homography: Homography, centre: np.ndarray, heading: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pattern centres (n, 2) in projector pixels and headings in the image, for centres and headings on the floor."""
    pixels = homography.to_pixels(centre)
    towards = homography.to_pixels(centre + np.column_stack([np.cos(heading), np.sin(heading)])) - pixels
    return pixels, np.arctan2(towards[:, 1], towards[:, 0])


def drawn(pixels: np.ndarray, rendering: str) -> np.ndarray:
    """Where the projector puts dots whose centres fall at ``pixels`` (..., 2): there when drawn anti-aliased
    (``projector.dot_rendering``), at the centre of the pixel they fall in when drawn whole-pixel."""
    return pixels if rendering == "anti-aliased" else np.floor(pixels) + 0.5


def dots_on_floor(track: Track, layout: np.ndarray) -> np.ndarray:
    """Floor positions (frames, dots, 2) of every dot of the pattern at every frame."""
    return frame_to_floor(track.x, track.y, track.theta, layout)


GLIDE = 8.0
"""s. How long a pattern takes to move between two places it is drawn at, linearly: the controller's wanted view of
it follows on the same clock, frame by frame (see :class:`Stretch`). On the U of ``examples/make_examples.py
--parts`` the simulated prototype's nozzle strays 0.62 mm at worst with 8 s glides and 0.64 mm with 2 s ones (the
farthest a stretch takes the pattern, 240 mm); slow glides keep the pattern's motion under the camera small."""


@dataclass(frozen=True)
class Stretch:
    """A stretch of a robot's print (``start`` to ``end``, s, longer than GLIDE) with its pattern drawn at ``offset``
    (robot frame), not where the plan draws it otherwise. The pattern glides there over the GLIDE s before
    ``start`` (from the stretch before, where that ends at ``start``), and back over the GLIDE s after ``end``
    (unless another stretch starts there): it never jumps under the camera. Stretches that do not touch are at
    least two glides apart."""

    start: float
    end: float
    offset: tuple[float, float]


def stretch_offsets(offset: tuple[float, float], stretches: Sequence[Stretch], t: np.ndarray) -> np.ndarray:
    """Where the pattern is drawn (robot frame, (n, 2)) at times ``t``: ``offset``, but in and round ``stretches``
    (in order, see :class:`Stretch`)."""
    t = np.asarray(t, dtype=np.float64)
    base = np.asarray(offset, dtype=np.float64)
    if not stretches:
        return np.tile(base, (len(t), 1))
    knots: list[tuple[float, np.ndarray]] = []
    for k, stretch in enumerate(stretches):
        here = np.asarray(stretch.offset, dtype=np.float64)
        touching = k > 0 and abs(stretches[k - 1].end - stretch.start) < SAME_TIME
        knots += [(stretch.start - GLIDE, np.asarray(stretches[k - 1].offset) if touching else base),
                  (stretch.start, here)]
        if k + 1 == len(stretches) or abs(stretches[k + 1].start - stretch.end) >= SAME_TIME:
            knots += [(stretch.end, here), (stretch.end + GLIDE, base)]
    at = np.array([k[0] for k in knots])
    return np.column_stack([np.interp(t, at, [k[1][i] for k in knots], left=base[i], right=base[i])
                            for i in (0, 1)])


@dataclass(frozen=True, eq=False)
class PatternParams:
    """The projectors and the servo pattern, in house units: what the pattern stage and invariant 7 need."""

    tiles: Tiles
    layout: np.ndarray
    offset: tuple[float, float]
    dot_size: float
    frame_rate: float = 30.0
    dot_rendering: str = "anti-aliased"
    stretches: tuple[tuple[Stretch, ...], ...] = ()
    """Each robot's stretches with the pattern drawn elsewhere than ``offset`` (robots past the end have none)."""

    def robot_stretches(self, robot: int) -> tuple[Stretch, ...]:
        return self.stretches[robot] if robot < len(self.stretches) else ()

    def offsets(self, robot: int, t: np.ndarray) -> np.ndarray:
        """Where robot ``robot``'s (from 0) pattern is drawn (robot frame, (n, 2)) at times ``t``."""
        return stretch_offsets(self.offset, self.robot_stretches(robot), t)

    @property
    def homography(self) -> Homography:
        """The first projector's homography: the one projector's, where there is one."""
        return self.tiles.homographies[0]

    @property
    def resolution(self) -> tuple[int, int]:
        return self.tiles.resolution

    @property
    def dots(self) -> np.ndarray:
        """Dot centres (n, 2) in the robot frame (x forward)."""
        return np.asarray(self.layout) + np.asarray(self.offset)[None, :]

    def floor(self):
        """The lit floor, the union of the projectors' images (a shapely geometry)."""
        return self.tiles.floor()

    def beyond_image(self, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """How far (px) each dot centred at ``centres`` (n, 2, floor) reaches past the lit floor's edge (<= 0: inside
        some projector's image), its radius in pixels taken from the mapping's local scale; and the centres in the
        pixels of the projector it reaches least beyond."""
        reach, pixels = self.tiles.beyond(centres, self.dot_size)
        best = np.argmin(reach, axis=1)
        rows = np.arange(len(centres))
        return reach[rows, best], pixels[best, rows]

    @property
    def dot_radius_px(self) -> float:
        """Half a dot's diameter in projector pixels, at the first image's mean scale."""
        return 0.5 * self.dot_size / self.homography.pixel_size(self.resolution)[1]


def pattern_params(profile: Profile) -> PatternParams:
    """The projectors and servo pattern of a profile."""
    pr = profile.projector
    return PatternParams(tiles=Tiles(tiles_for(pr), tuple(pr.resolution), pr.tile_margin,
                                     int(round(pr.blend_time * pr.frame_rate))),
                         layout=dot_layout(pr.pattern_dots, pr.pattern_spacing), offset=tuple(pr.pattern_offset),
                         dot_size=pr.pattern_dot_size, frame_rate=pr.frame_rate, dot_rendering=pr.dot_rendering)


def tile_reach(track: Track, pattern: PatternParams) -> np.ndarray:
    """How far (px) the worst dot of each frame's pattern reaches past each tile's edge (frames, tiles): at most 0
    where the tile holds the pattern whole."""
    frames = len(track.t)
    reach = np.empty((frames, len(pattern.tiles)))
    count = len(pattern.layout)
    for start in range(0, frames, TILE_CHUNK):
        part = track.part(slice(start, start + TILE_CHUNK))
        dots = dots_on_floor(part, pattern.layout).reshape(-1, 2)
        reach[start:start + len(part.t)] = pattern.tiles.beyond(dots, pattern.dot_size)[0].reshape(
            len(part.t), count, -1).max(axis=1)
    return reach


def extruding_at(traj: Trajectory, t: np.ndarray) -> np.ndarray:
    """Whether the robot extrudes at times ``t`` (its schedule's sample at or before each)."""
    held = np.clip(np.searchsorted(traj.t, t, side="right") - 1, 0, len(traj.t) - 1)
    return traj.extruding[held].astype(bool)


def planned_track(traj: Trajectory, pattern: PatternParams, duration: float, jobs: int = 1, robot: int = 0) -> Track:
    """Robot ``robot``'s (from 0) pattern at every projector frame to ``duration`` (the plan's makespan), drawn where
    its stretches put it, each frame by the projector :meth:`Tiles.assign` gives it (the one projector, where there
    is one)."""
    offset = functools.partial(pattern.offsets, robot) if pattern.robot_stretches(robot) else pattern.offset
    track = pattern_track(traj, pattern.homography, offset, pattern.frame_rate, duration, jobs)
    if len(pattern.tiles) == 1:
        return track
    reach = tile_reach(track, pattern)
    extruding = extruding_at(traj, track.t)
    tile = pattern.tiles.assign(reach, extruding)
    blend = pattern.tiles.cross_fades(tile, reach, extruding)
    u, v, angle = track.u.copy(), track.v.copy(), track.angle.copy()
    centre = np.column_stack([track.x, track.y])
    for k, homography in enumerate(pattern.tiles.homographies):
        rows = np.flatnonzero(tile == k)
        if len(rows):
            pixels, turned = image_pose(homography, centre[rows], track.theta[rows])
            u[rows], v[rows], angle[rows] = pixels[:, 0], pixels[:, 1], turned
    return Track(track.frame, track.t, track.x, track.y, track.theta, u, v, angle, tile, blend)


TILE_CHUNK = 100_000
"""Frames whose dots are set against every projector's image at once (bounds the memory of long prints)."""
