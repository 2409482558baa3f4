"""The pattern stage of a plan already made: every robot's servo pattern track from its schedule, checked.

``mslice pattern`` runs this on the schedules of a job directory, as a
projector would be fed them: each robot's pattern at every projector frame
is its schedule's base pose on the shared clock (invariant 7), in its own
colour, and the plan with those tracks must pass the checker.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..check.checker import check_plan
from ..check.report import CheckParams, CheckReport
from ..motion.timing import Trajectory
from ..profile import Profile
from ..projector.pattern import PatternParams, Track, pattern_params, planned_track, robot_colours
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
    projectors, from 1), whether the robot extrudes then, and over how many frames the two cross-fade into it."""

    @property
    def frames(self) -> int:
        return int(max(len(t.t) for t in self.tracks))


def plan_patterns(trajectories: Sequence[Trajectory], robots: Sequence[RobotId], walls: Sequence[LayerWalls],
                  profile: Profile, params: CheckParams, jobs: int = 1) -> Patterns:
    """The pattern tracks of ``robots`` with schedules ``trajectories``, from t = 0 to the
    plan's end at the projector's frame rate, and the check of the plan with them."""
    pattern = pattern_params(profile)
    makespan = max(t.duration for t in trajectories)
    rate = pattern.frame_rate
    tracks = tuple(planned_track(t, pattern, makespan, jobs) for t in trajectories)
    report = check_plan(trajectories, walls, params, tracks, pattern, jobs)
    every = robot_colours(max(robots).number, profile.projector.pattern_colours)
    colours = tuple(every[robot] for robot in robots)
    handed = tuple({"robot": robot.number, "frame": int(frame), "t": round(float(track.t[frame]), 6),
                    "from": int(track.tile[frame - 1]) + 1, "to": int(track.tile[frame]) + 1,
                    "extruding": bool(_held(traj.extruding, traj.t, float(track.t[frame]))),
                    "cross_fade": int(_fade(track.blend, frame))}
                   for robot, traj, track in zip(robots, trajectories, tracks) for frame in hand_overs(track.tile))
    return Patterns(pattern, tracks, colours, rate, report, handed)


def _fade(blend: np.ndarray, frame: int) -> int:
    """Frames over which the pattern cross-fades into the hand-over at ``frame``."""
    start = frame
    while start > 0 and blend[start - 1] > 0.0:
        start -= 1
    return frame - start


def _held(values: np.ndarray, t: np.ndarray, at: float):
    """A column that changes in steps, at time ``at``: the sample at or before it."""
    return values[min(max(int(np.searchsorted(t, at, side="right")) - 1, 0), len(t) - 1)]
