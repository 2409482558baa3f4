"""Several robots on one print: partition, junctions, scheduling, layer order, separation."""

from __future__ import annotations

import dataclasses
import json
import math
import sys

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import MultiPolygon, box

from mslice.check import pair_gaps
from mslice.errors import MsliceError
from mslice.geometry import closed
from mslice.robot import RobotId, kinematics_for
from mslice.fleet import Block
from mslice.motion import Pose
from mslice.motion import ArmTurn, Drive, MoveKind
from mslice.fleet import FleetShape, partition
from mslice.plan import compile_plan
from mslice.profile import load_profile
from mslice.fleet import Shapes, schedule, step_order
from mslice.slicing import Layer
from mslice.motion import Limits, sample, time_moves
from mslice.slicing import plan_walls

from conftest import BACK_CAMERA, EXAMPLES, extrude, invoke, star_parts, write_mesh

PROTOTYPE = load_profile("prototype")
FAST = dataclasses.replace(PROTOTYPE, robot=dataclasses.replace(PROTOTYPE.robot, sample_rate=10.0))
W = PROTOTYPE.print.bead_width
KIN = kinematics_for(PROTOTYPE.robot)
SAFETY = PROTOTYPE.fleet.safety_distance


def walls_of(shape, layers, walls=1):
    stack = [Layer(index=i, z=0.4 * (i + 1), height=0.4, outline=MultiPolygon([shape])) for i in range(layers)]
    planned, _ = plan_walls(stack, bead_width=W, walls=walls, seam="rear")
    return planned


@pytest.fixture(scope="module")
def shared_box():
    """A 700 mm x 400 mm box, eight layers, printed by two robots sharing its one loop."""
    walls = walls_of(box(-350, -200, 350, 200), layers=8)
    return walls, compile_plan(walls, W, FAST, robots=2)


def test_the_least_work_of_a_box_is_its_corners_turned_and_no_plan_beats_it(shared_box):
    """The 700 x 400 box's loop: 2.2 m of wall at 20 mm/s (110 s; the first layer's at 10 mm/s, 220 s) against four
    right-angle corners at 0.05 rad/s (2 pi / 0.05 = 125.7 s): the turns are the longer on every layer but the
    first. The plan's lower bound is that over two robots, and the two-robot plan (and the one robot's) take
    longer."""
    from mslice.motion import Limits
    from mslice.plan import least_work

    walls, plan = shared_box
    limits = Limits.from_profile(FAST, kinematics_for(FAST.robot))
    loop = walls[1].loops[0]
    assert loop.length / limits.print_speed == pytest.approx(2 * (699.5 + 399.5) / 20.0, rel=1e-3)
    first = walls[0].loops[0].length / limits.first_layer_speed
    assert first == pytest.approx(2 * (699.5 + 399.5) / 10.0, rel=1e-3)
    turns = 2 * math.pi / FAST.robot.max_angular_speed
    assert least_work(walls, limits) == pytest.approx(first + 7 * turns, rel=1e-9)
    assert plan.lower_bound == pytest.approx((first + 7 * turns) / 2, rel=1e-9)
    assert plan.makespan > plan.lower_bound and plan.single_robot_time > 2 * plan.lower_bound
    # Slower turns, faster beads: the bound follows the turns alone; faster turns: the wall's length.
    slow = dataclasses.replace(limits, max_angular_speed=0.01)
    assert least_work(walls, slow) == pytest.approx(8 * 2 * math.pi / 0.01, rel=1e-9)
    quick = dataclasses.replace(limits, max_angular_speed=10.0)
    lengths = [lw.loops[0].length / (limits.first_layer_speed if lw.layer.index == 0 else limits.print_speed)
               for lw in walls]
    assert least_work(walls, quick) == pytest.approx(sum(lengths), rel=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(60.0, 300.0), min_size=3, max_size=12), st.floats(0.01, 1.0))
def test_the_least_work_never_exceeds_a_loop_printed_edge_by_edge(radii, turn_rate):
    """Random star-shaped polygons, concave corners and all: the bound is at most the time of the plainest motion
    there is (each edge driven at the print speed, the base turning at each corner by the short way round) and at
    least either part alone."""
    from mslice.motion import Limits
    from mslice.plan import least_work
    from mslice.geometry import vertex_turns

    angles = np.arange(len(radii)) * (2 * math.pi / len(radii))
    corners = np.column_stack([np.cos(angles), np.sin(angles)]) * np.asarray(radii)[:, None]
    walls = walls_of(shapely.Polygon(corners), layers=2)
    assume(all(lw.loops for lw in walls))
    limits = dataclasses.replace(Limits.from_profile(FAST, kinematics_for(FAST.robot)), max_angular_speed=turn_rate)
    bound = least_work(walls, limits)
    plain = length = turning = 0.0
    for lw in walls:
        cap = limits.first_layer_speed if lw.layer.index == 0 else limits.print_speed
        for loop in lw.loops:
            turns = np.abs(vertex_turns(loop.points))
            length += loop.length / cap
            turning += np.minimum(turns, math.pi - turns).sum() / turn_rate
            plain += loop.length / cap + np.minimum(turns, math.pi - turns).sum() / turn_rate
    assert max(length, turning) * (1 - 1e-12) <= bound <= plain * (1 + 1e-12)


def test_robots_beyond_the_homes_given_get_homes_of_their_own():
    """Two homes given for six robots round a 200 mm box: four more, each the farthest place from the homes before
    it where the robot may turn round whole with its pattern on the image and clear of where the others work,
    facing the part; a ninth robot finds no room, and says so."""
    from mslice.geometry import frame_to_floor
    from mslice.plan.homes import check_fleet, fill_homes, home_pose, part_outline
    from mslice.projector.pattern import pattern_params

    pattern = pattern_params(PROTOTYPE)
    outline = part_outline(walls_of(box(-100, -100, 100, 100), layers=1))
    homes = fill_homes(PROTOTYPE.fleet.homes[:2], 6, outline, KIN, pattern, SAFETY)
    assert homes[:2] == [tuple(h) for h in PROTOTYPE.fleet.homes[:2]]
    assert np.array(homes[2:])[:, :2] == pytest.approx(np.array([(880, -560), (-870, 540), (730, -60), (-820, 40)]),
                                                       abs=1e-6)
    for x, y, theta in homes[2:]:
        assert theta == pytest.approx(math.atan2(-y, -x), abs=1e-9)  # facing the box's centre
        for turn in np.linspace(0, 2 * math.pi, 64):
            assert pattern.beyond_image(frame_to_floor(x, y, theta + turn, pattern.dots)[0])[0].max() < 0
    centres = np.array([h[:2] for h in homes])
    apart = np.linalg.norm(centres[:, None] - centres[None], axis=2) + np.eye(6) * 1e9
    assert apart.min() >= 2 * KIN.body_radius + SAFETY
    poses = [home_pose(x, y, t, outline, KIN, 1.0, PROTOTYPE.camera.mount[:2], pattern.dots) for x, y, t in homes]
    check_fleet(poses, outline, KIN, PROTOTYPE, pattern, W)
    # With no home given, the first is the place farthest from the part (a corner, 1,043 mm from the box's centre),
    # the next the farthest from it.
    alone = fill_homes([], 2, outline, KIN, pattern, SAFETY)
    assert np.array(alone)[:, :2] == pytest.approx(np.array([(880, -560), (-870, 540)]), abs=1e-6)
    with pytest.raises(MsliceError, match=r"homes lists 2 poses for 9 robots, .* no room for robot 7's home .* "
                                          r"\(4 found\)"):
        fill_homes(PROTOTYPE.fleet.homes[:2], 9, outline, KIN, pattern, SAFETY)


def test_two_robots_share_a_loop_over_many_layers_without_coming_too_close(shared_box):
    walls, plan = shared_box
    assert plan.report.ok, plan.report.violations[:3]
    assert plan.report.counts.get(6, 0) == 0
    t, gap = pair_gaps(plan.robots[0].trajectory, plan.robots[1].trajectory, KIN)
    assert gap.min() >= SAFETY - 1e-6
    for k in range(len(walls)):
        assert all(plan.partition.work[k][r] for r in range(2)), f"layer {k} is not shared"
    # Both robots print about half of every layer.
    lengths = [r.print_length for r in plan.robots]
    total = sum(lw.length for lw in walls)
    assert abs(sum(lengths) - total - 8 * 2 * 2 * W) < 1.0
    assert 0.3 < lengths[0] / sum(lengths) < 0.7
    assert plan.makespan < 0.7 * plan.single_robot_time


def test_junctions_overlap_by_two_beads_on_straight_stretches_and_move_between_layers(shared_box):
    walls, plan = shared_box
    for k, lw in enumerate(walls):
        loop = lw.loops[0]
        arcs = [p for r in range(2) for p in plan.partition.work[k][r]]
        assert all(not p.closed for p in arcs)
        # Every junction is printed twice over the configured overlap: two bead widths.
        assert sum(p.length for p in arcs) == pytest.approx(loop.length + 2 * 2 * W, abs=1e-6)
        ring = shapely.linearrings(np.vstack([loop.points, loop.points[:1]]))
        step = np.roll(loop.points, -1, axis=0) - loop.points
        heading = np.arctan2(step[:, 1], step[:, 0])
        corners = loop.points[np.abs(np.angle(np.exp(1j * (heading - np.roll(heading, 1))))) > math.radians(12.0)]
        for j in (j for j in plan.partition.junctions if j.layer == lw.layer.index):
            assert float(shapely.distance(ring, shapely.points(j.x, j.y))) < 1e-6
            assert np.linalg.norm(corners - [j.x, j.y], axis=1).min() >= PROTOTYPE.fleet.junction_corner_distance - 1e-6
    positions = [np.array([(j.x, j.y) for j in plan.partition.junctions if j.layer == k]) for k in range(len(walls))]
    moves = [np.linalg.norm(b[:, None] - a[None, :], axis=2).min(axis=1).max() for a, b in zip(positions, positions[1:])]
    # Staggered: successive layers' junctions are apart, by about the stagger.
    assert moves == pytest.approx([PROTOTYPE.fleet.junction_stagger] * len(moves), abs=0.5)


def test_layer_order_holds_at_every_junction(shared_box):
    walls, plan = shared_box
    trajectories = [r.trajectory for r in plan.robots]

    def printing_near(x, y, layer):
        times = []
        for traj in trajectories:
            rows = traj.extruding.astype(bool) & (traj.layer == layer)
            near = np.hypot(traj.nozzle_x[rows] - x, traj.nozzle_y[rows] - y) < 5.0
            times.append(traj.t[rows][near])
        return np.concatenate(times)

    checked = 0
    for j in plan.partition.junctions:
        if j.layer == 0:
            continue
        above = printing_near(j.x, j.y, j.layer)
        below = printing_near(j.x, j.y, j.layer - 1)
        if len(above) and len(below):
            assert above.min() > below.max()
            checked += 1
    assert checked >= len(walls) - 1


def test_robots_chase_each_other_round_and_end_a_layer_where_they_start_the_next(shared_box):
    """Every pass runs the same way round (no robot turns back between passes), each robot running on from its
    arc of one loop into the next robot's arc of the next."""
    walls, plan = shared_box
    for r in range(2):
        passes = [p for k in range(len(walls)) for p in plan.partition.work[k][r]]
        assert len({p.side for p in passes}) == 1
        for one, two in zip(passes, passes[1:]):
            assert np.linalg.norm(one.end - two.start) < 3 * PROTOTYPE.fleet.junction_stagger
    # Each robot takes the other's arc of the loop before on the next.
    for k in range(len(walls) - 1):
        assert np.linalg.norm(plan.partition.work[k + 1][0][0].start - plan.partition.work[k][1][0].start) < \
            3 * PROTOTYPE.fleet.junction_stagger


def _crossing():
    """Robot 1 drives west to east through the origin; robot 2 south to north through it, at the same time: their
    blocks, timed moves and homes."""
    limits = Limits.from_profile(PROTOTYPE, kinematics_for(PROTOTYPE.robot))
    east = Drive(0, np.array([-900.0, 0.0]), 0.0, 1800.0, 0.5 * math.pi, KIN.reach, 5.0)
    north = Drive(0, np.array([0.0, -900.0]), 0.5 * math.pi, 1800.0, 0.5 * math.pi, KIN.reach, 5.0)
    homes = [Pose(-900.0, 0.0, 0.0, 0.5 * math.pi, 5.0), Pose(0.0, -900.0, 0.5 * math.pi, 0.5 * math.pi, 5.0)]
    blocks = [[Block(0, (east,), opens_layer=True)], [Block(0, (north,), opens_layer=True)]]
    timed = [[time_moves(b.moves, limits) for b in robot] for robot in blocks]
    return blocks, timed, homes


def test_a_planted_crossing_conflict_is_found_and_resolved():
    blocks, timed, homes = _crossing()
    unscheduled = [sample(t[0], 0.1) for t in timed]
    _, gap = pair_gaps(*unscheduled, KIN)
    assert gap.min() < 0.0  # as planted, they collide
    result = schedule(blocks, timed, homes, Shapes(KIN, SAFETY), 1.0)
    assert len(result.waits) == 1
    wait = result.waits[0]
    assert wait.duration > 0 and "safety distance" in wait.reason
    trajectories = [sample(t, 0.05) for t in result.timed]
    _, gap = pair_gaps(*trajectories, KIN)
    assert gap.min() >= SAFETY - 1e-6
    # The robot that waited starts late by the wait and no more than a scan step beyond what is needed.
    durations = sorted(t.duration for t in result.timed)
    assert durations[1] == pytest.approx(durations[0] + wait.duration, abs=1e-6)


def _least_gap_within(trajectories, lag: float) -> float:
    """The least gap between the two robots' shapes over every pair of their samples at most ``lag`` apart."""
    from mslice.check.separation import held_poses

    one, other = trajectories
    rows = np.arange(max(len(one.t), len(other.t)))
    reach = round(lag / float(one.t[1] - one.t[0]))
    return min(float(KIN.gap(held_poses(one, rows), held_poses(other, rows + k)).min()) for k in range(-reach, reach + 1))


def test_a_crossing_planned_for_robots_running_late_keeps_apart_when_either_is():
    """Two robots whose ways cross, planned with a 5 s lag margin: the safety distance holds between any two of
    their poses up to 5 s apart, where the plan with no margin (the later robot passing just behind) breaks it."""
    blocks, timed, homes = _crossing()
    waits = {}
    for lag in (0.0, 5.0):
        result = schedule(blocks, timed, homes, Shapes(KIN, SAFETY, lag=lag), 1.0)
        trajectories = [sample(t, 0.05) for t in result.timed]
        waits[lag] = sum(w.duration for w in result.waits)
        assert _least_gap_within(trajectories, 0.0) >= SAFETY - 1e-6
        if lag == 0.0:
            assert _least_gap_within(trajectories, 5.0) < SAFETY - 10.0
        else:
            assert _least_gap_within(trajectories, 5.0) >= SAFETY - 1e-6
    # Waiting 5 s longer at 25 mm/s clears the 125 mm the later robot may lag.
    assert waits[5.0] == pytest.approx(waits[0.0] + 5.0, abs=1.0)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.integers(1, 8))
def test_the_lagged_look_at_two_robots_is_the_worst_of_every_offset(seed, lag_steps):
    """The scheduler's lagged look (measured only where the centres leave doubt) flags exactly the scan intervals
    that the plain look at some offset within the lag flags."""
    from mslice.fleet.separation import SCAN_STEP, lagged_shortfalls, shortfalls

    rng = np.random.default_rng(seed)
    n = 40

    def walk(count: int, x: float, y: float) -> tuple[np.ndarray, ...]:
        """A random walk of poses: steps of 15 mm and 0.15 rad (base and arm) about (x, y)."""
        steps = rng.normal(0.0, 1.0, (4, count)).cumsum(axis=1)
        return x + 15.0 * steps[0], y + 15.0 * steps[1], 0.15 * steps[2], 1.5 + 0.15 * steps[3]

    mine = walk(n, 0.0, 0.0)
    theirs = walk(n + 2 * lag_steps, rng.uniform(-700, 700), rng.uniform(-700, 700))
    shapes = Shapes(KIN, SAFETY, lag=lag_steps * SCAN_STEP)
    lagged = lagged_shortfalls(mine, theirs, shapes) > 1e-9
    plain = np.any([shortfalls(mine, tuple(v[k:k + n] for v in theirs), Shapes(KIN, SAFETY)) > 1e-9
                    for k in range(2 * lag_steps + 1)], axis=0)
    assert lagged.any() == plain.any()
    on_time = shortfalls(mine, tuple(v[lag_steps:lag_steps + n] for v in theirs), Shapes(KIN, SAFETY)) > 1e-9
    if not on_time.any():  # a look already blocked on time is not measured at the other offsets
        np.testing.assert_array_equal(lagged, plain)


def test_more_robots_than_work_still_give_a_valid_plan():
    walls = walls_of(box(-50, -30, 50, 30), layers=2)
    plan = compile_plan(walls, W, FAST, robots=4)
    assert plan.report.ok, plan.report.violations[:3]
    busy = [r for r in plan.robots if r.print_length > 0]
    assert 1 <= len(busy) < 4
    idle = [r for r in plan.robots if r.print_length == 0]
    for robot in idle:
        home = PROTOTYPE.fleet.homes[robot.robot]
        assert robot.trajectory.x[-1] == pytest.approx(home[0]) and robot.trajectory.y[-1] == pytest.approx(home[1])


@pytest.mark.parametrize(
    "robots, homes, message",
    [
        (0, None, "--robots must be at least 1"),
        (2, [(0.0, 0.0, 0.0), (700.0, 450.0, 0.0)], "lies inside the part"),
        (2, [(-700.0, -450.0, math.pi), (-650.0, -450.0, math.pi)], "less than the safety distance"),
        (2, [(-700.0, -450.0, math.pi), (-300.0, 0.0, 0.0)], "mm from the part's walls"),
        (9, None, "homes lists 4 poses for 9 robots, and the projected floor has no room for robot [5-9]"),
    ],
)
def test_bad_fleets_are_refused(robots, homes, message):
    walls = walls_of(box(-200, -100, 200, 100), layers=1)
    with pytest.raises(MsliceError, match=message):
        compile_plan(walls, W, FAST, robots=robots, homes=homes)


def test_a_home_holds_the_arm_out_of_the_cameras_sight_then_away_from_the_part():
    from mslice.plan import home_pose
    from mslice.projector import pattern_params

    part = box(-100, -100, 100, 100)
    dots = pattern_params(PROTOTYPE).dots
    camera = PROTOTYPE.camera.mount[:2]
    # Facing -x at (0, -600) the part is on the base's right, with its camera: the arm goes left, away from both.
    assert home_pose(0.0, -600.0, math.pi, part, KIN, 1.0, camera, dots).phi == pytest.approx(math.pi / 2)
    # Facing +x the part is on its left: the arm still goes left, out of the camera's sight (its nozzle 300 mm
    # from the part, not 700 mm)...
    assert home_pose(0.0, -600.0, 0.0, part, KIN, 1.0, camera, dots).phi == pytest.approx(math.pi / 2)
    # ... where without a camera to keep in view it goes away from the part.
    assert home_pose(0.0, -600.0, 0.0, part, KIN, 1.0).phi == pytest.approx(-math.pi / 2)


def test_a_fleet_that_cannot_fit_around_the_part_is_refused():
    walls = walls_of(box(-1080, -780, 1080, 780), layers=1)
    with pytest.raises(MsliceError, match="cannot fit around the part"):
        compile_plan(walls, W, FAST, robots=2, homes=[(-1150.0, -850.0, 0.0), (1150.0, 850.0, 0.0)])


def _corner_weighted(loop):
    """A stand-in time profile: 1 s per 20 mm of wall and 30 s at every corner turning more than 12 deg."""
    points = loop.points
    step = np.roll(points, -1, axis=0) - points
    heading = np.arctan2(step[:, 1], step[:, 0])
    corner = np.abs(np.angle(np.exp(1j * (heading - np.roll(heading, 1))))) > math.radians(12.0)
    lengths = np.linalg.norm(step, axis=1)
    s = np.repeat(np.concatenate([[0.0], np.cumsum(lengths)]), 2)[1:-1]
    t = np.cumsum(np.concatenate([[0.0], np.ravel(np.column_stack([30.0 * corner, lengths / 20.0]))]))[:-1]
    return np.append(s, s[-1]), np.append(t, t[-1])


def test_junctions_go_where_the_loop_prints_at_full_pace():
    """A 600 x 200 mm box whose time profile prints the first 300 mm of its long bottom side (a corner's turn spread
    over it) at half the pace elsewhere: two robots' junctions keep off that stretch, where a pass starting
    or ending would have to make the turn up standing."""
    from mslice.fleet.islands import Island
    from mslice.fleet.junctions import choose_cuts

    def slowed(loop):
        s, t = _corner_weighted(loop)  # the bottom side from its left corner first
        at = int(np.searchsorted(s, 300.0))
        s, t = np.insert(s, at, 300.0), np.insert(t, at, np.interp(300.0, s, t))
        return s, t + np.minimum(s, 300.0) / 20.0

    walls = walls_of(box(-300, -100, 300, 100), layers=1)
    loop = dataclasses.replace(walls[0].loops[0], points=np.array([[-300.0, -100.0], [300.0, -100.0],
                                                                   [300.0, 100.0], [-300.0, 100.0]]))
    island = Island([loop], slowed)
    fleet = FleetShape(KIN, SAFETY, overlap=2 * W, stagger=10.0, corner_distance=20.0, travel_speed=25.0)
    slow = ~island.admissible(20.0, full_pace=True)
    assert slow[(island.grid[:-1] > 25.0) & (island.grid[:-1] < 285.0)].all()
    assert not slow[(island.grid[:-1] > 330.0) & (island.grid[:-1] < 570.0)].any()
    cuts = choose_cuts(island, 2, fleet, None)
    assert len(cuts) == 2 and not slow[np.searchsorted(island.grid[:-1], cuts)].any()
    # Still about even: each sector within a fifth of half the loop's time.
    shares = island.time_between(cuts, np.roll(cuts, -1))
    assert shares.max() < 0.6 * island.cumulative[-1]


def test_junctions_at_full_pace_keep_off_the_edges_of_an_inner_corner():
    """An L printed at one pace all round (short edges between corners print slower than long ones on the
    prototype, from their stops, so pace alone cannot tell): along the two edges that meet at its inner corner the
    arm blends towards the corner's bisector and the base turns as it prints, so no junction there is at full
    pace; every other edge is, away from its corners."""
    from mslice.fleet.islands import Island

    points = np.array([[0.0, 0.0], [600.0, 0.0], [600.0, 200.0], [200.0, 200.0], [200.0, 500.0], [0.0, 500.0]])
    loop = dataclasses.replace(walls_of(box(0, 0, 600, 500), layers=1)[0].loops[0], points=points)

    def even(loop):
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed(loop.points), axis=0), axis=1))])
        return s, s / 20.0

    island = Island([loop], even)
    grid = island.grid[:-1]
    full = island.admissible(20.0, full_pace=True)
    # Edges: 0-600 along the bottom, 600-800 up, 800-1200 back along y = 200 and 1200-1500 up x = 200 to the inner
    # corner's other side (the inner corner at 1200), 1500-1700 the top, 1700-2200 down.
    inner_edges = (grid > 800.0) & (grid < 1500.0)
    assert not full[inner_edges].any()
    away = np.isin(np.searchsorted([0.0, 600.0, 800.0, 1200.0, 1500.0, 1700.0], grid, side="right") - 1, [0, 1, 4, 5])
    corners = np.array([0.0, 600.0, 800.0, 1200.0, 1500.0, 1700.0, 2200.0])
    clear = np.abs(grid[:, None] - corners[None, :]).min(axis=1) >= 20.0
    assert full[away & clear].all()


def test_where_every_even_split_of_the_sword_costs_a_crossing_a_skewed_one_keeps_its_robots_apart(tmp_path, monkeypatch):
    """The sword's first layer for two robots: of the 720 equal-time junction sets, those that keep the robots
    apart put a junction where the loop prints slowly or are uneven, and the best has the robots cross. A set whose
    first sector is a few per cent longer keeps them apart for less."""
    from mslice.fleet import junctions
    from mslice.fleet.islands import islands_of
    from mslice.io import read_walls
    from mslice.plan.compile import _setup
    from mslice.plan.times import loop_times

    assert invoke("slice", EXAMPLES / "sword.stl", "-o", tmp_path / "sword.job", "-q", "--no-previews").exit_code == 0
    walls, bead = read_walls(tmp_path / "sword.job" / "walls.json")
    setup = _setup(walls[:1], bead, PROTOTYPE, 2, None)
    island = islands_of(walls[0], loop_times(setup.kin, setup.settings, setup.limits))[0]
    fleet = setup.fleet
    slow = ~island.admissible(fleet.corner_distance, full_pace=True)
    step = island.length / (len(island.grid) - 1)

    def weighed(cuts):
        at = np.rint(np.mod(cuts, island.length) / step).astype(int) % len(slow)
        shares = island.time_between(cuts, np.roll(cuts, -1)) / (0.5 * island.cumulative[-1])
        return bool(junctions.apart(island, cuts[None, :], fleet)[0]), int(slow[at].sum()), float(shares.max())

    skewed = junctions.choose_cuts(island, 2, fleet, None)
    monkeypatch.setattr(junctions, "SKEWS", ())
    even = junctions.choose_cuts(island, 2, fleet, None)
    apart_even, slow_even, longest_even = weighed(even)
    assert not apart_even and slow_even == 0 and longest_even < 1.01
    apart_skewed, slow_skewed, longest_skewed = weighed(skewed)
    assert apart_skewed and slow_skewed <= 1 and 1.01 < longest_skewed < 1.06
    # The skewed set costs less than the best even one, which pays for the crossing.
    assert longest_skewed - 1.0 + junctions.SLOW_COST * slow_skewed < junctions.CROSSING_COST


@settings(max_examples=25, deadline=None)
@given(star_parts(400.0, 700.0), st.integers(2, 4))
def test_random_parts_split_into_arcs_that_cover_every_loop_once_plus_the_overlaps(part, robots):
    assume(part.is_valid)
    walls = walls_of(part, layers=3)
    fleet = FleetShape(KIN, SAFETY, overlap=2 * W, stagger=10.0, corner_distance=20.0, travel_speed=25.0)
    homes = [np.array(h[:2]) for h in PROTOTYPE.fleet.homes[:robots]]
    split = partition(walls, robots, _corner_weighted, fleet, homes)
    for k, lw in enumerate(walls):
        loop = lw.loops[0]
        paths = [p for r in range(robots) for p in split.work[k][r]]
        shared = [p for p in paths if not p.closed]
        if not shared:
            assert len(paths) == 1 and paths[0].closed
            continue
        # Each robot's arc lies on the loop; together they cover it, junctions printed twice over the overlap.
        ring = shapely.linearrings(np.vstack([loop.points, loop.points[:1]]))
        for p in shared:
            assert float(shapely.distance(shapely.points(p.points), ring).max()) < 1e-6
        junctions = [j for j in split.junctions if j.layer == lw.layer.index]
        assert len(junctions) == len(shared)
        assert sum(p.length for p in shared) == pytest.approx(loop.length + len(junctions) * 2 * W, abs=1e-6)
        covered = shapely.union_all([shapely.buffer(shapely.linestrings(p.points), 0.01) for p in shared])
        assert float(shapely.length(shapely.difference(ring, covered))) < 1e-3
        # No robot gets more than its fair share by much: at most twice the mean time.
        times = [sum(_share_time(p) for p in split.work[k][r]) for r in range(robots) if split.work[k][r]]
        assert max(times) <= 2.0 * np.mean(times)


def _share_time(path):
    """The stand-in time of an arc: its length at 20 mm/s and 30 s for every corner of the loop it passes."""
    points = path.loop.points
    step = np.roll(points, -1, axis=0) - points
    heading = np.arctan2(step[:, 1], step[:, 0])
    corners = points[np.abs(np.angle(np.exp(1j * (heading - np.roll(heading, 1))))) > math.radians(12.0)]
    inner = path.points if path.closed else path.points[1:-1]
    passed = (np.linalg.norm(inner[:, None] - corners[None, :], axis=2) < 1e-6).any(axis=0).sum()
    return path.length / 20.0 + 30.0 * float(passed)


def test_robots_reach_the_next_wall_in_by_a_short_drive_either_way_round():
    """Four robots share a round wall two beads thick, driving their first passes forwards or backwards as their
    way from home suits. A pass onto the next wall in, a bead away, starts with the arm turned so that the base
    reaches it by a short drive along its heading, driving on forwards as well as backwards: not by a sidestep
    (a turn of a few degrees each way) or by turning to face it."""
    from mslice.fleet import plan_moves
    from mslice.motion import PrintSettingsForMotion
    from mslice.plan import home_pose, part_outline

    ring = shapely.Point(0, 0).buffer(400, quad_segs=256).difference(shapely.Point(0, 0).buffer(380, quad_segs=256))
    walls = walls_of(ring, layers=1, walls=2)
    homes = [(-850.0, -540.0, 32.4), (850.0, 540.0, 212.4), (850.0, -540.0, 147.6), (-850.0, 540.0, -32.4)]
    poses = [home_pose(x, y, math.radians(d), part_outline(walls), KIN, 1.0) for x, y, d in homes]
    fleet = FleetShape(KIN, SAFETY, overlap=2 * W, stagger=10.0, corner_distance=20.0, travel_speed=25.0)
    split = partition(walls, 4, _corner_weighted, fleet, [KIN.nozzle([p.x], [p.y], [p.theta], [p.phi])[0] for p in poses])
    settings = PrintSettingsForMotion(bead_width=W, filament_area=1.0, z_hop=1.0, retract_length=1.0,
                                      arc_tolerance=0.025, drive_speed=PROTOTYPE.robot.max_speed,
                                      turn_speed=PROTOTYPE.robot.max_angular_speed)
    blocks, _ = plan_moves(walls, split.work, KIN, settings, poses)
    limits = Limits.from_profile(PROTOTYPE, kinematics_for(PROTOTYPE.robot))
    for r, robot_blocks in enumerate(blocks):
        paths = split.work[0][r]
        hops = [b for b in robot_blocks[1:] if b.moves[0].kind == MoveKind.LIFT and any(m.extruding for m in b.moves)]
        assert len(paths) == 4 and len(hops) == 3
        times = []
        for hop, before, after in zip(hops, paths, paths[1:]):
            # A robot chases on into the next robot's arc of the next wall in: a bead across, the overlap along.
            if np.linalg.norm(after.start - before.end) < 3.0 * W:
                lead = hop.moves[:next(k for k, m in enumerate(hop.moves) if m.extruding)]
                times.append(time_moves(lead, limits).duration)
        # Two such hops each; the first may still turn a little to line up.
        assert len(times) == 2 and max(times) < 10.0 and min(times) < 5.0, (r + 1, times)


def test_an_idle_robot_parked_where_the_others_work_is_refused():
    walls = walls_of(box(-50, -30, 50, 30), layers=1)
    # Robot 1 is nearer and prints the small part alone; robot 2 would stand idle within the working robots' reach.
    with pytest.raises(MsliceError, match=r"robot 2 has nothing to do, and at its home \(350.0, 0.0\) mm it stands"):
        compile_plan(walls, W, FAST, robots=2, homes=[(-260.0, 0.0, math.pi), (350.0, 0.0, 0.0)])


def test_robots_take_sectors_in_the_order_they_stand_round_the_part():
    """The prototype's homes are listed SW, NE, SE, NW: round the box the robots' sectors still come in the
    order of their homes, so that none crosses another's way to reach its work."""
    walls = walls_of(box(-400, -250, 400, 250), layers=1)
    fleet = FleetShape(KIN, SAFETY, overlap=2 * W, stagger=10.0, corner_distance=20.0, travel_speed=25.0)
    homes = [np.array(h[:2]) for h in PROTOTYPE.fleet.homes[:4]]
    split = partition(walls, 4, _corner_weighted, fleet, homes)
    middles = [split.work[0][r][0].points[len(split.work[0][r][0].points) // 2] for r in range(4)]
    by_home = list(np.argsort([math.atan2(y, x) for x, y in homes]))
    by_sector = list(np.argsort([math.atan2(y, x) for x, y in middles]))
    assert any(by_sector == by_home[k:] + by_home[:k] for k in range(4)), (by_home, by_sector)


def test_a_wait_asked_for_by_backtracking_is_kept_and_blames_no_robot():
    """Backtracking asks a block to wait at least 30 s; with the other robot far away and already still, the
    block waits just that (not refused for want of a robot to wait for), and no robot is named as the cause."""
    from mslice.fleet.separation import delay_for
    from mslice.fleet.timeline import Timeline

    limits = Limits.from_profile(PROTOTYPE, kinematics_for(PROTOTYPE.robot))
    east = Drive(0, np.array([-900.0, 0.0]), 0.0, 100.0, 0.5 * math.pi, KIN.reach, 5.0)
    still = Drive(0, np.array([0.0, 1500.0]), 0.0, 10.0, 0.5 * math.pi, KIN.reach, 5.0)
    homes = [Pose(-900.0, 0.0, 0.0, 0.5 * math.pi, 5.0), Pose(0.0, 1500.0, 0.0, 0.5 * math.pi, 5.0)]
    timed = [[time_moves((east,), limits)], [time_moves((still,), limits)]]
    fleet = [Timeline(t, h) for t, h in zip(timed, homes)]
    fleet[1].place(0, 0.0)
    assert fleet[1].settled < 10.0
    delay, other = delay_for(0, timed[0][0], 0.0, fleet, Shapes(KIN, SAFETY), least=30.0)
    assert other == -1
    assert 30.0 <= delay <= 30.0 + 0.25


def test_robots_sharing_a_loop_start_each_pass_when_all_have_finished_the_one_before():
    # Two robots print loops 0 and 1 of layer 0, then loop 0 of layer 1; robot 2's first pass is in two blocks
    # (cut at a corner), and robot 1 prints a whole island between its passes of layer 0.
    a, b, c = (0, 0), (0, 1), (1, 0)
    one = [Block(0, (), True, a), Block(0, (), False, None), Block(0, (), False, b), Block(1, (), True, c)]
    two = [Block(0, (), True, a), Block(0, (), False, a), Block(0, (), False, b), Block(1, (), True, c)]
    steps = step_order([one, two])
    # Both start with pass a: each keeps to the other's start (block -1).
    assert steps[0] == [((1, -1),), (), (), ((1, 2),)]
    # Robot 1 went elsewhere between a and b, so robot 2's pass b waits for nobody; its pass c waits for robot 1's b.
    assert steps[1] == [((0, -1),), (), (), ((0, 2),)]


def test_four_robots_chase_each_other_round_a_ring():
    # Robots all round a ring 0.8 m across: a camera looking sideways would put their patterns, 310 mm out from
    # bases 200 mm out from the wall, beyond the 1.82 m floor; one looking backwards keeps them along the tracks.
    back = load_profile("prototype", BACK_CAMERA)
    back = dataclasses.replace(back, robot=dataclasses.replace(back.robot, sample_rate=10.0))
    ring = shapely.Point(0, 0).buffer(400, quad_segs=64).difference(shapely.Point(0, 0).buffer(390, quad_segs=64))
    walls = walls_of(ring, layers=2)
    homes = [(-850.0, -540.0, math.radians(32.4)), (850.0, 540.0, math.radians(212.4)),
             (850.0, -540.0, math.radians(147.6)), (-850.0, 540.0, math.radians(-32.4))]
    plan = compile_plan(walls, W, back, robots=4, homes=homes)
    assert plan.report.ok, plan.report.violations[:3]
    assert plan.notes == () and plan.scheduled_as == "with up to 4 robots on an island, not in step"
    for k in range(len(walls)):
        assert all(plan.partition.work[k][r] for r in range(4)), f"layer {k} is not shared by all four"
    # Each robot runs on round the ring, the same way every pass, into the next robot's arc of the layer before.
    for r in range(4):
        passes = [p for k in range(len(walls)) for p in plan.partition.work[k][r]]
        assert len(passes) == 2 * len(walls) and len({p.side for p in passes}) == 1
    assert not any(w.reason.startswith("in step") for w in plan.waits)
    assert plan.makespan < 0.35 * plan.single_robot_time


SWORD = [(-100.5, 39.5), (-100.5, 149.5), (-129.5, 149.5), (-129.5, 24.5), (-399.5, 24.5), (-399.5, -24.5),
         (-129.5, -24.5), (-129.5, -149.5), (-100.5, -149.5), (-100.5, -39.5), (339.8, -39.5), (399.1, 0.0), (339.8, 39.5)]
"""The outer wall of the example sword (80 mm blade, 48 mm grip, a guard 300 mm across)."""


def test_where_three_robots_would_meet_two_share_the_island():
    """On the sword, three or four robots chasing each other round meet even at the best junctions the partition
    finds (the blade is 80 mm wide, the arms reach 200 mm); two need not. Where three would meet, they are not
    scheduled at all (the greedy search would take minutes to find out), and two robots share the blade. (With a
    camera looking backwards: one looking sideways lets three robots share a layer of the sword.)"""
    from mslice.projector import pattern_params

    outer = shapely.Polygon(SWORD).buffer(0.5, join_style="mitre")
    walls = walls_of(outer.difference(outer.buffer(-2.0, join_style="mitre")), layers=2)
    pattern = pattern_params(PROTOTYPE)
    fleet = FleetShape(KIN, SAFETY, overlap=2 * W, stagger=10.0, corner_distance=20.0, travel_speed=25.0,
                       dots=np.asarray(pattern.layout) + np.asarray(pattern.offset)[None, :],
                       dot_radius=0.5 * pattern.dot_size)
    for robots, crossing in ((2, 0), (3, 2), (4, 2)):
        homes = [np.array(h[:2]) for h in PROTOTYPE.fleet.homes[:robots]]
        assert partition(walls, robots, _corner_weighted, fleet, homes).crossing == crossing
    back = load_profile("prototype", BACK_CAMERA)
    back = dataclasses.replace(back, robot=dataclasses.replace(back.robot, sample_rate=10.0))
    plan = compile_plan(walls[:1], W, back, robots=3)
    three = [n for n in plan.notes if n.startswith("with up to 3 robots on an island")]
    assert len(three) == 1 and three[0].endswith("three or more robots chasing each other round would meet at the "
                                                 "best junctions found")
    assert plan.report.ok and plan.robots[2].trajectory.duration == 0.0
    # Two robots, two junctions on each of the layer's two loops.
    assert [j.robots for j in plan.partition.junctions] == [(1, 2)] * 4
    # On two workers: the same plan, said the same way.
    beside = compile_plan(walls[:1], W, back, robots=3, jobs=2)
    assert beside.notes == plan.notes and beside.scheduled_as == plan.scheduled_as
    assert beside.makespan == plan.makespan and beside.waits == plan.waits
    for one, two in zip(plan.robots, beside.robots):
        assert np.array_equal(one.trajectory.x, two.trajectory.x) and np.array_equal(one.trajectory.t, two.trajectory.t)


def test_no_robot_unwinds_its_arm_a_whole_turn_past_its_camera():
    """Two robots share an L 500 mm across. A path whose arm angle fits its range on two branches starts on the one
    nearest the arm's: unwinding it a whole turn on the way there would sweep the arm past the camera's sight of
    the pattern (invariant 9) and take 50 s."""
    l_big = shapely.Polygon([(-250, -250), (250, -250), (250, 0), (0, 0), (0, 250), (-250, 250)])
    plan = compile_plan(walls_of(l_big, layers=3), W, FAST, robots=2)
    assert plan.report.ok, [str(v) for v in plan.report.violations[:3]]
    for robot in plan.robots:
        turns = [abs(m.turn) for m in robot.timed.moves if isinstance(m, ArmTurn)]
        assert max(turns, default=0.0) < math.pi


def test_a_second_split_reuses_the_single_robot_time(tmp_path, monkeypatch):
    """The one-robot plan behind the speedup is planned once: a later split of the same walls, robot and home
    reuses it from job.json, and writes the same bytes."""
    import mslice.plan.compile as compile_module

    mesh = write_mesh(tmp_path / "long.stl", extrude(box(-300, -75, 300, 75), 0.4))
    job = tmp_path / "long.job"
    assert invoke("slice", mesh, "-o", job, "-q", "--no-previews").exit_code == 0
    assert invoke("split", job, "-q", "--no-previews", "--robots", "2").exit_code == 0
    first = (job / "job.json").read_bytes()
    entry = json.loads(first)["plan"]
    assert entry["single_robot"]["time"] == pytest.approx(entry["single_robot_time"], abs=1e-3)

    def planned_again(*args):
        raise AssertionError("the single-robot time was planned again")

    monkeypatch.setattr(compile_module, "single_robot_time", planned_again)
    assert invoke("split", job, "-q", "--no-previews", "--robots", "2").exit_code == 0
    assert (job / "job.json").read_bytes() == first
    # Another home for robot 1 is another single-robot plan.
    result = invoke("split", job, "-q", "--no-previews", "--robots", "2", "--homes", "-700,-400,180;700,450,0")
    assert result.exit_code == 70 and "planned again" in result.output


def test_walls_one_robot_cannot_print_alone_are_still_split_for_two(tmp_path, monkeypatch):
    """One robot's plan is only the speedup's reference: where it is refused (planted here), the two-robot plan is
    written all the same, job.json says why there is no speedup, and the split's last line too."""
    import mslice.plan.compile as compile_module

    def refused(*args):
        raise MsliceError("layer 0 at (1.0, 2.0) mm: planted refusal of one robot alone")

    mesh = write_mesh(tmp_path / "long.stl", extrude(box(-300, -75, 300, 75), 0.4))
    job = tmp_path / "long.job"
    assert invoke("slice", mesh, "-o", job, "-q", "--no-previews").exit_code == 0
    monkeypatch.setattr(compile_module, "single_robot_time", refused)
    result = invoke("split", job, "--no-previews", "--robots", "2")
    assert result.exit_code == 0, result.output
    plan = json.loads((job / "job.json").read_text())["plan"]
    assert plan["check"]["ok"] and plan["robot_count"] == 2
    assert plan["speedup"] is None and plan["single_robot_time"] is None and "single_robot" not in plan
    assert plan["single_robot_refused"] == "layer 0 at (1.0, 2.0) mm: planted refusal of one robot alone"
    last = result.output.strip().splitlines()[-1]
    assert last.startswith(f"mslice: wrote {job}: 2 robot(s), makespan ") and \
        "(one robot alone cannot print it: layer 0 at (1.0, 2.0) mm: planted refusal of one robot alone; " in last


def test_moves_are_timed_once_per_shape_and_the_same_on_two_workers(shared_box):
    """Layers of a box repeat their moves but for the height: each shape is planned once, and two workers give
    the profiles one gives, to the bit."""
    from mslice.motion import profile_key, time_all

    _, plan = shared_box
    moves = [r.timed.moves for r in plan.robots]
    limits = Limits.from_profile(FAST, kinematics_for(FAST.robot))
    known: dict = {}
    alone = time_all(moves, limits, 1, known)
    shapes = {profile_key(m) for robot in moves for m in robot}
    # Robots chasing each other round wind their heading a turn a lap, so that few moves of a layer repeat another's.
    assert len(known) == len(shapes)
    for timed, robot in zip(alone, plan.robots):
        assert timed.duration == pytest.approx(time_moves(robot.timed.moves, limits).duration, abs=1e-9)
    shared = time_all(moves, limits, 2)
    for one, two in zip(alone, shared):
        assert np.array_equal(one.starts, two.starts)
        assert all(np.array_equal(p.jerk, q.jerk) and p.duration == q.duration for p, q in zip(one.profiles, two.profiles))


def test_layers_that_repeat_repeat_their_moves_as_planned_afresh(monkeypatch):
    """A prism's layers repeat the travel and printing of the layer below (planned once, on the new layer and
    height); the moves are those planned layer by layer, field for field."""
    from mslice.fleet import blocks
    from mslice.plan.compile import motion_settings
    from mslice.plan.homes import home_pose, part_outline
    from mslice.projector.pattern import pattern_params

    frame = box(-250, -150, 250, 150).difference(box(-230, -130, 230, 130))
    walls = walls_of(frame, layers=6)
    pattern = pattern_params(PROTOTYPE)
    settings = motion_settings(PROTOTYPE, W, pattern)
    home = home_pose(*PROTOTYPE.fleet.homes[0], part_outline(walls), KIN, PROTOTYPE.print.z_hop,
                     PROTOTYPE.camera.mount[:2], pattern.dots)
    alone = partition(walls, 1, lambda loop: (np.zeros(1), np.zeros(1)), None, [home.base])
    planned = []
    calls = []
    real = blocks.reach_and_print
    monkeypatch.setattr(blocks, "reach_and_print", lambda *a, **k: calls.append(1) or real(*a, **k))
    for memo in (True, False):
        if not memo:
            monkeypatch.setattr(blocks, "_repeat_key", lambda *a: object())
        calls.clear()
        planned.append((blocks.plan_moves(walls, alone.work, KIN, settings, [home])[0][0], len(calls)))
    (repeated, planned_once), (afresh, every) = planned
    assert (planned_once, every) == (4, 12)  # two loops a layer: the first layer and the second planned, the rest repeated
    moves = [m for b in repeated for m in b.moves]
    fresh = [m for b in afresh for m in b.moves]
    assert len(moves) == len(fresh) > 100
    for a, b in zip(moves, fresh):
        assert type(a) is type(b)
        for f in dataclasses.fields(a):
            x, y = getattr(a, f.name), getattr(b, f.name)
            if f.name.startswith("_"):
                continue
            assert np.allclose(x, y, rtol=0, atol=1e-9) if isinstance(x, (float, np.ndarray)) else x == y, f.name
    assert {m.layer for m in moves} == set(range(6)) | {-1}


def test_an_idle_robot_whose_pattern_falls_where_the_others_work_is_refused():
    """Robot 2 stands clear of the working robot's reach, but its pattern (beside it, to its right) lies within
    it, facing the part: refused, saying so, before any scheduling; turned the other way and further out, fine."""
    walls = walls_of(box(-50, -30, 50, 30), layers=1)
    near = [(-260.0, 0.0, math.pi), (630.0, 0.0, -0.5 * math.pi)]
    with pytest.raises(MsliceError, match=r"robot 2 has nothing to do, and at its home \(630.0, 0.0\) mm its pattern "
                                          r"falls where the working robots reach"):
        compile_plan(walls, W, FAST, robots=2, homes=near)
    plan = compile_plan(walls, W, FAST, robots=2, homes=[near[0], (800.0, 0.0, 0.5 * math.pi)])
    assert plan.report.ok and plan.robots[1].trajectory.duration == 0.0


def test_where_a_loop_seam_sits_among_its_corners_does_not_move_the_junctions():
    """Robots sharing a loop print it in arcs, so its seam plays no part: a frame whose hole loops start at
    another corner (as the aligned seams put them nearer or farther from the outer loop's) is cut the same."""
    from mslice.motion import Limits
    from mslice.plan.compile import motion_settings
    from mslice.plan.times import loop_times
    from mslice.projector.pattern import pattern_params
    from mslice.slicing.walls import LayerWalls, start_at

    frame = box(-350, -200, 350, 200).difference(box(-330, -180, 330, 180))
    stack = [Layer(index=i, z=0.4 * (i + 1), height=0.4, outline=MultiPolygon([frame])) for i in range(3)]
    walls, _ = plan_walls(stack, bead_width=W, walls=1, seam="aligned")
    turned = []
    for lw in walls:
        loops = []
        for loop in lw.loops:
            if loop.hole:
                far = loop.points[np.argmax(np.linalg.norm(loop.points - loop.points[0], axis=1))]
                loop = dataclasses.replace(loop, points=start_at(loop.points, far, 0.0))
            loops.append(loop)
        turned.append(LayerWalls(lw.layer, tuple(loops)))
    assert all(np.linalg.norm(a.seam - b.seam) > 700.0 for lw, tw in zip(walls, turned)
               for a, b in zip(lw.loops, tw.loops) if a.hole)
    settings = motion_settings(PROTOTYPE, W, pattern_params(PROTOTYPE))
    fleet = FleetShape(KIN, SAFETY, overlap=2 * W, stagger=10.0, corner_distance=20.0, travel_speed=25.0)
    homes = [np.array(h[:2]) for h in PROTOTYPE.fleet.homes[:2]]
    splits = [partition(w, 2, loop_times(KIN, settings, Limits.from_profile(PROTOTYPE, kinematics_for(PROTOTYPE.robot))), fleet, homes)
              for w in (walls, turned)]
    junctions = [np.array([(j.layer, j.x, j.y) for j in split.junctions]) for split in splits]
    assert len(junctions[0]) == 2 * 2 * 3
    assert junctions[0] == pytest.approx(junctions[1], abs=1e-6)
    lengths = [[sum(p.length for p in split.work[k][r]) for k in range(3) for r in range(2)] for split in splits]
    assert lengths[0] == pytest.approx(lengths[1], abs=1e-6)


def test_a_shared_plan_the_checker_refuses_gives_way_to_one_robot_an_island(monkeypatch):
    """Two robots share the larger of two boxes; the checker (planted) refuses that plan once: the robots then take
    a box each, the plan that passes is the one returned, and the notes say what was refused and why."""
    from mslice.check.report import CheckReport, Violation
    from mslice.plan import compile as stages

    real = stages.check_plan
    verdicts = []

    def refuse_once(*args, **kwargs):
        verdict = real(*args, **kwargs)
        if not verdicts:
            verdict = CheckReport((Violation(1, RobotId(1), 12.0, 10.0, 20.0, 3.5, "mm", "planted"),), {1: 1}, verdict.samples)
        verdicts.append(verdict)
        return verdict

    monkeypatch.setattr(stages, "check_plan", refuse_once)
    outline = MultiPolygon([box(-500, -150, 100, 150), box(400, -60, 520, 60)])
    walls, _ = plan_walls([Layer(index=0, z=0.4, height=0.4, outline=outline)], bead_width=W, walls=1, seam="rear")
    plan = compile_plan(walls, W, FAST, robots=2)
    assert len(verdicts) == 2 and not verdicts[0].ok and verdicts[1].ok
    assert plan.report.ok and plan.scheduled_as.startswith("with up to 1 robot on an island")
    assert plan.notes[0].startswith("with up to 2 robots on an island, not in step: the plan fails the checker "
                                    "(invariant 1 (")
    assert plan.notes[0].endswith("fails for robot 2 at t = 12.00 s, (10.0, 20.0) mm: planted by 3.5 mm)")
    assert len(plan.partition.junctions) == 0 and all(r.print_length > 0 for r in plan.robots)


def test_where_a_line_leaving_a_corner_hides_the_pattern_its_heading_is_chosen_by_both_its_ends(tmp_path):
    # The sword's outline, two layers, its seam where seed 111 puts it: a line leaving a corner's bisector starts
    # with the arm along its track, as near forwards as backwards; chosen by its start alone it left the arm on the
    # wrong side all along the wall and the pattern over the part, and the split was refused (invariant 9).
    sys.path.insert(0, str(EXAMPLES))
    from make_examples import shell, sword_outline

    mesh = write_mesh(tmp_path / "sword.stl", shell(sword_outline(), 2.0))
    job = tmp_path / "sword.job"
    quick = ["--set", "robot.sample_rate=10", "--set", "projector.frame_rate=5"]
    assert invoke("slice", mesh, "-o", job, "-q", "--no-previews", "--layer-height", "1", "--first-layer-height", "1",
                  "--seam", "random", "--seam-seed", "111", *quick).exit_code == 0
    result = invoke("split", job, "-q", "--no-previews", "-n", "2")
    assert result.exit_code == 0, result.output
    plan = json.loads((job / "job.json").read_text())["plan"]
    assert plan["check"]["ok"] and plan["speedup"] > 1.8


def test_where_the_base_leaving_a_notch_turns_the_pattern_onto_a_wall_the_arm_holds_the_corners_direction(tmp_path):
    # An L with arms 150 mm wide, two layers, its seam where seed 945 puts it, for two robots. In the notch the base
    # stands on the corner's bisector; blending the arm from there to a right angle along the upright's inner wall
    # turns the base as it drives, until the pattern beside it lies across the upright's top wall, and turned round
    # the arm hides it (invariant 9: refused). Held on the bisector, the base drives parallel to the wall, the
    # pattern on the free floor beside it.
    sys.path.insert(0, str(EXAMPLES))
    from make_examples import PARTS, shell

    mesh = write_mesh(tmp_path / "L.stl", shell(PARTS["L"], 2.0))
    job = tmp_path / "L.job"
    assert invoke("slice", mesh, "-o", job, "-q", "--no-previews", "--layer-height", "1", "--first-layer-height", "1",
                  "--seam", "random", "--seam-seed", "945").exit_code == 0
    result = invoke("split", job, "-q", "--no-previews", "-n", "2")
    assert result.exit_code == 0, result.output
    plan = json.loads((job / "job.json").read_text())["plan"]
    assert plan["check"]["ok"] and plan["speedup"] > 1.9


def test_a_fleet_whose_pattern_must_leave_the_floor_is_refused_from_its_first_layer_without_planning_the_rest(
        monkeypatch):
    """A 0.8 m ring, eight layers, two robots, the pattern held where the profile puts it: printing the outer wall,
    a pattern 310 mm beyond the base passes the image's edge in layer 0 whatever the timing. Each way of sharing the
    ring is dropped at the first move that takes a pattern off the image; the seven layers above are never planned
    (before, each way planned all eight for both robots: 32 paths, a minute and more for a 1.6 m sword)."""
    from shapely.geometry import Point

    from mslice.plan.placement import PatternOffImage

    ring = Point(0, 0).buffer(400.0, quad_segs=64).difference(Point(0, 0).buffer(396.0, quad_segs=64))
    walls = walls_of(ring, layers=8)
    blocks = sys.modules["mslice.fleet.blocks"]
    planned = []
    real = blocks.reach_and_print
    monkeypatch.setattr(blocks, "reach_and_print", lambda path, lw, *rest: planned.append(lw.layer.index)
                        or real(path, lw, *rest))
    held = dataclasses.replace(FAST, projector=dataclasses.replace(FAST.projector, pattern_search=0.0))
    with pytest.raises(PatternOffImage, match=r"layer 0: robot [12]'s pattern would leave the projected image by "
                                              r"[0-9.]+ px") as refused:
        compile_plan(walls, W, held, robots=2)
    assert planned and set(planned) == {0}, planned
    assert len(refused.value.poses) >= 1
