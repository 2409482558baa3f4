"""Compile sliced walls into a checked plan: moves, timing, sampled schedule, invariant check.

This wires :mod:`mslice.motion` (geometry of every move), :mod:`mslice.timing`
(jerk-limited speed planning on the shared clock) and :mod:`mslice.checker`
(the invariants) for each robot. A plan that fails the checker is still
returned, with the report, so that the caller can say what failed; the CLI
refuses to write it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from .checker import CheckParams, CheckReport, PatternParams, check_plan, total_filament
from .errors import MsliceError
from .kinematics import kinematics_for
from .motion import Pose, PrintSettingsForMotion, plan_moves
from .moves import Drive
from .pattern import Track, dot_layout, pattern_track
from .projector import homography_for
from .profile import Profile
from .timing import MOTIONS, Limits, TimedMoves, Trajectory, sample, time_moves
from .walls import LayerWalls

Progress = Callable[[str, int, int], None]


@dataclass(frozen=True, eq=False)
class RobotPlan:
    """One robot's timed moves and its sampled schedule."""

    robot: int
    timed: TimedMoves
    trajectory: Trajectory
    track: Track | None = None

    def counts(self) -> dict[str, int]:
        kinds = [m.kind for m in self.timed.moves]
        return {kind: kinds.count(kind) for kind in MOTIONS}

    @property
    def print_length(self) -> float:
        return float(sum(m.length for m in self.timed.moves if m.extruding))


@dataclass(frozen=True, eq=False)
class Plan:
    """Every robot's plan and the checker's verdict on all of them together."""

    robots: tuple[RobotPlan, ...]
    report: CheckReport
    params: CheckParams
    pattern: PatternParams | None = None

    @property
    def makespan(self) -> float:
        return max((r.trajectory.duration for r in self.robots), default=0.0)


def check_params(profile: Profile, bead_width: float, resolution: dict | None = None) -> CheckParams:
    """The checker's view of a profile; ``resolution``: rounding step of each schedule column as written."""
    return CheckParams(
        kinematics=kinematics_for(profile.robot),
        limits=Limits.from_profile(profile),
        bead_width=bead_width,
        filament_diameter=profile.print.filament_diameter,
        path_tolerance=profile.print.path_tolerance,
        overprint_flow=profile.print.overprint_flow,
        pressure_advance=profile.print.pressure_advance,
        safety_distance=profile.fleet.safety_distance,
        z_travel=profile.robot.z_travel,
        resolution=dict(resolution or {}),
    )


def pattern_params(profile: Profile) -> PatternParams:
    """The projector and servo pattern of a profile, for invariant 7."""
    pr = profile.projector
    return PatternParams(homography=homography_for(pr), resolution=tuple(pr.resolution),
                         layout=dot_layout(pr.pattern_dots, pr.pattern_spacing), offset=tuple(pr.pattern_offset),
                         dot_size=pr.pattern_dot_size)


def compile_plan(walls: Sequence[LayerWalls], bead_width: float, profile: Profile, *, robots: int = 1,
                 homes: Sequence[tuple[float, float, float]] | None = None,
                 quantize: Callable[[Trajectory], Trajectory] | None = None, resolution: dict | None = None,
                 progress: Progress | None = None) -> Plan:
    """Plan, time, sample and check the print of ``walls`` by ``robots`` robots.

    ``quantize`` (if given) rounds each sampled trajectory to the precision it
    will be written with, so that the checker verifies exactly what is written.
    """
    if robots < 1:
        raise MsliceError(f"--robots must be at least 1, got {robots}")
    if robots > 1:
        raise MsliceError("several robots on one print are not supported yet: use --robots 1")
    if profile.robot.corner_mode != "compensate":
        raise MsliceError(f"[robot] corner_mode '{profile.robot.corner_mode}' is not supported yet: use 'compensate'")
    if not any(lw.loops for lw in walls):
        raise MsliceError("the job has no wall loops to print")
    homes = list(homes if homes is not None else profile.fleet.homes)
    if len(homes) < robots:
        raise MsliceError(f"[fleet] homes lists {len(homes)} poses for {robots} robots")
    kin = kinematics_for(profile.robot)
    p = profile.print
    settings = PrintSettingsForMotion(bead_width=bead_width, filament_area=math.pi * p.filament_diameter**2 / 4,
                                      z_hop=p.z_hop, retract_length=p.retract_length,
                                      arc_tolerance=0.5 * p.path_tolerance, overprint_length=p.overprint_length,
                                      overprint_angle=p.overprint_angle, overprint_flow=p.overprint_flow,
                                      overprint_passes=p.overprint_passes, overprint_skip=tuple(p.overprint_skip))
    limits = Limits.from_profile(profile)
    report = progress or (lambda stage, done, total: None)
    plans = []
    for robot in range(1, robots + 1):
        x, y, theta = homes[robot - 1]
        home = Pose(x, y, theta, 0.5 * math.pi, p.z_hop)
        report(f"robot {robot}: planning moves", 0, 1)
        moves = plan_moves(walls, kin, settings, home)
        report(f"robot {robot}: timing {len(moves)} moves", 0, 1)
        timed = time_moves(moves, limits)
        trajectory = sample(timed, 1.0 / profile.robot.sample_rate, p.pressure_advance)
        if quantize is not None:
            trajectory = quantize(trajectory)
        plans.append(RobotPlan(robot, timed, trajectory))
    pattern = pattern_params(profile)
    makespan = max(r.trajectory.duration for r in plans)
    plans = [RobotPlan(r.robot, r.timed, r.trajectory,
                       pattern_track(r.trajectory, pattern.homography, pattern.offset, profile.projector.frame_rate, makespan))
             for r in plans]
    report("checking invariants", 0, 1)
    params = check_params(profile, bead_width, resolution)
    verdict = check_plan([r.trajectory for r in plans], walls, params, [r.track for r in plans], pattern)
    return Plan(tuple(plans), verdict, params, pattern)


def robot_summary(plan: RobotPlan, profile: Profile) -> dict:
    """Per-robot numbers for job.json."""
    traj = plan.trajectory
    filament = total_filament([traj])
    overprint = total_filament([traj], overprint=True)
    area = math.pi * profile.print.filament_diameter**2 / 4
    counts = plan.counts()
    return {
        "print_time": round(traj.duration, 3),
        "print_length": round(plan.print_length, 3),
        "travel_length": round(float(sum(m.length for m in plan.timed.moves if isinstance(m, Drive))), 3),
        "filament_length": round(filament, 3),
        "volume": round(filament * area, 3),
        "mass": round(filament * area * profile.print.filament_density / 1000.0, 3),
        "overprint_filament": round(overprint, 3),
        "overprint_volume": round(overprint * area, 3),
        "samples": int(len(traj.t)),
        "moves": len(plan.timed.moves),
        "pivots": counts["pivot"],
        "arcs": counts["arc"],
        "overprints": counts["overprint"],
        "layers": int(len(np.unique(traj.layer[traj.layer >= 0]))),
        "time_by_motion": _time_by_motion(plan),
    }


def _time_by_motion(plan: RobotPlan) -> dict[str, float]:
    totals = {kind: 0.0 for kind in MOTIONS}
    for move, profile in zip(plan.timed.moves, plan.timed.profiles):
        totals[move.kind] += profile.duration
    return {k: round(v, 3) for k, v in totals.items()}
