"""The pattern stage of a plan already made: every robot's servo pattern track from its schedule, checked.

``mslice pattern`` runs this on the schedules of a job directory, as a
projector would be fed them: each robot's pattern at every projector frame
is its schedule's base pose on the shared clock (invariant 7), in its own
colour, and the plan with those tracks must pass the checker.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..check.checker import check_plan
from ..check.report import CheckParams, CheckReport
from ..motion.timing import Trajectory
from ..profile import Profile
from ..projector.pattern import (PatternParams, Stretch, Track, extruding_at, pattern_params, planned_track,
                                 robot_colours, tile_reach)
from ..projector.tiles import hand_overs
from ..robot.identity import RobotId
from ..slicing.walls import LayerWalls


@dataclass(frozen=True, eq=False)
class Patterns:
    """Every robot's pattern track and colour, the projector they are for, and the checker's verdict on the plan."""

    pattern: PatternParams
    tracks: tuple[Track, ...]
    colours: tuple[tuple[int, int, int], ...]
    frame_rate: float
    report: CheckReport
    hand_overs: tuple[dict, ...] = ()
    """Every hand-over of a robot's pattern from one projector to another: robot, frame, t (s), from and to (the
    projectors, from 1), whether the robot extrudes then, over how many frames the two cross-fade into it, the span
    (s) round it both hold the pattern whole, and at how many frames of it (with the tile margin to spare) the
    robot does not extrude: none for a hand-over while extruding, which is why it comes then."""

    @property
    def frames(self) -> int:
        return int(max(len(t.t) for t in self.tracks))


def plan_patterns(trajectories: Sequence[Trajectory], robots: Sequence[RobotId], walls: Sequence[LayerWalls],
                  profile: Profile, params: CheckParams, jobs: int = 1,
                  stretches: tuple[tuple[Stretch, ...], ...] = ()) -> Patterns:
    """The pattern tracks of ``robots`` with schedules ``trajectories``, from t = 0 to the
    plan's end at the projector's frame rate, drawn where the profile and each robot's ``stretches`` put them, and
    the check of the plan with them."""
    pattern = dataclasses.replace(pattern_params(profile), stretches=stretches)
    makespan = max(t.duration for t in trajectories)
    rate = pattern.frame_rate
    tracks = tuple(planned_track(t, pattern, makespan, jobs, robot) for robot, t in zip(robots, trajectories))
    report = check_plan(trajectories, walls, params, tracks, pattern, jobs)
    every = robot_colours(max(robots).number, profile.projector.pattern_colours)
    colours = tuple(every[robot] for robot in robots)
    handed = tuple({"robot": robot.number, "frame": int(frame), "t": round(float(track.t[frame]), 6),
                    "from": int(track.tile[frame - 1]) + 1, "to": int(track.tile[frame]) + 1,
                    "extruding": bool(extruding_at(traj, track.t[frame:frame + 1])[0]),
                    "cross_fade": int(_fade(track.blend, frame)), **_shared(track, traj, pattern, frame)}
                   for robot, traj, track in zip(robots, trajectories, tracks) for frame in hand_overs(track.tile))
    return Patterns(pattern, tracks, colours, rate, report, handed)


SHARED_SPAN = 300
"""Frames either side of a hand-over (10 s at 30 Hz) first searched for how long both projectors hold the pattern;
twice as many at each try where the span reaches the edge of those searched."""


def _shared(track: Track, traj: Trajectory, pattern: PatternParams, frame: int) -> dict:
    """Why a hand-over comes when it does: the span (s) round it in which both projectors hold the pattern whole,
    and at how many of its frames where both hold it with the tile margin to spare the robot does not extrude (a
    hand-over while extruding has none: it would have come at the first of them, :meth:`Tiles.assign`)."""
    span = SHARED_SPAN
    while True:
        lo, hi = max(frame - span, 0), min(frame + span, len(track.t))
        part = track.part(slice(lo, hi))
        reach = tile_reach(part, pattern)[:, [track.tile[frame - 1], track.tile[frame]]]
        both = (reach <= 0.0).all(axis=1)
        # Both hold it at the hand-over's frame, or at the one before (or neither, handed over as one loses it).
        at = frame - lo if both[frame - lo] else frame - 1 - lo
        if not both[at]:
            first, last = frame - lo, frame - lo + 1
            break
        apart = np.flatnonzero(~both)
        first = int(apart[apart < at].max(initial=-1)) + 1
        last = int(apart[apart > at].min(initial=len(part.t)))
        if (first > 0 or lo == 0) and (last < len(part.t) or hi == len(track.t)):
            break
        span *= 2
    roomy = (reach[first:last] <= -pattern.tiles.margin).all(axis=1)
    idle = int((roomy & ~extruding_at(traj, part.t[first:last])).sum())
    return {"shared": [round(float(part.t[first]), 6), round(float(part.t[last - 1]), 6)], "idle_frames": idle}


def _fade(blend: np.ndarray, frame: int) -> int:
    """Frames over which the pattern cross-fades into the hand-over at ``frame``."""
    start = frame
    while start > 0 and blend[start - 1] > 0.0:
        start -= 1
    return frame - start
