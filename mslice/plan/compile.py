"""Compile sliced walls into a checked plan: partition, moves, timing, schedule, sampled trajectories, the check.

This wires the stages for every robot: :mod:`mslice.fleet` (partition,
blocks of moves, schedule), :mod:`mslice.motion` (geometry and timing of
every move), :mod:`mslice.projector` (pattern tracks) and
:mod:`mslice.check` (the invariants). A plan that fails the checker is still
returned, with the report, so that the caller can say what failed; the CLI
refuses to write it.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import shapely

from ..check.checker import check_plan
from ..check.material import printed_material
from ..check.report import CheckParams, CheckReport, check_params, declared_overlap
from ..errors import MsliceError
from ..fleet.junctions import FleetShape
from ..fleet.partition import Partition
from ..fleet.schedule import AddedWait, Schedule
from ..fleet.separation import Shapes
from ..motion.move import MoveKind
from ..motion.path import PrintSettingsForMotion
from ..motion.timing import Limits, TimedMoves, Trajectory, sample
from ..pool import meanwhile
from ..profile import EDGE_PASSES_ALONE, Profile, check_consistent
from ..progress import Progress, quiet
from ..projector.pattern import PatternParams, Track, pattern_params, planned_track, robot_colours
from ..robot.identity import RobotId, fleet
from ..robot.kinematics import kinematics_for
from ..slicing.bead import filament_area
from ..slicing.walls import LayerWalls
from .homes import check_fleet, fill_homes, home_pose, part_outline
from .placement import STRETCH_MOST, STRETCH_SEARCH, STRETCH_STEP, PatternOffImage, leaves_image, pattern_failure, placements
from .stretches import restretch
from .times import least_work, single_robot_key, single_robot_time
from .tries import Setup, scheduled

IMAGE_MARGIN = 1.0
"""Distance (mm) travel keeps pattern dots inside the image's edge, beyond their radius."""


@dataclass(frozen=True, eq=False)
class RobotPlan:
    """One robot's timed moves and its sampled schedule."""

    robot: RobotId
    timed: TimedMoves
    trajectory: Trajectory
    track: Track | None = None

    def counts(self) -> dict[str, int]:
        """How many moves of each kind, by the kind's name."""
        kinds = [m.kind for m in self.timed.moves]
        return {kind.label: kinds.count(kind) for kind in MoveKind}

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
    partition: Partition | None = None
    waits: tuple[AddedWait, ...] = ()
    single_robot_time: float | None = 0.0
    """How long robot 1 alone would take (s), for the speedup; None where it cannot print the walls alone."""
    notes: tuple[str, ...] = ()
    """What the planner had to give up on the way, in words (e.g. fewer robots sharing an island)."""
    left_out: dict = field(default_factory=dict)
    """Wall (mm) left out at the joints of edge passes, per layer index: declared missing material."""
    scheduled_as: str = ""
    """How the schedule that worked was made: robots an island at most, and the try (e.g. in step)."""
    single_robot_key: str = ""
    """The digest ``single_robot_time`` was planned under (several robots only), for reuse by a later split."""
    least_work: float = 0.0
    """Time (s) no set of robots can print these walls in less, summed over the robots (:func:`least_work`)."""
    chosen_homes: str = ""
    """Where robots the profile and --homes give no home start and park, in words (empty: none such)."""
    single_robot_refused: str = ""
    """Why robot 1 alone cannot print the walls (``single_robot_time`` None), in the planner's words."""

    @property
    def makespan(self) -> float:
        return max((r.trajectory.duration for r in self.robots), default=0.0)

    @property
    def lower_bound(self) -> float:
        """No plan of these robots ends sooner (s): the least work of the walls shared evenly between them."""
        return self.least_work / len(self.robots)


def compile_plan(walls: Sequence[LayerWalls], bead_width: float, profile: Profile, *, robots: int = 1,
                 homes: Sequence[tuple[float, float, float]] | None = None,
                 quantize: Callable[[Trajectory], Trajectory] | None = None, resolution: dict | None = None,
                 progress: Progress | None = None, jobs: int = 1,
                 known_single: tuple[str, float] | None = None) -> Plan:
    """Partition, plan, schedule, time, sample and check the print of ``walls`` by ``robots`` robots.

    ``quantize`` (if given) rounds each sampled trajectory to the precision it
    will be written with, so that the checker verifies exactly what is written.
    ``jobs``: processes the stages may use (the plan is the same whatever their number). ``known_single``:
    a single-robot time planned before, with its :func:`single_robot_key`, reused if the key still holds.

    Where the pattern is drawn is a variable of the plan (:mod:`mslice.plan.placement`): where the profile's
    placement fails only for where the pattern is (invariants 7 and 9), the others are tried in turn, and the first
    that passes is kept (``Plan.pattern.offset``, with a note of why).
    """
    report = progress or quiet
    robot_colours(robots, profile.projector.pattern_colours)  # refused now, not after the plan is made
    offsets = placements(profile)
    first: tuple[Plan | None, str] | None = None
    off_at: list = []  # base poses where a placement tried took the pattern off the image
    pattern = pattern_params(profile)
    skipped = 0
    for offset in offsets:
        if leaves_image(pattern, offset, off_at):
            skipped += 1
            continue
        placed = dataclasses.replace(profile, projector=dataclasses.replace(profile.projector, pattern_offset=offset))
        try:
            # With other placements to try, a placement's check may stop at the pattern's first failures; after the
            # profile's own, a placement is only kept or dropped, so the pattern's invariants are checked first.
            plan = _plan_placed(walls, bead_width, placed, robots, homes, quantize, resolution, report, jobs,
                                known_single, verdict_only=len(offsets) > 1, pattern_first=first is not None)
        except PatternOffImage as exc:
            plan, failure = None, str(exc)
            off_at += exc.poses
        else:
            if plan.report.ok or not pattern_failure(plan.report):
                if first is not None:
                    plan = dataclasses.replace(plan, notes=(f"the pattern drawn at ({offset[0]:g}, {offset[1]:g}) mm "
                                                            f"from the base, not at the profile's "
                                                            f"({offsets[0][0]:g}, {offsets[0][1]:g}) mm: there, "
                                                            f"{first[1]}",) + plan.notes)
                return plan
            failure = str(plan.report.violations[0])
        first = first or (plan, failure)
        if len(offsets) > 1:
            report("trying another placement of the pattern", 0, 1)
    others = ""
    if len(offsets) > 1:
        others = (f"; of the {len(offsets) - 1} other places within {profile.projector.pattern_search:g} mm of it "
                  f"where the camera sees the whole pattern, {len(offsets) - 1 - skipped} planned fail too, and "
                  f"{skipped} would put it off the image where those did")
    plan, failure = first
    if plan is None:
        raise PatternOffImage(off_at, failure + others)
    note = f"the pattern at the profile's place fails the checker{others}"
    return dataclasses.replace(plan, notes=plan.notes + (note,))


def _plan_placed(walls: Sequence[LayerWalls], bead_width: float, profile: Profile, robots: int,
                 homes: Sequence[tuple[float, float, float]] | None,
                 quantize: Callable[[Trajectory], Trajectory] | None, resolution: dict | None, report: Progress,
                 jobs: int, known_single: tuple[str, float] | None, verdict_only: bool = False,
                 pattern_first: bool = False) -> Plan:
    """:func:`compile_plan` with the pattern where ``profile`` puts it; ``verdict_only``, ``pattern_first``: a failing
    plan's report may be partial (see :func:`~mslice.check.checker.check_plan`)."""
    setup = _setup(walls, bead_width, profile, robots, homes)
    key = single_robot_key(walls, setup.kin, setup.settings, setup.limits, setup.poses[0]) if robots > 1 else ""
    fresh = robots > 1 and (known_single is None or known_single[0] != key)
    known: dict = {}  # every move's profile planned so far, by profile_key: tries and the single robot reuse them
    # One robot alone, for the speedup, is planned on a worker while the fleet is (it needs nothing of the fleet's).
    background = fresh and jobs > 1
    alone = functools.partial(single_robot_time, walls, setup.kin, setup.settings, setup.limits, setup.poses[0], 1,
                              None if background else known)
    with meanwhile(alone, jobs if fresh else 1) as single_robot:
        refused = None
        candidates = scheduled(walls, setup, robots, profile.fleet.safety_distance, report, jobs, known)
        while True:
            try:
                split, sched, left_out, notes, how = next(candidates)
            except StopIteration:
                break
            except MsliceError:
                if refused is None:
                    raise
                break
            plans, verdict, params, pattern = _checked(walls, split, sched, left_out, setup, profile, bead_width,
                                                       resolution, quantize, report, jobs, notes, verdict_only,
                                                       pattern_first)
            if verdict.ok or robots == 1:
                refused = None
                break
            # A plan the checker refuses may pass partitioned otherwise: the next way is tried, and the first refused
            # plan returned (with its report) where none passes.
            notes.append(f"{how}: the plan fails the checker ({verdict.violations[0]})")
            refused = refused or (split, sched, left_out, how, plans, verdict, params, pattern)
        if refused is not None:
            split, sched, left_out, how, plans, verdict, params, pattern = refused
        makespan = max(r.trajectory.duration for r in plans)
        single, alone_refused = makespan, ""
        if fresh:
            report("planning one robot alone, for the speedup", 0, 1)
            try:
                single = single_robot()
            except MsliceError as exc:
                # Walls one robot cannot print may be the reason for a fleet: the plan stands, without a speedup.
                single, alone_refused, key = None, str(exc), ""
        elif robots > 1:
            single = known_single[1]
    return Plan(tuple(plans), verdict, params, pattern, split, sched.waits, single, tuple(notes), left_out, how,
                key, least_work(walls, setup.limits), setup.chosen_homes, alone_refused)


def _checked(walls: Sequence[LayerWalls], split: Partition, sched: Schedule, left_out: dict[int, float],
             setup: Setup, profile: Profile, bead_width: float, resolution: dict | None,
             quantize: Callable[[Trajectory], Trajectory] | None, report: Progress,
             jobs: int, notes: list[str], verdict_only: bool = False, pattern_first: bool = False
             ) -> tuple[list[RobotPlan], CheckReport, CheckParams, PatternParams]:
    """Every robot's schedule sampled (and rounded by ``quantize``), with its pattern track; the checker's verdict on
    them, the parameters it checked with, and the pattern they were checked with. Where the pattern fails only for
    where it is, the stretches that fail draw it elsewhere (:mod:`mslice.plan.stretches`), kept (with a note in
    ``notes``) if the plan then fails for nothing else."""
    plans = []
    for robot, robot_timed in zip(fleet(len(sched.timed)), sched.timed):
        report(f"{robot.name}: sampling", 0, 1)
        trajectory = sample(robot_timed, 1.0 / profile.robot.sample_rate, profile.print.pressure_advance, jobs)
        plans.append(RobotPlan(robot, robot_timed, quantize(trajectory) if quantize is not None else trajectory))
    makespan = max(r.trajectory.duration for r in plans)
    pattern = setup.pattern
    plans = [dataclasses.replace(r, track=planned_track(r.trajectory, pattern, makespan, jobs, r.robot)) for r in plans]
    report("checking invariants", 0, 1)
    params = check_params(profile, bead_width, resolution, declared_overlap(split.overlap_by_layer(), left_out))
    trajectories = [r.trajectory for r in plans]
    verdict = check_plan(trajectories, walls, params, [r.track for r in plans], pattern, jobs,
                         verdict_only=verdict_only, pattern_first=pattern_first)
    if not verdict.ok and pattern_failure(verdict) and setup.elsewhere:
        first_failure = str(verdict.violations[0])
        report("drawing the pattern elsewhere where it fails", 0, 1)
        mended = restretch(trajectories, [r.track for r in plans], pattern, params, printed_material(trajectories),
                           setup.elsewhere, makespan, jobs)
        if mended is not None:
            pattern, tracks = mended
            report("checking invariants", 0, 1)
            mended_verdict = check_plan(trajectories, walls, params, tracks, pattern, jobs, verdict_only=verdict_only,
                                        pattern_first=pattern_first)
            if mended_verdict.ok or not pattern_failure(mended_verdict):
                plans = [dataclasses.replace(r, track=track) for r, track in zip(plans, tracks)]
                verdict = mended_verdict
                moved = [s for robot in pattern.stretches for s in robot]
                notes.append(f"the pattern drawn elsewhere in the camera's view for {len(moved)} stretch(es), "
                             f"{sum(s.end - s.start for s in moved):.0f} s in all, where at its place it fails: "
                             f"{first_failure}")
            else:
                pattern = setup.pattern
    return plans, verdict, params, pattern


def _setup(walls: Sequence[LayerWalls], bead_width: float, profile: Profile, robots: int,
           homes: Sequence[tuple[float, float, float]] | None) -> Setup:
    """Refuse what cannot be planned at all, and resolve what every try needs."""
    if robots < 1:
        raise MsliceError(f"--robots must be at least 1, got {robots}")
    if not any(lw.loops for lw in walls):
        raise MsliceError("the job has no wall loops to print")
    check_consistent(profile, f"profile '{profile.name}'")
    if profile.print.edge_passes > 1 and robots > 1:
        raise MsliceError(f"[print] edge_passes = {profile.print.edge_passes}: {EDGE_PASSES_ALONE}; use --robots 1, "
                          "or edge_passes = 1")
    kin = kinematics_for(profile.robot)
    pattern = pattern_params(profile)
    outline = part_outline(walls)
    given = list(homes if homes is not None else profile.fleet.homes)
    homes = fill_homes(given, robots, outline, kin, pattern, profile.fleet.safety_distance)
    poses = tuple(home_pose(x, y, theta, outline, kin, profile.print.z_hop, profile.camera.mount[:2], pattern.dots)
                  for x, y, theta in homes)
    check_fleet(poses, outline, kin, profile, pattern, bead_width)
    f, p = profile.fleet, profile.print
    fleet = FleetShape(kinematics=kin, safety=f.safety_distance, overlap=f.junction_overlap * bead_width,
                       stagger=f.junction_stagger, corner_distance=f.junction_corner_distance,
                       travel_speed=p.travel_speed, dots=pattern.dots, dot_radius=0.5 * pattern.dot_size)
    # The places a stretch may draw the pattern at: every other one in the camera's view (none: held in place).
    elsewhere = placements(profile, STRETCH_SEARCH, STRETCH_MOST, STRETCH_STEP)[1:] if profile.projector.pattern_search else ()
    return Setup(kin, motion_settings(profile, bead_width, pattern), Limits.from_profile(profile, kin), pattern, outline,
                  poses, fleet, Shapes(kin, f.safety_distance, fleet.dots, fleet.dot_radius, f.lag_margin), bead_width,
                  _chosen(homes[len(given):], len(given)), elsewhere)


def _chosen(homes: Sequence[tuple[float, float, float]], before: int) -> str:
    """The note of the homes :func:`fill_homes` chose for the robots after the first ``before``."""
    if not homes:
        return ""
    places = ", ".join(f"{RobotId(before + k).name}: ({x:.0f}, {y:.0f}) mm, {math.degrees(theta):.0f} deg"
                       for k, (x, y, theta) in enumerate(homes))
    return (f"[fleet] homes gives {before} pose(s); the other robots start and park where mslice chose, clear of the "
            f"part and of each other ({places}); --homes sets them")


def motion_settings(profile: Profile, bead_width: float, pattern: PatternParams) -> PrintSettingsForMotion:
    """What motion planning needs of a profile: the print's keys, and where the pattern may go on the floor."""
    p = profile.print
    image = pattern.floor().buffer(-0.5 * pattern.dot_size - IMAGE_MARGIN)
    shapely.prepare(image)
    return PrintSettingsForMotion(bead_width=bead_width, filament_area=filament_area(p.filament_diameter),
                                  z_hop=p.z_hop, retract_length=p.retract_length,
                                  arc_tolerance=0.5 * p.path_tolerance, overprint_length=p.overprint_length,
                                  overprint_angle=p.overprint_angle, overprint_flow=p.overprint_flow,
                                  overprint_passes=p.overprint_passes, overprint_skip=tuple(p.overprint_skip),
                                  fixed_arm=profile.robot.corner_mode == "fixed-arm", edge_passes=p.edge_passes,
                                  image=image, pattern_dots=tuple(map(tuple, pattern.dots)),
                                  dot_radius=0.5 * pattern.dot_size, camera_at=tuple(profile.camera.mount[:2]),
                                  drive_speed=min(profile.robot.max_speed, p.travel_speed),
                                  turn_speed=profile.robot.max_angular_speed)
