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

from ..camera.model import Camera, behind_body
from ..geometry import frame_to_floor, point_segment, segment_segment
from ..motion.timing import Trajectory
from ..projector.pattern import PatternParams, Track, base_pose_at, dots_on_floor
from ..robot.kinematics import DiffDriveArm
from .material import Material, maybe_within, near_material
from .report import Collector, Sight

SIGHT_STEP = 2.0
"""mm. Spacing of the points along a line of sight tested against bodies and material: under half a bead and a
tenth of an arm's width."""

FRAMES = 20_000
"""Frames looked at together (bounds the memory of long prints)."""


@dataclass(frozen=True, eq=False)
class _Frames:
    """Every robot's pose at a run of projector frames: base, heading, arm angle, nozzle height."""

    t: np.ndarray
    poses: list[tuple[np.ndarray, ...]]


def check_visibility(out: Collector, trajectories: Sequence[Trajectory], tracks: Sequence[Track], kin: DiffDriveArm,
                     pattern: PatternParams, sight: Sight, material: Material) -> None:
    """Invariant 9 for every robot and frame (see the module)."""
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
        for robot, track in enumerate(tracks):
            part = track.part(rows)
            if len(part.t):
                _one_robot(out, robot, part, now, kin, pattern, sight, material)


def _one_robot(out: Collector, robot: int, track: Track, now: _Frames, kin: DiffDriveArm, pattern: PatternParams,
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
    across = np.linalg.norm(_project(sight.camera, local + [radius, 0.0]) - _project(sight.camera, local - [radius, 0.0]),
                            axis=-1)
    room = sight.camera.in_image(pixels.reshape(-1, 2), across.reshape(-1)).reshape(count, -1)
    _report(out, robot, track, dots, room < 0, -room, "px", "is not in its camera's image with a dot's diameter to spare")
    # On printed material.
    for k in range(dots.shape[1]):
        near = np.flatnonzero(maybe_within(material, dots[:, k, 0], dots[:, k, 1], radius + 0.5 * sight.bead_width))
        frame, piece, gap = near_material(material, dots[near, k, 0], dots[near, k, 1], track.t[near],
                                          radius + 0.5 * sight.bead_width)
        if len(frame):
            i = near[frame[0]]
            out.add_one(9, robot + 1, track.t[i], dots[i, k, 0], dots[i, k, 1], radius + 0.5 * sight.bead_width - gap.min(),
                        "mm", f"at frame {int(track.frame[i])} dot {k} of the pattern falls on printed material",
                        len(np.unique(frame)))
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


def _report(out: Collector, robot: int, track: Track, dots: np.ndarray, bad: np.ndarray, amount: np.ndarray, unit: str,
            what: str) -> None:
    """One violation per dot that ``bad`` flags at some frame, at its first such frame."""
    for k in np.flatnonzero(bad.any(axis=0)):
        i = int(np.argmax(bad[:, k]))
        out.add_one(9, robot + 1, track.t[i], dots[i, k, 0], dots[i, k, 1], float(np.nan_to_num(amount[i, k], posinf=1e9)),
                    unit, f"at frame {int(track.frame[i])} dot {k} of the pattern {what}", int(bad[:, k].sum()))


def _sight_points(camera: np.ndarray, dot: np.ndarray, height: float, first: float, last: float):
    """Points (frames, n, 2) along the floor under each line of sight from ``camera`` (frames, 2) at ``height`` to
    ``dot`` (frames, 2), between shares ``first`` and ``last`` of the way to the dot, and the line's height there."""
    length = float(np.linalg.norm(dot - camera, axis=1).max(initial=0.0))
    n = max(2, int(np.ceil((last - first) * length / SIGHT_STEP)) + 1)
    share = np.linspace(first, last, n)
    points = camera[:, None, :] + share[None, :, None] * (dot - camera)[:, None, :]
    return points, height * (1.0 - share)


def _hidden_by_material(out, robot, track, dots, camera, height, sight: Sight, material: Material) -> None:
    """Lines of sight that pass under the top of material printed before the frame."""
    if len(material.top) == 0:
        return
    top = float(material.top.max())
    # Only the last stretch of a line, below the highest material, can pass under a top.
    share = max(0.0, 1.0 - top / height)
    for k in range(dots.shape[1]):
        reach = float(np.linalg.norm(dots[:, k] - camera, axis=1).max(initial=0.0)) * (1.0 - share) + sight.bead_width
        near = np.flatnonzero(maybe_within(material, dots[:, k, 0], dots[:, k, 1], reach))
        if len(near) == 0:
            continue
        points, level = _sight_points(camera[near], dots[near, k], height, share, 1.0)
        frames = np.repeat(near, points.shape[1])
        sample, piece, _ = near_material(material, points[..., 0].ravel(), points[..., 1].ravel(), track.t[frames],
                                         0.5 * sight.bead_width)
        under = material.top[piece] > np.tile(level, len(near))[sample]
        hit = np.unique(frames[sample[under]])
        if len(hit):
            i = int(hit[0])
            out.add_one(9, robot + 1, track.t[i], dots[i, k, 0], dots[i, k, 1], 1.0, "lines of sight",
                        f"at frame {int(track.frame[i])} dot {k} of the pattern is hidden from its camera by printed "
                        "material", len(hit))


def _hidden_by_robots(out, robot, track, dots, camera, height, now: _Frames, kin: DiffDriveArm, sight: Sight) -> None:
    """Lines of sight through a robot's base or arm: the robot's own (its camera must look past them) and the
    others'."""
    count = len(track.t)
    own = now.poses[robot]
    local = _in_robot_frame(dots, own[0][:count], own[1][:count], own[2][:count])
    for k in range(dots.shape[1]):
        blocked = behind_body(sight.camera, local[:, k], kin.base_radius, sight.body_height)
        if blocked.any():
            i = int(np.argmax(blocked))
            out.add_one(9, robot + 1, track.t[i], dots[i, k, 0], dots[i, k, 1], 1.0, "lines of sight",
                        f"at frame {int(track.frame[i])} dot {k} of the pattern is hidden from its camera by its own "
                        "robot's base", int(blocked.sum()))
    for other, (x, y, theta, phi, z) in enumerate(now.poses):
        x, y, theta, phi, z = (a[:count] for a in (x, y, theta, phi, z))
        centre = np.column_stack([x, y])
        joint, nozzle = kin.arm_segments(x, y, theta, phi)
        for k in range(dots.shape[1]):
            # In plan view first: only lines that pass over the robot's disc or arm can be hidden by it.
            over_arm = segment_segment(camera, dots[:, k], joint, nozzle) < 0.5 * kin.arm_width
            over_base = np.zeros(count, dtype=bool)
            if other != robot:
                reach = np.linalg.norm(dots[:, k] - camera, axis=1) + kin.base_radius
                close = np.flatnonzero(np.linalg.norm(centre - camera, axis=1) < reach)
                over_base[close] = point_segment(centre[close], camera[close], dots[close, k]) < kin.base_radius
            near = np.flatnonzero(over_base | over_arm)
            if len(near) == 0:
                continue
            points, level = _sight_points(camera[near], dots[near, k], height, 0.0, 1.0)
            flat = points.reshape(-1, 2)
            rows = np.repeat(near, points.shape[1])
            lift = np.tile(level, len(near))
            in_base = np.zeros(len(rows), dtype=bool)
            if other != robot:
                in_base = (np.hypot(flat[:, 0] - x[rows], flat[:, 1] - y[rows]) < kin.base_radius) & (lift < sight.body_height)
            on_arm = point_segment(flat, joint[rows], nozzle[rows]) < 0.5 * kin.arm_width
            in_arm = on_arm & (lift >= z[rows]) & (lift <= z[rows] + sight.arm_height)
            hit = np.unique(rows[in_base | in_arm])
            if len(hit):
                i = int(hit[0])
                whose = "its own robot's arm" if other == robot else f"robot {other + 1}'s body"
                out.add_one(9, robot + 1, track.t[i], dots[i, k, 0], dots[i, k, 1], 1.0, "lines of sight",
                            f"at frame {int(track.frame[i])} dot {k} of the pattern is hidden from its camera by {whose}",
                            len(hit))
