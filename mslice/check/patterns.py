"""Invariant 7: every pattern track is its schedule's base pose on the shared clock, through the homography, and
no pattern dot leaves the projected image or falls on a robot's base or arm."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..constants import PATTERN_FLOOR_SLACK, PATTERN_HEADING_SLACK, PATTERN_PIXEL_SLACK
from ..geometry import wrap_angle
from ..motion.kinematics import Kinematics
from ..motion.timing import Trajectory
from ..projector.pattern import PatternParams, Track, base_pose_at, dots_on_floor, frame_count, image_pose, pattern_pose
from ..projector.tiles import next_tiles
from ..robot.identity import fleet
from .report import CheckParams, Collector

FRAME_CHUNK = 100_000
"""Frames checked at once for invariant 7 (bounds the memory of long prints)."""


def check_patterns(out: Collector, trajectories: Sequence[Trajectory], tracks: Sequence[Track], params: CheckParams,
                   pattern: PatternParams) -> None:
    """Invariant 7: tracks follow the schedules; dots stay in the image and off every robot."""
    kin = params.kinematics
    frames = frame_count(max(t.duration for t in trajectories), pattern.frame_rate)
    for robot, traj, track in zip(fleet(len(tracks)), trajectories, tracks):
        if len(track.t) != frames:
            out.add_one(7, robot, track.t[-1], track.x[-1], track.y[-1], abs(frames - len(track.t)), "frames",
                        f"the pattern track has {len(track.t)} frames, the plan {frames} at {pattern.frame_rate:g} Hz",
                        1)
        x, y, theta = base_pose_at(traj, track.t)
        centre, heading = pattern_pose(x, y, theta, pattern.offsets(robot, track.t))
        pixels, angle = _drawn_pose(pattern, track.tile, centre, heading)
        unheld = np.flatnonzero((track.tile < 0) | (track.tile >= len(pattern.tiles)))
        if len(unheld):
            i = unheld[0]
            # How far the pattern reaches past the edge of the projector that comes nearest to holding it whole.
            reach = pattern.tiles.beyond(dots_on_floor(track.part(slice(i, i + 1)), pattern.layout)[0],
                                         pattern.dot_size)[0].max(axis=0).min()
            out.add_one(7, robot, track.t[i], track.x[i], track.y[i], float(reach), "px",
                        f"pattern frame {int(track.frame[i])} straddles a seam: none of the {len(pattern.tiles)} "
                        "projectors holds the whole pattern, the nearest missing it", len(unheld))
        for off, slack, unit, what in (
                (np.hypot(centre[:, 0] - track.x, centre[:, 1] - track.y), PATTERN_FLOOR_SLACK, "mm",
                 "is not where the schedule's pose puts it on the floor"),
                (np.hypot(pixels[:, 0] - track.u, pixels[:, 1] - track.v), PATTERN_PIXEL_SLACK, "px",
                 "is off the schedule's pose"),
                (np.abs(wrap_angle(heading - track.theta)), PATTERN_HEADING_SLACK, "rad",
                 "turned from the schedule's heading"),
                (np.abs(wrap_angle(angle - track.angle)), PATTERN_HEADING_SLACK, "rad",
                 "is turned in the image from the schedule's heading")):
            wrong = np.flatnonzero(off > slack)
            if len(wrong):
                i = wrong[0]
                out.add_one(7, robot, track.t[i], track.x[i], track.y[i], off[i] - slack, unit,
                            f"pattern frame {int(track.frame[i])} {what}", len(wrong))
    for start in range(0, max((len(tr.t) for tr in tracks), default=0), FRAME_CHUNK):
        dots_where_seen(out, trajectories, tracks, kin, pattern, slice(start, start + FRAME_CHUNK))


def dots_where_seen(out: Collector, trajectories, tracks, kin: Kinematics, pattern: PatternParams, rows: slice) -> None:
    """For the frames ``rows``: every dot inside the projected image and off every robot's body."""
    radius = 0.5 * pattern.dot_size
    for robot, track in zip(fleet(len(tracks)), tracks):
        part = track.part(rows)
        if len(part.t) == 0:
            continue
        poses = []  # every robot where it is at the frames' times
        for traj in trajectories:
            x, y, theta = base_pose_at(traj, part.t)
            phi = np.interp(np.clip(part.t, traj.t[0], traj.t[-1]), traj.t, traj.phi)
            poses.append((x, y, theta, phi))
        dots = dots_on_floor(part, pattern.layout)
        frames, count = dots.shape[:2]
        flat = dots.reshape(-1, 2)
        reach, pixels = pattern.tiles.beyond(flat, pattern.dot_size)
        tile = np.repeat(part.tile, count)
        drawn = np.clip(tile, 0, len(pattern.tiles) - 1)
        outside = reach[np.arange(len(flat)), drawn]
        bad = np.flatnonzero((outside > 0) & (tile >= 0))
        if len(bad):
            i = bad[0]
            u, v = pixels[drawn[i], i]
            where = f"projector {drawn[i] + 1}'s image" if len(pattern.tiles) > 1 else "the projected image"
            out.add_one(7, robot, part.t[i // count], flat[i, 0], flat[i, 1], outside[i], "px",
                        f"a pattern dot leaves {where} (at pixel {u:.1f}, {v:.1f})", len(bad))
        towards = np.repeat(next_tiles(part.tile, part.blend), count)
        fading = np.flatnonzero(towards >= 0)
        beyond = reach[fading, towards[fading]]
        bad = fading[beyond > 0]
        if len(bad):
            i = bad[0]
            out.add_one(7, robot, part.t[i // count], flat[i, 0], flat[i, 1], float(beyond.max()), "px",
                        f"a pattern cross-fading to projector {towards[i] + 1} has a dot outside its image", len(bad))
        for other, pose in zip(fleet(len(poses)), poses):
            depth = radius - kin.body_distance(flat, tuple(np.repeat(a, count) for a in pose))
            covered = np.flatnonzero(depth > 0)
            if len(covered):
                i = covered[0]
                whose = "its own" if other == robot else f"{other.name}'s"
                out.add_one(7, robot, part.t[i // count], flat[i, 0], flat[i, 1], depth[i], "mm",
                            f"a pattern dot falls on {whose} body", len(covered))


def _drawn_pose(pattern: PatternParams, tile: np.ndarray, centre: np.ndarray, heading: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """The pattern's centre and heading in the image of the projector each frame is drawn by (``tile``)."""
    pixels, angle = np.zeros_like(centre), np.zeros(len(centre))
    for k, homography in enumerate(pattern.tiles.homographies):
        rows = np.flatnonzero(tile == k) if len(pattern.tiles) > 1 else slice(None)
        pixels[rows], angle[rows] = image_pose(homography, centre[rows], heading[rows])
    return pixels, angle
