"""Compile sliced walls into a checked plan: moves, timing, sampled schedule, invariant check.

This wires :mod:`mslice.motion` (geometry of every move), :mod:`mslice.timing`
(jerk-limited speed planning on the shared clock) and :mod:`mslice.checker`
(the invariants) for each robot. A plan that fails the checker is still
returned, with the report, so that the caller can say what failed; the CLI
refuses to write it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

import shapely

from ..check.checker import CheckParams, CheckReport, PatternParams, check_plan, closest_approach, total_filament
from ..errors import MsliceError
from ..robot.kinematics import DiffDriveArm, kinematics_for
from ..motion.loops import Pose, PrintSettingsForMotion, loop_moves, plan_moves, sweep_left_out
from ..motion.moves import Drive
from ..fleet.partition import FleetShape, Partition, TimeProfile, partition
from ..projector.pattern import Track, dot_layout, frame_to_floor, pattern_track
from ..projector.homography import homography_for
from ..profile import Profile
from ..fleet.schedule import AddedWait, Shapes, schedule
from ..motion.timing import MOTIONS, Limits, TimedMoves, Trajectory, sample, time_moves
from ..slicing.walls import LayerWalls, Loop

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
    partition: Partition | None = None
    waits: tuple[AddedWait, ...] = ()
    single_robot_time: float = 0.0
    notes: tuple[str, ...] = ()
    """What the planner had to give up on the way, in words (e.g. fewer robots sharing an island)."""
    left_out: dict = field(default_factory=dict)
    """Wall (mm) left out at the joints of edge passes, per layer index: declared missing material."""

    @property
    def makespan(self) -> float:
        return max((r.trajectory.duration for r in self.robots), default=0.0)


def check_params(profile: Profile, bead_width: float, resolution: dict | None = None,
                 overlap: dict | None = None) -> CheckParams:
    """The checker's view of a profile; ``resolution``: rounding step of each schedule column as written;
    ``overlap``: wall length printed twice at junctions, per layer index."""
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
        overlap=dict(overlap or {}),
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
    """Partition, plan, schedule, time, sample and check the print of ``walls`` by ``robots`` robots.

    ``quantize`` (if given) rounds each sampled trajectory to the precision it
    will be written with, so that the checker verifies exactly what is written.
    """
    if robots < 1:
        raise MsliceError(f"--robots must be at least 1, got {robots}")
    if not any(lw.loops for lw in walls):
        raise MsliceError("the job has no wall loops to print")
    passes = profile.print.edge_passes
    if passes > 1:
        if passes % 2 == 0:
            raise MsliceError(f"[print] edge_passes = {passes}: must be odd, so that an edge's last pass ends where the "
                              "next edge starts")
        conflict = ("--robots 1" if robots > 1 else None) or (
            "print.overprint_length = 0" if profile.print.overprint_length > 0 else None) or (
            'robot.corner_mode = "compensate"' if profile.robot.corner_mode == "fixed-arm" else None)
        if conflict:
            raise MsliceError(f"[print] edge_passes = {passes}: edge passes are planned for one robot, without overprint "
                              f"passes or fixed-arm sweeps; use {conflict}, or edge_passes = 1")
    homes = list(homes if homes is not None else profile.fleet.homes)
    if len(homes) < robots:
        raise MsliceError(f"[fleet] homes lists {len(homes)} poses for {robots} robots: give one pose per robot "
                          "(--homes 'X,Y,DEG;...')")
    kin = kinematics_for(profile.robot)
    p = profile.print
    pattern = pattern_params(profile)
    image = shapely.polygons(_image_on_floor(pattern)).buffer(-0.5 * pattern.dot_size - IMAGE_MARGIN)
    dots = np.asarray(pattern.layout) + np.asarray(pattern.offset)[None, :]
    settings = PrintSettingsForMotion(bead_width=bead_width, filament_area=math.pi * p.filament_diameter**2 / 4,
                                      z_hop=p.z_hop, retract_length=p.retract_length,
                                      arc_tolerance=0.5 * p.path_tolerance, overprint_length=p.overprint_length,
                                      overprint_angle=p.overprint_angle, overprint_flow=p.overprint_flow,
                                      overprint_passes=p.overprint_passes, overprint_skip=tuple(p.overprint_skip),
                                      fixed_arm=profile.robot.corner_mode == "fixed-arm", edge_passes=passes,
                                      image=image, pattern_dots=tuple(map(tuple, dots)),
                                      drive_speed=min(profile.robot.max_speed, p.travel_speed),
                                      turn_speed=profile.robot.max_angular_speed)
    limits = Limits.from_profile(profile)
    report = progress or (lambda stage, done, total: None)
    outline = part_outline(walls)
    poses = [home_pose(x, y, theta, outline, kin, p.z_hop) for x, y, theta in homes[:robots]]
    check_fleet(poses, outline, kin, profile, pattern, bead_width)
    report("partitioning the layers", 0, 1)
    times = loop_times(kin, settings, limits)
    fleet = FleetShape(kinematics=kin, safety=profile.fleet.safety_distance,
                       overlap=profile.fleet.junction_overlap * bead_width, stagger=profile.fleet.junction_stagger,
                       corner_distance=profile.fleet.junction_corner_distance, travel_speed=p.travel_speed,
                       dots=dots,
                       dot_radius=0.5 * pattern.dot_size)
    starts = [kin.nozzle([h.x], [h.y], [h.theta], [h.phi])[0] for h in poses]
    shapes = Shapes(kin, profile.fleet.safety_distance, fleet.dots, fleet.dot_radius)
    notes: list[str] = []
    # The scheduler's waits are found greedily, and a small change of timing can lead two robots into a spot
    # neither can leave: where robots in step find no way, they go unsynchronised, then without sidesteps.
    plain = dataclasses.replace(settings, drive_speed=math.inf, turn_speed=math.inf)
    attempts = [(settings, True, "in step"), (settings, False, "not in step"),
                (plain, False, "not in step, without sidesteps")][:3 if robots > 1 else 1]
    # Robots that cannot be kept apart sharing islands share them less, down to one robot an island.
    for share in range(robots, 0, -1):
        split = partition(walls, robots, times, fleet, starts, share)
        try:
            _check_idle(split, poses, outline, kin, profile.fleet.safety_distance)
        except MsliceError as exc:
            notes.append(f"with up to {share} robots on an island: {exc}")
            continue
        planned: dict[int, tuple] = {}
        sched = None
        for variant, in_step, how in attempts:
            if id(variant) not in planned:
                report(f"planning moves for {robots} robot(s)", 0, 1)
                blocks, left_out = plan_moves(walls, split.work, kin, variant, poses)
                report("timing moves", 0, 1)
                planned[id(variant)] = (blocks, left_out, [[time_moves(b.moves, limits) for b in robot_blocks]
                                                          for robot_blocks in blocks])
            blocks, left_out, timed = planned[id(variant)]
            report("scheduling", 0, 1)
            try:
                sched = schedule(blocks, timed, poses, shapes, bead_width, in_step=in_step)
                break
            except MsliceError as exc:
                notes.append(f"with up to {share} robots on an island, {how}: {exc}")
                if split.crossing:
                    # The other tries help where the greedy search went astray, not where robots must cross.
                    notes.append(f"with up to {share} robots on an island: on {split.crossing} island(s) three or more "
                                 "robots would cross each other's way at the best junctions found; the other tries skipped")
                    break
        if sched is not None:
            break
    else:
        raise MsliceError("; ".join(notes))
    plans = []
    for robot, robot_timed in enumerate(sched.timed, start=1):
        report(f"robot {robot}: sampling", 0, 1)
        trajectory = sample(robot_timed, 1.0 / profile.robot.sample_rate, p.pressure_advance)
        if quantize is not None:
            trajectory = quantize(trajectory)
        plans.append(RobotPlan(robot, robot_timed, trajectory))
    makespan = max(r.trajectory.duration for r in plans)
    plans = [RobotPlan(r.robot, r.timed, r.trajectory,
                       pattern_track(r.trajectory, pattern.homography, pattern.offset, profile.projector.frame_rate, makespan))
             for r in plans]
    report("checking invariants", 0, 1)
    params = check_params(profile, bead_width, resolution, _declared(split.overlap_by_layer(), left_out))
    verdict = check_plan([r.trajectory for r in plans], walls, params, [r.track for r in plans], pattern)
    single = _single_robot_time(walls, kin, settings, limits, poses[0]) if robots > 1 else makespan
    return Plan(tuple(plans), verdict, params, pattern, split, sched.waits, single, tuple(notes), left_out)


IMAGE_MARGIN = 1.0
"""Distance (mm) travel keeps pattern dots inside the image's edge, beyond their radius."""


def loop_times(kin: DiffDriveArm, settings: PrintSettingsForMotion, limits: Limits) -> TimeProfile:
    """Time profiles of loops for the partition: planned and timed as one robot prints them whole.

    Layers of a prism repeat the same loops, so profiles are kept by loop shape.
    """
    cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    def times(loop: Loop) -> tuple[np.ndarray, np.ndarray]:
        key = (loop.layer == 0, loop.hole, loop.points.tobytes())
        if key not in cache:
            moves = loop_moves(loop, 1.0, 1.0, kin, settings, 0.0, (-0.5 if loop.hole else 0.5) * math.pi)
            cache[key] = _along(loop, time_moves(moves, limits))
        return cache[key]

    return times


def _along(loop: Loop, timed: TimedMoves) -> tuple[np.ndarray, np.ndarray]:
    """Distance along the loop and time reached at every move boundary, from its first printing move on.

    Distance grows by the length of each printing move (overprint passes go
    back and forth, corner moves stand still, a fixed-arm sweep passes the
    wall it rounds off); the heading set-up before the first printing move
    belongs to the travel there, not to the loop.
    """
    moves = timed.moves
    first = next(k for k, m in enumerate(moves) if m.extruding)
    advance = [m.length if m.kind == "print" else sweep_left_out(m) if m.kind == "sweep" else 0.0 for m in moves[first:]]
    s = np.concatenate([[0.0], np.cumsum(advance)])
    ends = np.array([timed.starts[k] + timed.profiles[k].duration for k in range(first, len(moves))])
    t = np.concatenate([[0.0], ends - timed.starts[first]])
    return s * (loop.length / s[-1]), t


def _single_robot_time(walls, kin, settings, limits, home: Pose) -> float:
    """How long one robot alone would take: the reference for the speedup."""
    alone = partition(walls, 1, lambda loop: (np.zeros(1), np.zeros(1)), None, [home.base])
    blocks = plan_moves(walls, alone.work, kin, settings, [home])[0][0]
    return float(sum(time_moves(b.moves, limits).duration for b in blocks))


def part_outline(walls: Sequence[LayerWalls]):
    """The floor the part covers on any layer (its outer loops filled)."""
    return shapely.union_all([shapely.polygons(np.vstack([l.points, l.points[:1]])) for lw in walls for l in lw.loops
                              if not l.hole])


def home_pose(x: float, y: float, theta: float, outline, kin: DiffDriveArm, z: float) -> Pose:
    """A robot's home with its arm across the heading on the side away from the part (``outline``), so that a
    robot standing at home reaches no nearer the work than its base does."""
    sides = [phi for phi in (0.5 * math.pi, -0.5 * math.pi) if kin.phi_min <= phi <= kin.phi_max] or [0.5 * math.pi]
    nozzles = [kin.nozzle([x], [y], [theta], [phi])[0] for phi in sides]
    far = max(range(len(sides)), key=lambda k: float(shapely.distance(shapely.points(nozzles[k]), outline)))
    return Pose(x, y, theta, sides[far], z)


def check_fleet(homes: Sequence[Pose], outline, kin: DiffDriveArm, profile: Profile,
                pattern: PatternParams, bead_width: float) -> None:
    """Refuse homes inside or against the part (``outline``), overlapping each other, or whose patterns leave
    the image, and a part the robots cannot work around within the projected floor."""
    floor = shapely.polygons(_image_on_floor(pattern))
    work = shapely.buffer(outline, kin.base_radius + 0.5 * kin.reach)
    if not shapely.covers(floor, work):
        x, y = shapely.get_coordinates(shapely.difference(work, floor))[0]
        raise MsliceError(f"the fleet cannot fit around the part: bases working its walls reach to ({x:.1f}, {y:.1f}) mm, "
                          "outside the projected floor; move the part (--at) or the projector")
    need = kin.keep_out + 0.5 * bead_width
    for k, home in enumerate(homes, start=1):
        where = f"[fleet] homes: robot {k}'s home ({home.x:.1f}, {home.y:.1f}) mm"
        point = shapely.points(home.x, home.y)
        if shapely.contains(outline, point):
            raise MsliceError(f"{where} lies inside the part")
        gap = float(shapely.distance(point, outline))
        if gap < need:
            raise MsliceError(f"{where} is {gap:.1f} mm from the part's walls; its base needs {need:.1f} mm "
                              "(base radius + clearance + half a bead)")
        dots = np.asarray(pattern.layout) + np.asarray(pattern.offset)[None, :]
        pixels = pattern.homography.to_pixels(frame_to_floor(home.x, home.y, home.theta, dots)[0])
        width, height = pattern.resolution
        if ((pixels < 0) | (pixels > [width, height])).any():
            raise MsliceError(f"{where} puts its pattern outside the projected image")
    for a in range(len(homes)):
        for b in range(a + 1, len(homes)):
            one, other = homes[a], homes[b]
            gap = float(kin.gap(*(tuple(np.array([v]) for v in (h.x, h.y, h.theta, h.phi)) for h in (one, other)))[0])
            if gap < profile.fleet.safety_distance:
                raise MsliceError(f"[fleet] homes: robots {a + 1} and {b + 1} at ({one.x:.1f}, {one.y:.1f}) and "
                                  f"({other.x:.1f}, {other.y:.1f}) mm are {gap:.1f} mm apart, less than the safety "
                                  f"distance {profile.fleet.safety_distance:g} mm")


def _check_idle(split: Partition, homes: Sequence[Pose], outline, kin: DiffDriveArm, safety: float) -> None:
    """Refuse a robot with nothing to do whose home lies where the working robots' bases and arms reach."""
    idle = [r for r in range(split.robots) if not any(layer[r] for layer in split.work)]
    if not idle:
        return
    band = shapely.buffer(outline, kin.reach + kin.base_radius)
    for r in idle:
        home = homes[r]
        joint, nozzle = kin.arm_segments([home.x], [home.y], [home.theta], [home.phi])
        body = shapely.union(shapely.buffer(shapely.points(home.x, home.y), kin.base_radius),
                             shapely.buffer(shapely.linestrings([joint[0], nozzle[0]]), 0.5 * kin.arm_width))
        gap = float(shapely.distance(body, band))
        if gap < safety:
            raise MsliceError(
                f"[fleet] homes: robot {r + 1} has nothing to do, and at its home ({home.x:.1f}, {home.y:.1f}) mm it stands "
                f"{gap:.1f} mm from where the working robots reach (less than the safety distance {safety:g} mm): "
                "move its home further out (--homes) or use fewer robots"
            )


def _image_on_floor(pattern: PatternParams) -> np.ndarray:
    width, height = pattern.resolution
    return pattern.homography.to_floor(np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]]))


def fleet_summary(plan: Plan) -> dict:
    """The several-robot numbers for job.json: speedup, bound, closest approach, waits, junctions."""
    robots = len(plan.robots)
    single = plan.single_robot_time
    bound = max(single / robots, plan.partition.longest_piece if plan.partition else 0.0)
    waited = [sum(w.duration for w in plan.waits if w.robot == r.robot) for r in plan.robots]
    junctions = plan.partition.junctions if plan.partition else ()
    return {
        "single_robot_time": round(single, 3),
        "speedup": round(single / plan.makespan, 4) if plan.makespan > 0 else 0.0,
        "lower_bound": round(bound, 3),
        "over_lower_bound": round(plan.makespan / bound - 1.0, 4) if bound > 0 else 0.0,
        "closest_approach": closest_approach([r.trajectory for r in plan.robots], plan.params.kinematics),
        "waits": {"count": len(plan.waits), "total": round(sum(waited), 3),
                  "by_robot": {str(r.robot): round(w, 3) for r, w in zip(plan.robots, waited)},
                  "list": [{"robot": w.robot, "t": round(w.t, 3), "duration": round(w.duration, 3),
                            "at": [round(w.x, 3), round(w.y, 3)], "reason": w.reason} for w in plan.waits]},
        "notes": list(plan.notes),
        "junctions": [{"layer": j.layer, "at": [round(j.x, 3), round(j.y, 3)], "overlap": round(j.overlap, 4),
                       "robots": list(j.robots)} for j in junctions],
        "edge_pass_gaps": [{"layer": index, "left_out": round(length, 4)} for index, length in sorted(plan.left_out.items())],
    }


def declared_overlap(plan: dict) -> dict[int, float]:
    """Wall length printed twice (negative: left out) per layer, from the junctions and edge-pass gaps that the
    ``plan`` section of job.json declares."""
    overlap: dict[int, float] = {}
    for j in plan.get("junctions", []):
        overlap[int(j["layer"])] = overlap.get(int(j["layer"]), 0.0) + float(j["overlap"])
    return _declared(overlap, {int(g["layer"]): float(g["left_out"]) for g in plan.get("edge_pass_gaps", [])})


def _declared(overlap: dict[int, float], left_out: dict[int, float]) -> dict[int, float]:
    totals = dict(overlap)
    for index, length in left_out.items():
        totals[index] = totals.get(index, 0.0) - length
    return totals


def robot_summary(plan: RobotPlan, profile: Profile) -> dict:
    """Per-robot numbers for job.json."""
    traj = plan.trajectory
    filament = total_filament([traj])
    overprint = total_filament([traj], motion="overprint")
    swept = total_filament([traj], motion="sweep")
    area = math.pi * profile.print.filament_diameter**2 / 4
    counts = plan.counts()
    sweeps = [m for m in plan.timed.moves if m.kind == "sweep"]
    left_out = sum(sweep_left_out(m) * m.feed_per_mm for m in sweeps)
    deviation = max((m.reach / math.cos(0.5 * abs(m.turn)) - m.reach for m in sweeps), default=0.0)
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
        "sweeps": counts["sweep"],
        "sweep_volume": round(swept * area, 3),
        "left_out_volume": round(left_out * area, 3),
        "sweep_deviation": round(deviation, 3),
        "layers": int(len(np.unique(traj.layer[traj.layer >= 0]))),
        "time_by_motion": _time_by_motion(plan),
    }


def _time_by_motion(plan: RobotPlan) -> dict[str, float]:
    totals = {kind: 0.0 for kind in MOTIONS}
    for move, profile in zip(plan.timed.moves, plan.timed.profiles):
        totals[move.kind] += profile.duration
    return {k: round(v, 3) for k, v in totals.items()}
