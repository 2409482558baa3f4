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
from typing import Callable, Iterator, Sequence

import numpy as np
import shapely

from ..check.checker import check_plan
from ..check.report import CheckParams, CheckReport, check_params, declared_overlap
from ..constants import SAME_POINT
from ..errors import MsliceError
from ..fleet.blocks import plan_moves
from ..fleet.junctions import FleetShape
from ..fleet.partition import Partition, partition
from ..fleet.schedule import AddedWait, Schedule, schedule
from ..fleet.separation import Shapes
from ..motion.move import MoveKind, Pose
from ..motion.path import PrintSettingsForMotion
from ..motion.timing import Limits, TimedMoves, Trajectory, sample, time_all
from ..pool import meanwhile, side_by_side
from ..profile import EDGE_PASSES_ALONE, Profile, check_consistent
from ..progress import Progress, quiet
from ..projector.pattern import PatternParams, Track, pattern_params, pattern_track, robot_colours
from ..robot.identity import RobotId, fleet
from ..robot.kinematics import Kinematics, kinematics_for
from ..slicing.bead import filament_area
from ..slicing.walls import LayerWalls
from .homes import check_fleet, check_idle, fill_homes, home_pose, part_outline
from .placement import PatternOffImage, leaves_image, pattern_failure, patterns_on_image, placements
from .times import corner_origin, least_work, loop_times, single_robot_key, single_robot_time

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
    single_robot_time: float = 0.0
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

    @property
    def makespan(self) -> float:
        return max((r.trajectory.duration for r in self.robots), default=0.0)

    @property
    def lower_bound(self) -> float:
        """No plan of these robots ends sooner (s): the least work of the walls shared evenly between them."""
        return self.least_work / len(self.robots)


@dataclass(frozen=True, eq=False)
class _Setup:
    """What every try of one compile shares: the robot, the motion settings and limits, the robots' homes and the
    shapes the partition and the scheduler keep apart."""

    kin: Kinematics
    settings: PrintSettingsForMotion
    limits: Limits
    pattern: PatternParams
    outline: object
    poses: tuple[Pose, ...]
    fleet: FleetShape
    shapes: Shapes
    bead_width: float
    chosen_homes: str = ""
    """Where robots the profile and --homes give no home start and park, in words (empty: none such)."""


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
            plan = _plan_placed(walls, bead_width, placed, robots, homes, quantize, resolution, report, jobs,
                                known_single)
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
                 jobs: int, known_single: tuple[str, float] | None) -> Plan:
    """:func:`compile_plan` with the pattern where ``profile`` puts it."""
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
        candidates = _scheduled(walls, setup, robots, profile.fleet.safety_distance, report, jobs, known)
        while True:
            try:
                split, sched, left_out, notes, how = next(candidates)
            except StopIteration:
                break
            except MsliceError:
                if refused is None:
                    raise
                break
            plans, verdict, params = _checked(walls, split, sched, left_out, setup, profile, bead_width, resolution,
                                              quantize, report, jobs)
            if verdict.ok or robots == 1:
                refused = None
                break
            # A plan the checker refuses may pass partitioned otherwise: the next way is tried, and the first refused
            # plan returned (with its report) where none passes.
            notes.append(f"{how}: the plan fails the checker ({verdict.violations[0]})")
            refused = refused or (split, sched, left_out, how, plans, verdict, params)
        if refused is not None:
            split, sched, left_out, how, plans, verdict, params = refused
        makespan = max(r.trajectory.duration for r in plans)
        single = makespan
        if fresh:
            report("planning one robot alone, for the speedup", 0, 1)
            single = single_robot()
        elif robots > 1:
            single = known_single[1]
    return Plan(tuple(plans), verdict, params, setup.pattern, split, sched.waits, single, tuple(notes), left_out, how,
                key, least_work(walls, setup.limits), setup.chosen_homes)


def _checked(walls: Sequence[LayerWalls], split: Partition, sched: Schedule, left_out: dict[int, float],
             setup: _Setup, profile: Profile, bead_width: float, resolution: dict | None,
             quantize: Callable[[Trajectory], Trajectory] | None, report: Progress,
             jobs: int) -> tuple[list[RobotPlan], CheckReport, CheckParams]:
    """Every robot's schedule sampled (and rounded by ``quantize``), with its pattern track; the checker's verdict on
    them, and the parameters it checked with."""
    plans = []
    for robot, robot_timed in zip(fleet(len(sched.timed)), sched.timed):
        report(f"{robot.name}: sampling", 0, 1)
        trajectory = sample(robot_timed, 1.0 / profile.robot.sample_rate, profile.print.pressure_advance, jobs)
        plans.append(RobotPlan(robot, robot_timed, quantize(trajectory) if quantize is not None else trajectory))
    makespan = max(r.trajectory.duration for r in plans)
    pattern = setup.pattern
    plans = [dataclasses.replace(r, track=pattern_track(r.trajectory, pattern.homography, pattern.offset,
                                                        profile.projector.frame_rate, makespan, jobs)) for r in plans]
    report("checking invariants", 0, 1)
    params = check_params(profile, bead_width, resolution, declared_overlap(split.overlap_by_layer(), left_out))
    verdict = check_plan([r.trajectory for r in plans], walls, params, [r.track for r in plans], pattern, jobs)
    return plans, verdict, params


def _setup(walls: Sequence[LayerWalls], bead_width: float, profile: Profile, robots: int,
           homes: Sequence[tuple[float, float, float]] | None) -> _Setup:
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
    return _Setup(kin, motion_settings(profile, bead_width, pattern), Limits.from_profile(profile), pattern, outline,
                  poses, fleet, Shapes(kin, f.safety_distance, fleet.dots, fleet.dot_radius, f.lag_margin), bead_width,
                  _chosen(homes[len(given):], len(given)))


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
    image = shapely.polygons(pattern.image_on_floor()).buffer(-0.5 * pattern.dot_size - IMAGE_MARGIN)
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


@dataclass(frozen=True)
class _Try:
    """One way to schedule the robots: travel that sidesteps (``rated``) or only turns, robots in step or not."""

    rated: bool
    in_step: bool
    how: str


TRIES = (_Try(True, True, "in step"), _Try(True, False, "not in step"),
         _Try(False, False, "not in step, without sidesteps"))
"""The ways tried in turn. The scheduler's waits are found greedily, and a small change of timing can lead two
robots into a spot neither can leave: where robots in step find no way, they go unsynchronised, then without
sidesteps."""


def _scheduled(walls: Sequence[LayerWalls], setup: _Setup, robots: int, safety: float, report: Progress, jobs: int,
               known: dict) -> Iterator[tuple[Partition, Schedule, dict[int, float], list[str], str]]:
    """The schedules that work, most robots on an island first: each as the partition, the schedule, the wall edge
    passes leave out, the notes of what failed on the way (one list, added to as it goes) and how the schedule was
    made.

    Robots that cannot be kept apart sharing islands share them less, down to
    one robot an island. At each share level the loops are timed for the
    partition from a corner fixed by their shape, then (where that differs,
    and no robots must cross) from their seams (see
    :func:`~mslice.plan.times.loop_times`): the greedy schedule swings with
    the junctions, so another partition may work where one does not. Each
    partition goes through TRIES (one, for one robot) and yields the first
    that works. Where robots must cross, the one try is
    unlikely to work: on several workers the next share level's first tries
    run beside it, and are used if it fails (the result is the same as one
    level after the other). Raises :class:`MsliceError` listing every
    failure where none works.
    """
    timings = [loop_times(setup.kin, setup.settings, setup.limits, known)]
    if robots > 1 and any(np.linalg.norm(corner_origin(loop) - loop.points[0]) > SAME_POINT
                          for lw in walls for loop in lw.loops):
        timings.append(loop_times(setup.kin, setup.settings, setup.limits, known, from_corner=False))
    starts = [setup.kin.nozzle([h.x], [h.y], [h.theta], [h.phi])[0] for h in setup.poses]
    plain = dataclasses.replace(setup.settings, drive_speed=math.inf, turn_speed=math.inf)
    notes: list[str] = []
    off_image: dict[str, PatternOffImage] = {}
    """The notes of ways dropped because a pattern leaves the image: where there are any, another placement may
    let those ways work."""
    ahead: dict[int, tuple[Partition, _Moves]] = {}
    """A share level's partition and first moves, prepared while the level before it was tried."""

    def idle(split: Partition) -> None:
        check_idle(split, setup.poses, setup.outline, setup.kin, safety, setup.fleet.dots, setup.fleet.dot_radius)

    def prepare(share: int) -> _Moves | None:
        report("partitioning the layers", 0, 1)
        split = partition(walls, robots, timings[0], setup.fleet, starts, share)
        try:
            idle(split)
        except MsliceError:
            return None  # noted when the level is reached
        moves = _moves(walls, setup, robots, split, _tries(robots, split)[0].rated, plain, report, jobs, known)
        ahead[share] = split, moves
        return moves

    for share in range(robots, 0, -1):
        for timed_from, times in zip(("corners", "seams"), timings):
            label = f"with up to {share} robots on an island" + ("" if len(timings) == 1 or share == 1 else
                                                                  f", loops timed from their {timed_from}")
            split, first = ahead.pop(share) if timed_from == "corners" and share in ahead else (None, None)
            if split is None:
                report("partitioning the layers", 0, 1)
                split = partition(walls, robots, times, setup.fleet, starts, share)
            try:
                idle(split)
            except MsliceError as exc:
                notes.append(f"{label}: {exc}")
                break
            beside = functools.partial(prepare, share - 1) if split.crossing and share > 1 and jobs > 1 else None
            yield from _tried(walls, setup, robots, split, label, plain, report, jobs, known, notes, off_image, first,
                              beside)
            # Where robots must cross (the partition's picture), other cuts are no likelier to part them.
            if share == 1 or split.crossing:
                break
    refusal = "; ".join(dict.fromkeys(notes))
    if off_image:
        raise PatternOffImage([pose for exc in off_image.values() for pose in exc.poses], refusal)
    raise MsliceError(refusal)


@dataclass(eq=False)
class _Moves:
    """A partition's moves, planned with travel that sidesteps or not, and the tries that schedule them; their
    ``outcomes`` (each a Schedule or the MsliceError it raised, in order up to the first that works) where they
    were run ahead."""

    tries: list[_Try]
    blocks: list
    left_out: dict[int, float]
    timed: list
    outcomes: list | None = None

    def works(self, setup: _Setup) -> list[Callable[[], Schedule]]:
        return [functools.partial(schedule, self.blocks, self.timed, setup.poses, setup.shapes, setup.bead_width,
                                  in_step=attempt.in_step) for attempt in self.tries]


def _tries(robots: int, split: Partition) -> tuple[_Try, ...]:
    """The TRIES for ``split``: the other tries help where the greedy search went astray, not where robots must
    cross."""
    return TRIES[:1] if robots == 1 or split.crossing else TRIES


def _moves(walls: Sequence[LayerWalls], setup: _Setup, robots: int, split: Partition, rated: bool,
           plain: PrintSettingsForMotion, report: Progress, jobs: int, known: dict) -> _Moves:
    """``split``'s moves planned (travel that sidesteps if ``rated``) and timed, for its tries of that kind."""
    report(f"planning moves for {robots} robot(s)", 0, 1)
    blocks, left_out = plan_moves(walls, split.work, setup.kin, setup.settings if rated else plain, setup.poses, jobs)
    report("timing moves", 0, 1)
    timed = time_all([b.moves for robot_blocks in blocks for b in robot_blocks], setup.limits, jobs, known)
    counts = np.cumsum([0] + [len(robot_blocks) for robot_blocks in blocks])
    return _Moves([attempt for attempt in _tries(robots, split) if attempt.rated == rated], blocks, left_out,
                  [timed[a:b] for a, b in zip(counts[:-1], counts[1:])])


def _tried(walls: Sequence[LayerWalls], setup: _Setup, robots: int, split: Partition, label: str,
           plain: PrintSettingsForMotion, report: Progress, jobs: int, known: dict, notes: list[str],
           off_image: dict, first: _Moves | None = None, beside: Callable[[], _Moves | None] | None = None,
           ) -> Iterator[tuple[Partition, Schedule, dict[int, float], list[str], str]]:
    """The first of the tries that schedules ``split`` (none where none does, each failure noted, in ``off_image``
    too where a pattern leaves the image). ``first``: its
    first moves, prepared (and maybe tried) ahead; ``beside``: prepares the next level's first moves, whose tries
    then run beside these."""
    for rated in dict.fromkeys(attempt.rated for attempt in _tries(robots, split)):
        moves = first if first is not None and first.tries[0].rated == rated else \
            _moves(walls, setup, robots, split, rated, plain, report, jobs, known)
        try:
            patterns_on_image(moves.blocks, setup.pattern)
        except PatternOffImage as exc:
            if robots == 1:
                raise
            if f"{label}: {exc}" not in notes:  # the travel without sidesteps may meet it again
                notes.append(f"{label}: {exc}")
                off_image[notes[-1]] = exc
            continue
        found = None
        if moves.outcomes is not None:
            found = _first_works(moves, [functools.partial(_outcome, o) for o in moves.outcomes], split, label, notes)
        else:
            following = beside() if beside is not None else None
            extra = following.works(setup) if following is not None else []
            report("scheduling", 0, 1)
            # The tries of one plan of moves run side by side; the first in TRIES' order that works is taken.
            with side_by_side(moves.works(setup) + extra, jobs) as results:
                found = _first_works(moves, results[:len(moves.tries)], split, label, notes)
                if found is None and following is not None:
                    following.outcomes = _outcomes(results[len(moves.tries):])
        if found is not None:
            yield found
            return
    if split.crossing and robots > 1:
        notes.append(f"{label}: on {split.crossing} island(s) three or more robots would cross each other's way at "
                     "the best junctions found; the other tries skipped")


def _first_works(moves: _Moves, results: Sequence[Callable[[], Schedule]], split: Partition, label: str,
                 notes: list[str]) -> tuple | None:
    """The first of ``moves``' tries whose result is a schedule, as :func:`_tried` yields it; each failure before
    it noted."""
    for attempt, result in zip(moves.tries, results):
        how = f"{label}, {attempt.how}"
        try:
            return split, result(), moves.left_out, notes, how
        except MsliceError as exc:
            notes.append(f"{how}: {exc}")
    return None


def _outcomes(results: Sequence[Callable[[], Schedule]]) -> list:
    """Each result in turn, a schedule or the MsliceError raised, up to the first schedule."""
    outcomes: list = []
    for result in results:
        try:
            outcomes.append(result())
            break
        except MsliceError as exc:
            outcomes.append(exc)
    return outcomes


def _outcome(outcome):
    """A result run ahead, as it came: the schedule, or its failure raised again."""
    if isinstance(outcome, MsliceError):
        raise outcome
    return outcome
