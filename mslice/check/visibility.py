"""Invariant 9: every robot's camera sees every dot of its own pattern, at every projector frame.

A dot is seen when it projects inside the camera's image with a margin of at
least its own diameter there; when the line of sight from the camera to it
crosses no robot's body (base: a cylinder of ``body_height``; arm: the strip
from its joint to the nozzle, ``arm_width`` wide, from the nozzle tip up by
``arm_height``) and no printed material standing higher than the line; and
when it does not fall on printed material (a dot on a wall's top is seen
displaced). Robots are where their schedules put them at the frame's time,
patterns where their tracks say, material what was printed before.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import shapely

from ..camera.model import Camera, dot_across
from ..geometry import frame_to_floor, lengths, point_segment, segment_segment, sight_stretch
from ..motion.kinematics import Kinematics
from ..motion.timing import Trajectory
from ..projector.pattern import PatternParams, Track, base_pose_at, dots_on_floor
from ..robot.identity import RobotId, fleet
from .material import Material, maybe_within, near_material
from .report import Collector, Sight

FRAMES = 20_000
"""Frames looked at together (bounds the memory of long prints)."""


@dataclass(frozen=True, eq=False)
class _Frames:
    """Every robot's pose at a run of projector frames: base, heading, arm angle, nozzle height."""

    t: np.ndarray
    poses: list[tuple[np.ndarray, ...]]


class _Findings:
    """What fails, by robot, dot and cause, over every run of frames: the first frame of each and how many frames
    fail, so that the report is the same however many frames are looked at together."""

    def __init__(self):
        self.found: dict[tuple[int, int, str], list] = {}

    def add(self, robot: RobotId, track: Track, dots: np.ndarray, k: int, frame: int, amount: float, unit: str, what: str,
            count: int) -> None:
        """Dot ``k`` (from 0) of ``robot`` fails for ``what`` at ``count`` frames, first at row ``frame`` of
        ``track``."""
        key = (robot, int(k), what)
        if key in self.found:
            self.found[key][-1] += count
            return
        self.found[key] = [float(track.t[frame]), float(dots[frame, k, 0]), float(dots[frame, k, 1]), amount, unit,
                           int(track.frame[frame]), count]

    def report(self, out: Collector) -> None:
        for (robot, k, what), (t, x, y, amount, unit, frame, count) in self.found.items():
            out.add_one(9, robot, t, x, y, amount, unit, f"at frame {frame} dot {k} of the pattern {what}", count)


def check_visibility(out: Collector, trajectories: Sequence[Trajectory], tracks: Sequence[Track], kin: Kinematics,
                     pattern: PatternParams, sight: Sight, material: Material, until_found: bool = False) -> None:
    """Invariant 9 for every robot and frame (see the module); ``until_found``: only up to the first block of
    FRAMES frames that fails."""
    found = _Findings()
    frames = max(len(track.t) for track in tracks)
    for start in range(0, frames, FRAMES):
        rows = slice(start, start + FRAMES)
        t = tracks[int(np.argmax([len(track.t) for track in tracks]))].t[rows]
        poses = []
        for traj in trajectories:
            held = np.clip(t, traj.t[0], traj.t[-1])
            x, y, theta = base_pose_at(traj, held)
            poses.append((x, y, theta, np.interp(held, traj.t, traj.phi), np.interp(held, traj.t, traj.z)))
        now = _Frames(t, poses)
        for robot, track in zip(fleet(len(tracks)), tracks):
            part = track.part(rows)
            if len(part.t):
                _one_robot(found, robot, part, now, kin, pattern, sight, material)
        if until_found and found.found:
            break
    found.report(out)


def _one_robot(out: _Findings, robot: RobotId, track: Track, now: _Frames, kin: Kinematics, pattern: PatternParams,
               sight: Sight, material: Material) -> None:
    count = len(track.t)
    x, y, theta, _, _ = (a[:count] for a in now.poses[robot])
    dots = dots_on_floor(track, pattern.layout)
    radius = 0.5 * pattern.dot_size
    camera = frame_to_floor(x, y, theta, [sight.camera.position[:2]])[:, 0]
    height = float(sight.camera.position[2])
    # In the image, with a dot's diameter to spare.
    local = _in_robot_frame(dots, x, y, theta)
    pixels = _project(sight.camera, local)
    room = sight.camera.in_image(pixels.reshape(-1, 2), dot_across(sight.camera, local, radius).reshape(-1))
    room = room.reshape(count, -1)
    _report(out, robot, track, dots, room < 0, -room, "px", "is not in its camera's image with a dot's diameter to spare")
    # On printed material.
    for k in range(dots.shape[1]):
        near = np.flatnonzero(maybe_within(material, dots[:, k, 0], dots[:, k, 1], radius + 0.5 * sight.bead_width))
        frame, piece, gap = near_material(material, dots[near, k, 0], dots[near, k, 1], track.t[near],
                                          radius + 0.5 * sight.bead_width)
        if len(frame):
            first = frame == frame.min()
            out.add(robot, track, dots, k, int(near[frame.min()]), float(radius + 0.5 * sight.bead_width - gap[first].min()),
                    "mm", "falls on printed material", len(np.unique(frame)))
    _hidden_by_material(out, robot, track, dots, camera, height, sight, material)
    _hidden_by_robots(out, robot, track, dots, camera, height, now, kin, sight)


def _in_robot_frame(dots: np.ndarray, x, y, theta) -> np.ndarray:
    """Floor dots (frames, k, 2) in the robot frame of each frame's pose."""
    dx, dy = dots[..., 0] - x[:, None], dots[..., 1] - y[:, None]
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def _project(camera: Camera, local: np.ndarray) -> np.ndarray:
    flat = local.reshape(-1, 2)
    pixels, _ = camera.project(np.column_stack([flat, np.zeros(len(flat))]))
    return pixels.reshape(local.shape)


def _report(out: _Findings, robot: RobotId, track: Track, dots: np.ndarray, bad: np.ndarray, amount: np.ndarray,
            unit: str, what: str) -> None:
    """Each dot that ``bad`` flags at some frame, at its first such frame."""
    for k in np.flatnonzero(bad.any(axis=0)):
        i = int(np.argmax(bad[:, k]))
        out.add(robot, track, dots, k, i, float(np.nan_to_num(amount[i, k], posinf=1e9)), unit, what,
                int(bad[:, k].sum()))


def _hidden_by_material(out: _Findings, robot, track, dots, camera, height, sight: Sight, material: Material) -> None:
    """Lines of sight that pass, in plan within half a bead of material printed before the frame, lower than the
    bead's top: each line's stretch below a bead's top measured exactly against that bead's centre-line."""
    if len(material.pieces) == 0:
        return
    half = 0.5 * sight.bead_width
    for k in range(dots.shape[1]):
        # The stretch of each line below the highest material: only there can it pass under a bead's top.
        start, end, low = sight_stretch(camera, height, dots[:, k], 0.0, float(material.top.max()))
        middle = 0.5 * (start + end)
        reach = 0.5 * float(np.max(lengths(end - start), initial=0.0)) + half
        near = np.flatnonzero(low & maybe_within(material, middle[:, 0], middle[:, 1], reach))
        if len(near) == 0:
            continue
        lines = shapely.linestrings(np.stack([start[near], end[near]], axis=1))
        line, piece = material.tree.query(lines, predicate="dwithin", distance=half)
        frames = near[line]
        keep = material.first[piece] <= track.t[frames]
        frames, piece = frames[keep], piece[keep]
        found, depth = _under_beads(material, camera[frames], height, dots[frames, k], track.t[frames], piece, half)
        if len(found):
            hidden = frames[found]
            i = int(hidden.min())
            out.add(robot, track, dots, k, i, float(depth[hidden == i].max()), "mm",
                    "is hidden from its camera by printed material", len(np.unique(hidden)))


def _under_beads(material: Material, eye, height: float, dot, t, piece, half: float) -> tuple[np.ndarray, np.ndarray]:
    """Of lines of sight paired with material pieces, the pairs (indices) where the line passes under the piece's
    bead, and by how much (mm into the bead, in plan). Each of the piece's segments printed by ``t`` is measured
    against the stretch of the line below that segment's top."""
    a, b = material.spans[piece, 0], material.spans[piece, 1]
    pair = np.repeat(np.arange(len(piece)), b - a - 1)
    j = np.arange(len(pair)) - np.repeat(np.cumsum(b - a - 1) - (b - a - 1), b - a - 1) + np.repeat(a, b - a - 1)
    printed = material.times[j + 1] <= t[pair]
    pair, j = pair[printed], j[printed]
    top = np.maximum(material.heights[j], material.heights[j + 1])
    start, end, stands = sight_stretch(eye[pair], height, dot[pair], 0.0, top)
    depth = half - segment_segment(start, end, material.path[j], material.path[j + 1])
    under = stands & (depth > 0)
    found = np.unique(pair[under])
    most = np.zeros(len(piece))
    np.maximum.at(most, pair[under], depth[under])
    return found, most[found]


def _hidden_by_robots(out: _Findings, robot, track, dots, camera, height, now: _Frames, kin: Kinematics,
                      sight: Sight) -> None:
    """Lines of sight through a robot's body (a cylinder of ``base_radius`` up to ``body_height``) or arm (a capsule
    of half ``arm_width`` round its joint-to-nozzle segment, from the nozzle tip up by ``arm_height``): the robot's
    own, wherever its camera sits, and the others'. Exact: each line's stretch at the shape's heights against the
    shape in plan."""
    count = len(track.t)
    # Below the bodies' top: the same stretch of each line whichever robot's body is measured against it.
    below_top = [sight_stretch(camera, height, dots[:, k], 0.0, sight.body_height) for k in range(dots.shape[1])]
    for other, (x, y, theta, phi, z) in zip(fleet(len(now.poses)), now.poses):
        x, y, theta, phi, z = (a[:count] for a in (x, y, theta, phi, z))
        centre = np.column_stack([x, y])
        joint, nozzle = kin.arm_segments(x, y, theta, phi)
        for k in range(dots.shape[1]):
            start, end, stands = below_top[k]
            base = np.where(stands, kin.base_radius - point_segment(centre, start, end), -np.inf)
            start, end, stands = sight_stretch(camera, height, dots[:, k], z, z + sight.arm_height)
            arm = np.where(stands, 0.5 * kin.arm_width - segment_segment(start, end, joint, nozzle), -np.inf)
            for depth, shape in ((base, "base"), (arm, "arm")):
                hit = np.flatnonzero(depth > 0)
                if len(hit):
                    whose = f"its own robot's {shape}" if other == robot else f"{other.name}'s {shape}"
                    out.add(robot, track, dots, k, int(hit[0]), float(depth[hit[0]]), "mm",
                            f"is hidden from its camera by {whose}", len(hit))
