"""Compiling walls into one robot's motion: primitives against hand-computed geometry, and the checker."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from shapely.geometry import LineString, MultiPolygon, Polygon, box

from mslice.check import design_filament, total_filament
from mslice.errors import MsliceError
from mslice.robot import kinematics_for
from mslice.plan import compile_plan
from mslice.profile import load_profile
from mslice.slicing import Layer
from mslice.motion import MoveKind
from mslice.slicing import plan_walls

from conftest import BACK_CAMERA, star_parts

PROTOTYPE = load_profile("prototype")
W = PROTOTYPE.print.bead_width
REACH = PROTOTYPE.robot.arm_reach
KEEP = PROTOTYPE.robot.base_radius + PROTOTYPE.robot.clearance + 0.5 * W


def walls_of(shape, layers=1, walls=1, seam="rear"):
    geoms = list(getattr(shape, "geoms", [shape]))
    stack = [Layer(index=i, z=0.4 * (i + 1), height=0.4, outline=MultiPolygon(geoms)) for i in range(layers)]
    planned, _ = plan_walls(stack, bead_width=W, walls=walls, seam=seam)
    return planned


def compiled(walls, profile=PROTOTYPE, homes=((-700.0, -450.0, math.pi),)):
    return compile_plan(walls, W, profile, homes=homes)


def rows_of(traj, kind):
    return traj.motion == MoveKind.from_label(kind)


@pytest.fixture(scope="module")
def square_plan():
    return compiled(walls_of(box(-50, -50, 50, 50), layers=2))


def test_a_square_from_outside_is_four_arcs_around_the_corners(square_plan):
    plan = square_plan
    assert plan.report.ok, plan.report.violations[:3]
    robot = plan.robots[0]
    moves = [m for m in robot.timed.moves if m.layer == 0 and m.kind in (MoveKind.PRINT, MoveKind.ARC, MoveKind.PIVOT)]
    assert [m.kind for m in moves].count(MoveKind.ARC) == 4
    assert [m.kind for m in moves].count(MoveKind.PIVOT) == 0
    traj = robot.trajectory
    arcs = rows_of(traj, "arc")
    nozzle = np.column_stack([traj.nozzle_x[arcs], traj.nozzle_y[arcs]])
    base = np.column_stack([traj.x[arcs], traj.y[arcs]])
    # The nozzle stands on a corner (inset half a bead) and the base circles it at the arm's reach.
    corner = np.sign(nozzle) * 49.5
    assert nozzle == pytest.approx(corner, abs=1e-6)
    assert np.linalg.norm(base - nozzle, axis=1) == pytest.approx(np.full(arcs.sum(), REACH), abs=1e-6)
    # The arm stays at a right angle to the heading while printing and arcing.
    working = arcs | rows_of(traj, "print")
    assert np.unique(np.round(np.mod(traj.phi[working], 2 * math.pi), 9)).tolist() == [round(math.pi / 2, 9)]
    # Along an edge the base drives parallel to the wall, reach away from it.
    printing = rows_of(traj, "print")
    assert np.abs(traj.omega[printing]).max() == 0.0


def test_limits_feed_and_volume(square_plan):
    traj = square_plan.robots[0].trajectory
    assert np.abs(traj.v).max() == pytest.approx(PROTOTYPE.robot.max_speed)
    assert np.abs(traj.omega).max() <= PROTOTYPE.robot.max_angular_speed * (1 + 1e-9)
    # Feed follows nozzle speed with one constant while extruding: k = bead area / filament area.
    k = ((W - 0.4) * 0.4 + math.pi * 0.16 / 4) / (math.pi * 1.75**2 / 4)
    moving = (traj.extruding == 1)
    robot = square_plan.robots[0]
    speeds = []
    for move, start, profile in zip(robot.timed.moves, robot.timed.starts, robot.timed.profiles):
        if move.extruding:
            tau = np.linspace(0.05, 0.95, 7) * profile.duration
            u, du, _ = profile.at(tau)
            speeds.append(move.rates(u).feed * du / du)
    assert np.concatenate(speeds) == pytest.approx(k)
    assert traj.feed[~moving & ~rows_of(traj, "lift")].max() == 0.0
    walls = walls_of(box(-50, -50, 50, 50), layers=2)
    assert total_filament([traj]) == pytest.approx(design_filament(walls, W, 1.75), rel=1e-3)
    assert design_filament(walls, W, 1.75) == pytest.approx(2 * 4 * 99.0 * ((W - 0.4) * 0.4 + math.pi * 0.04) / (math.pi * 1.75**2 / 4))


def l_walls():
    return walls_of(Polygon([(0, 0), (300, 0), (300, 120), (120, 120), (120, 300), (0, 300)]))


def test_an_l_shape_pivots_with_compensation_at_its_inner_corner():
    plan = compiled(l_walls())
    assert plan.report.ok, plan.report.violations[:3]
    traj = plan.robots[0].trajectory
    pivots = rows_of(traj, "pivot")
    assert pivots.any()
    # The inner corner (120, 120): the wall's vertex is half a bead inside it, on the mitre.
    vertex = np.array([119.5, 119.5])
    nozzle = np.column_stack([traj.nozzle_x[pivots], traj.nozzle_y[pivots]])
    at_vertex = np.linalg.norm(nozzle - vertex, axis=1) < 1e-6
    assert at_vertex.sum() > 10
    base = np.column_stack([traj.x[pivots][at_vertex], traj.y[pivots][at_vertex]])
    assert np.ptp(base, axis=0) == pytest.approx([0, 0], abs=1e-9)
    assert np.ptp(traj.theta[pivots][at_vertex]) > 0.3
    # Clearance at the corner: at least what the robot needs, at most reach * sin(beta / 2) for the 90 deg wedge.
    walls = [LineString([(119.5, 119.5), (119.5, 299.5)]), LineString([(119.5, 119.5), (299.5, 119.5)])]
    gap = min(shapely.distance(shapely.Point(base[0]), w) for w in walls)
    assert KEEP <= gap <= REACH * math.sin(math.pi / 4) + 1e-6
    assert gap == pytest.approx(REACH * math.sin(math.pi / 4), abs=1e-6)
    # Blending the arm from the bisector to a right angle along the 180 mm wall after the notch would drive the base
    # across its track and stand the pattern on the part; held on the bisector, the base drives out parallel to
    # that wall, forwards, after a pivot that turns clockwise (the pattern swinging through the notch's free
    # quarter), and no half turn is needed.
    moves = plan.robots[0].timed.moves
    assert not [m for m in moves if m.kind == MoveKind.PIVOT and abs(abs(m.turn) - math.pi) < 1e-9]
    def on_vertex(move):
        state = move.state(np.array([0.0]))
        return np.allclose([state.nozzle_x[0], state.nozzle_y[0]], vertex, atol=1e-6)

    k = next(k for k, m in enumerate(moves) if m.kind == MoveKind.PIVOT and m.layer == 0 and on_vertex(m))
    assert moves[k].turn < 0
    out = moves[k + 1].state(np.linspace(0.0, moves[k + 1].length, 20))
    assert np.ptp(out.x) == pytest.approx(0, abs=1e-6) and np.ptp(out.theta) == pytest.approx(0, abs=1e-9)
    assert math.remainder(float(out.theta[0]) - math.pi / 2, 2 * math.pi) == pytest.approx(0, abs=1e-9)
    assert out.nozzle_y[-1] - out.nozzle_y[0] == pytest.approx(180.0)


def test_a_corner_too_sharp_from_outside_is_refused_with_what_would_work():
    # A 60 deg V-notch: from outside the base meets a corner turning 120 deg away from it.
    half = 100 * math.tan(math.radians(30))
    notch = Polygon([(0, 0), (300, 0), (300, 200), (150 + half, 200), (150, 100), (150 - half, 200), (0, 200)])
    with pytest.raises(MsliceError) as caught:
        compiled(walls_of(notch))
    message = str(caught.value)
    assert message.startswith("layer 0 at (150.0, 99.")
    assert "turning 120.0 deg away from the base is too sharp from that side" in message
    # reach * cos(60 deg) must reach base radius + clearance + half a bead = 120.5 mm.
    assert "stays at most 100.0 mm from the walls, it needs 120.5 mm" in message
    assert "a reach of 241.0 mm" in message


FIXED_ARM = dataclasses.replace(PROTOTYPE, robot=dataclasses.replace(PROTOTYPE.robot, corner_mode="fixed-arm"))


@pytest.fixture(scope="module")
def fixed_arm_plan():
    # An L of 500 mm with a 250 mm notch: its inner corner turns 90 deg away from the base outside.
    l_big = Polygon([(-250, -250), (250, -250), (250, 0), (0, 0), (0, 250), (-250, 250)])
    walls = walls_of(l_big, layers=2)
    return walls, compiled(walls, FIXED_ARM)


def test_fixed_arm_sweeps_the_inner_corner_round_and_declares_it(fixed_arm_plan):
    from mslice.io.formats.job import robot_summary

    walls, plan = fixed_arm_plan
    robot = plan.robots[0]
    # The base pivots 90 deg 200 mm from both walls of the notch, its pattern to its right, away from them.
    assert plan.report.ok, plan.report.violations[:3]
    counts = robot.counts()
    # One sweep a layer at the notch; the five corners bulging towards the base are still arcs around.
    assert counts["sweep"] == 2 and counts["pivot"] == 0 and counts["arc"] == 2 * 4
    traj = robot.trajectory
    for layer in (0, 1):
        rows = np.flatnonzero(rows_of(traj, "sweep") & (traj.layer == layer))
        # The base stops where its tracks 200 mm off both walls of the notch meet, (-0.5 + 200, -0.5 + 200).
        assert np.column_stack([traj.x[rows], traj.y[rows]]) == pytest.approx(np.tile([199.5, 199.5], (len(rows), 1)))
        assert np.ptp(traj.phi[rows]) == pytest.approx(0.0, abs=1e-12)
        assert np.ptp(traj.theta[rows]) == pytest.approx(math.pi / 2, abs=0.02)
        # The nozzle swings on a circle of radius reach, from 200 mm before the vertex (-0.5, -0.5) to 200 mm after.
        radius = np.hypot(traj.nozzle_x[rows] - 199.5, traj.nozzle_y[rows] - 199.5)
        assert radius == pytest.approx(np.full(len(rows), REACH), abs=1e-6)
        assert [traj.nozzle_x[rows[0]], traj.nozzle_y[rows[0]]] == pytest.approx([199.5, -0.5], abs=0.05)
        assert [traj.nozzle_x[rows[-1]], traj.nozzle_y[rows[-1]]] == pytest.approx([-0.5, 199.5], abs=0.05)
        # Feed in step with the nozzle, one full bead.
        k = ((W - 0.4) * 0.4 + math.pi * 0.16 / 4) / (math.pi * 1.75**2 / 4)
        assert traj.feed[rows] == pytest.approx(k * REACH * np.abs(traj.omega[rows]), rel=1e-9, abs=1e-12)
    summary = robot_summary(robot, FIXED_ARM)
    bead = (W - 0.4) * 0.4 + math.pi * 0.04
    assert summary["sweeps"] == 2
    assert summary["sweep_volume"] == pytest.approx(2 * REACH * math.pi / 2 * bead, rel=1e-3)
    assert summary["left_out_volume"] == pytest.approx(2 * 2 * REACH * bead, rel=1e-6)
    # The arc passes reach * (sqrt 2 - 1) inside the vertex.
    assert summary["sweep_deviation"] == pytest.approx(REACH * (math.sqrt(2) - 1), abs=1e-3)
    filament = math.pi * 1.75**2 / 4
    left_out = 2 * 2 * REACH * bead / filament
    assert total_filament([traj]) == pytest.approx(design_filament(walls, W, 1.75) - left_out, rel=1e-3)


def test_fixed_arm_sweeps_the_pattern_of_a_camera_looking_backwards_over_the_walls(fixed_arm_plan):
    walls, _ = fixed_arm_plan
    back = load_profile("prototype", {**BACK_CAMERA, "robot.corner_mode": "fixed-arm", "projector.pattern_search": 0})
    plan = compiled(walls, back)
    robot = plan.robots[0]
    # The pattern, 230 to 350 mm behind the base, farther than the reach, sweeps over the notch's walls whichever
    # way the base drives: the one thing wrong with the plan, refused by invariant 9 at the sweeps.
    sweeps = [(start, start + profile.duration) for move, start, profile
              in zip(robot.timed.moves, robot.timed.starts, robot.timed.profiles) if move.kind == MoveKind.SWEEP]
    assert len(sweeps) == 2
    assert set(plan.report.counts) == {9} and len(plan.report.violations) >= 10
    for v in plan.report.violations:
        assert any(a <= v.t <= b for a, b in sweeps), v
        assert v.detail.endswith(("falls on printed material", "hidden from its camera by printed material")), v


def test_the_pattern_is_drawn_elsewhere_where_its_place_alone_fails(fixed_arm_plan):
    """The same sweeps with the pattern free to move (projector.pattern_search, 60 mm by default): the profile's
    placement fails invariant 9 alone, at the sweeps only, so the plan keeps it and draws the pattern elsewhere in
    the camera's view over two stretches round them (the placements a whole plan would try next, nearest first,
    are not needed), saying so and why."""
    from mslice.plan.placement import placements

    walls, _ = fixed_arm_plan
    back = load_profile("prototype", {**BACK_CAMERA, "robot.corner_mode": "fixed-arm"})
    tried = placements(back)
    assert tried[0] == (-310.0, 0.0) and 1 < len(tried) <= 9
    assert all(max(abs(x + 310.0), abs(y)) <= 60.0 and (x, y) != (-310.0, 0.0) for x, y in tried[1:])
    distance = [math.hypot(x + 310.0, y) for x, y in tried[1:]]
    assert distance == sorted(distance) and distance[0] == 30.0
    plan = compiled(walls, back)
    assert plan.report.ok, plan.report.violations[:3]
    assert plan.pattern.offset == (-310.0, 0.0)
    robot = plan.robots[0]
    sweeps = [(start, start + profile.duration) for move, start, profile
              in zip(robot.timed.moves, robot.timed.starts, robot.timed.profiles) if move.kind == MoveKind.SWEEP]
    stretches = plan.pattern.robot_stretches(0)
    assert len(stretches) == 2 and all(s.offset != (-310.0, 0.0) for s in stretches)
    for s, (a, b) in zip(stretches, sweeps):
        assert s.start < b and a < s.end and s.end - s.start <= 60.0, (s, a, b)
    note = plan.notes[0]
    assert note.startswith("the pattern drawn elsewhere in the camera's view for 2 stretch(es), ") and \
        "where at its place it fails: invariant 9" in note, note


def test_the_checker_holds_a_fixed_arm_sweep_to_its_declaration(fixed_arm_plan):
    from mslice.check import check_plan

    walls, plan = fixed_arm_plan
    traj = plan.robots[0].trajectory
    rows = np.flatnonzero(rows_of(traj, "sweep") & (traj.layer == 0))
    middle = rows[len(rows) // 2]

    def planted(name, rows, delta):
        column = getattr(traj, name).copy()
        column[rows] += delta
        return dataclasses.replace(traj, **{name: column})

    def failing(trajectory):
        return [str(v) for v in check_plan([trajectory], walls, plan.params).violations]

    # The base creeping 1 mm during the sweep (the nozzle with it): the sweep is no longer what was declared.
    crept = dataclasses.replace(planted("x", rows[len(rows) // 2:], 1.0), nozzle_x=planted("nozzle_x", rows[len(rows) // 2:], 1.0).nozzle_x)
    assert any("a fixed-arm sweep whose base or arm moves" in v for v in failing(crept))
    # A sample at the middle of the arc marked as printing: it, and the ends of the two sweeps it splits the one
    # into, are off the wall path; the middle by reach * (1 - cos 45 deg) from the walls, less the tolerance.
    motion = traj.motion.copy()
    motion[middle] = MoveKind.PRINT
    off = [v for v in failing(dataclasses.replace(traj, motion=motion)) if "extruding off the designed wall path" in v]
    assert len(off) == 3
    assert max(float(v.split(" by ")[1].split()[0]) for v in off) == pytest.approx(REACH * (1 - math.sqrt(0.5)) - 0.05, abs=0.5)


def test_fixed_arm_refuses_a_corner_whose_walls_are_shorter_than_its_sweep():
    with pytest.raises(MsliceError) as caught:
        compiled(l_walls(), FIXED_ARM)
    message = str(caught.value)
    assert message.startswith('layer 0 at (119.5, 119.5) mm: corner_mode "fixed-arm" cannot turn this corner')
    # The notch's walls are 180 mm long; the sweep leaves out reach * tan(45 deg) = 200 mm of each.
    assert "leaves out 200.0 mm of wall each side of the vertex, and the 180.0 mm wall there" in message
    assert 'a reach of at most 180.0 mm or corner_mode = "compensate"' in message


def edge_pass_profile(passes=3, **changes):
    return dataclasses.replace(PROTOTYPE, print=dataclasses.replace(PROTOTYPE.print, edge_passes=passes, **changes))


@pytest.fixture(scope="module")
def edge_pass_square():
    walls = walls_of(box(-50, -50, 50, 50), layers=3, seam="aligned")
    return walls, compiled(walls, edge_pass_profile(3)), compiled(walls)


def test_edge_passes_print_each_edge_three_layers_up_before_turning(edge_pass_square):
    walls, plan, layer_by_layer = edge_pass_square
    assert plan.report.ok, plan.report.violations[:3]
    robot = plan.robots[0]
    # The seam on a corner: three arcs around the other corners, once for all three layers instead of once a layer.
    assert robot.counts()["arc"] == 3 and layer_by_layer.robots[0].counts()["arc"] == 9
    assert plan.makespan < 0.6 * layer_by_layer.makespan
    traj = robot.trajectory
    printing = traj.extruding == 1
    # Edge by edge: the printing rows go layer 0, 1, 2 along the first edge, then back to 0 for the next.
    layers = traj.layer[printing]
    changes = layers[np.flatnonzero(np.diff(layers)) + 1]
    assert changes.tolist() == [1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2]
    # The middle pass runs backwards: the base reverses along its heading instead of turning round.
    middle = printing & (traj.layer == 1)
    assert (traj.v[middle] <= 1e-9).all() and (traj.v[middle] < -1.0).any()
    assert (traj.v[printing & (traj.layer != 1)] >= -1e-9).all()
    assert np.abs(traj.omega[printing]).max() == 0.0
    # Above the first layer each edge stops 0.75 bead short where the next (lower, later) edge begins: four joints.
    assert plan.left_out == pytest.approx({1: 4 * 0.75 * W, 2: 4 * 0.75 * W})
    bead = (W - 0.4) * 0.4 + math.pi * 0.04
    filament = math.pi * 1.75**2 / 4
    assert total_filament([traj]) == pytest.approx(design_filament(walls, W, 1.75) - 2 * 3.0 * bead / filament, rel=1e-4)


def test_edge_pass_joints_keep_the_nozzle_out_of_the_taller_edge(edge_pass_square, monkeypatch):
    import mslice.motion.edgepass

    walls, plan, _ = edge_pass_square
    traj = plan.robots[0].trajectory
    # The nozzle spends long stretches below the top of the walls printed so far (the checker holds it more than
    # half a bead from any that stand higher: the plan is clean).
    assert plan.report.ok
    printed = traj.extruding == 1
    low = np.flatnonzero(traj.z < np.maximum.accumulate(np.where(printed, traj.z, 0.0)) - 1e-6)
    assert len(low) > 1000
    # With joints a quarter bead short instead, the next edge starts under the end of the taller one: refused.
    monkeypatch.setattr(mslice.motion.edgepass, "GAP", 0.25)
    tight = compiled(walls, edge_pass_profile(3))
    assert {v.invariant for v in tight.report.violations} == {8}


def test_edge_passes_refuse_what_they_cannot_plan():
    walls = walls_of(box(-50, -50, 50, 50), layers=3)
    with pytest.raises(MsliceError, match=r"edge_passes = 2: must be odd"):
        compiled(walls, edge_pass_profile(2))
    with pytest.raises(MsliceError, match=r"edge_passes = 3: edge passes are planned for one robot.*use --robots 1"):
        compile_plan(walls, W, edge_pass_profile(3), robots=2)
    with pytest.raises(MsliceError, match=r"use print.overprint_length = 0"):
        compiled(walls, edge_pass_profile(3, overprint_length=5.0))
    # A 100 mm square with one corner chamfered by 0.5 mm: the chamfer's wall is shorter than the 0.75 mm its upper
    # passes would stop short of the next corner.
    chamfered = Polygon([(-50, -50), (50, -50), (50, 49.5), (49.5, 50), (-50, 50)])
    with pytest.raises(MsliceError, match=r"^layer 0 at \(49\.\d, 49\.\d\) mm: edge passes need the 0\.\d\d mm edge from "
                                          r"there to be longer than the 0\.75 mm left out"):
        compiled(walls_of(chamfered, layers=3), edge_pass_profile(3))


def test_speed_planning_survives_lengths_where_ruckig_fails():
    from mslice.motion import rest_to_rest

    # ruckig 0.19 raises on exactly this length (two of its profile shapes meet there); the retry holds every limit.
    profile = rest_to_rest(0.4 + 4e-16, 5.0, 20.0, 200.0)
    assert profile.duration == pytest.approx(0.4, abs=1e-5)
    tau = np.linspace(0.0, profile.duration, 2001)
    u, du, ddu = profile.at(tau)
    assert u[-1] == pytest.approx(0.4, abs=1e-12) and np.abs(du).max() <= 5.0 and np.abs(ddu).max() <= 20.0
    assert np.abs(profile.jerk).max() <= 200.0


def test_a_blended_print_line_goes_slowly_only_where_the_base_swings_round():
    from mslice.motion import PrintLine
    from mslice.motion.timing import Limits, move_limits, plan_profile, rest_to_rest

    # 125 mm of wall along which the arm turns 45 deg towards a corner's bisector (the sword's guard has these):
    # the base's heading turns fastest near one end, which caps the speed of the whole line at 1.6 mm/s.
    line = PrintLine(layer=1, start=np.array([0.0, 0.0]), direction=0.0, length=125.0, alpha0=math.pi / 2,
                     alpha1=math.pi / 4, reach=REACH, z=0.8, feed_per_mm=0.03, theta_hint=0.0)
    limits = Limits.from_profile(PROTOTYPE, kinematics_for(PROTOTYPE.robot))
    worst = move_limits(line, limits)
    assert worst[0] == pytest.approx(1.625, abs=0.01)
    profile = plan_profile(line, limits)
    assert profile.duration < 0.6 * rest_to_rest(line.length, *worst).duration
    tau = np.linspace(0.0, profile.duration, 20001)
    u, du, _ = profile.at(tau)
    assert u[-1] == pytest.approx(125.0) and [du[0], du[-1]] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert du.min() >= -1e-12
    assert du.max() > 5.0  # well above the worst-case cap where the heading turns slowly
    # Every limit holds along the way.
    r = line.rates(u)
    v, omega, arm = r.v * du, r.omega * du, r.phi * du
    dt = tau[1] - tau[0]
    assert np.abs(v).max() <= PROTOTYPE.robot.max_speed and np.abs(omega).max() <= PROTOTYPE.robot.max_angular_speed
    assert np.abs(arm).max() <= PROTOTYPE.robot.max_arm_rate
    assert (np.abs(v) + 80.0 * np.abs(omega)).max() <= PROTOTYPE.robot.max_wheel_speed
    assert np.abs(np.diff(v)).max() / dt <= PROTOTYPE.robot.max_accel
    assert np.abs(np.diff(omega)).max() / dt <= PROTOTYPE.robot.max_angular_accel
    assert np.abs(np.diff(v, 2)).max() / dt**2 <= PROTOTYPE.robot.max_jerk
    assert np.abs(np.diff(omega, 2)).max() / dt**2 <= PROTOTYPE.robot.max_angular_jerk


def test_a_blended_print_line_is_slowed_only_where_it_breaks_a_limit():
    from mslice.motion import PrintLine
    from mslice.motion.timing import Limits, plan_profile

    # The sword's blade edge, 441 mm along which the arm turns 45 deg to the guard's inner corner: its base and turn
    # rates stay far below their limits but for the start and stop. Slowing the whole line for those (as speed
    # planning did) printed all of it at 16 mm/s, 28.1 s; slowed where they are, it prints at the full 20 mm/s.
    line = PrintLine(layer=1, start=np.array([339.5, -38.5]), direction=math.pi, length=441.0, alpha0=math.pi / 2,
                     alpha1=3 * math.pi / 4, reach=REACH, z=0.8, feed_per_mm=0.03, theta_hint=0.0)
    limits = Limits.from_profile(PROTOTYPE, kinematics_for(PROTOTYPE.robot))
    profile = plan_profile(line, limits)
    tau = np.linspace(0.0, profile.duration, 20001)
    u, du, _ = profile.at(tau)
    assert u[-1] == pytest.approx(441.0)
    assert du.max() == pytest.approx(PROTOTYPE.print.print_speed)
    assert (du > 0.995 * PROTOTYPE.print.print_speed).mean() > 0.9
    assert profile.duration == pytest.approx(22.65, abs=0.1)  # 441 mm at 20 mm/s is 22.05 s, and the stops


def test_travel_turns_the_way_that_keeps_the_pattern_in_the_image():
    from mslice.robot import kinematics_for
    from mslice.motion import Pose, PrintSettingsForMotion, travel_moves
    from mslice.motion import Pivot
    from mslice.projector import pattern_params

    # At the top of a 0.8 m ring the base steps 9 mm inwards, to the next wall: a quarter turn either way to drive
    # the step, forwards or backwards. With a camera looking backwards, facing down puts the pattern 310 mm behind
    # the base above it, off the image.
    pattern = pattern_params(load_profile("prototype", BACK_CAMERA))
    dots = np.asarray(pattern.layout) + np.asarray(pattern.offset)[None, :]
    image = box(-1220 + 7, -910 + 7, 1220 - 7, 910 - 7)
    kin = kinematics_for(PROTOTYPE.robot)
    here, target = Pose(0.0, 599.5, math.pi, math.pi / 2, 1.4), Pose(0.0, 590.5, math.pi, math.pi / 2, 0.4)

    def highest_dot(settings):
        highest = -math.inf
        for move in travel_moves(3, here, target, None, kin, settings, retract=True):
            if isinstance(move, Pivot):
                theta = move.state(np.linspace(0.0, move.length, 50)).theta[:, None]
                highest = max(highest, float((move.base[1] + np.sin(theta) * dots[:, 0] + np.cos(theta) * dots[:, 1]).max()))
        return highest

    blind = PrintSettingsForMotion(bead_width=W, filament_area=1.0, z_hop=1.0, retract_length=1.0, arc_tolerance=0.025)
    assert highest_dot(blind) > 903.0
    assert highest_dot(dataclasses.replace(blind, image=image, pattern_dots=tuple(map(tuple, dots)))) < 640.0


def test_travel_to_the_neighbouring_wall_sidesteps_instead_of_facing_it():
    from mslice.robot import kinematics_for
    from mslice.motion import Pose, PrintSettingsForMotion, travel_moves
    from mslice.motion import Pivot
    from mslice.motion import Limits, time_moves

    # The next pass along a wall one bead further in starts 1 mm to the side of the base, at the same heading:
    # facing it takes two quarter turns.
    kin = kinematics_for(PROTOTYPE.robot)
    here, target = Pose(0.0, 599.5, math.pi, math.pi / 2, 1.4), Pose(0.0, 598.5, math.pi, math.pi / 2, 0.4)
    blind = PrintSettingsForMotion(bead_width=W, filament_area=1.0, z_hop=1.0, retract_length=1.0, arc_tolerance=0.025)
    rated = dataclasses.replace(blind, drive_speed=PROTOTYPE.robot.max_speed, turn_speed=PROTOTYPE.robot.max_angular_speed)
    limits = Limits.from_profile(PROTOTYPE, kinematics_for(PROTOTYPE.robot))
    facing, stepping = (travel_moves(3, here, target, None, kin, s, retract=True) for s in (blind, rated))
    assert sum(m.length for m in facing if isinstance(m, Pivot)) > 3.0
    assert sum(m.length for m in stepping if isinstance(m, Pivot)) < 0.2
    assert time_moves(facing, limits).duration > 60.0
    assert time_moves(stepping, limits).duration < 15.0
    end = stepping[-1].state(np.array([stepping[-1].length]))
    assert math.hypot(end.x[0], end.y[0] - 598.5) < 1e-9
    assert abs(end.theta[0] - math.pi) < 1e-9
    # Where the goal lies ahead, facing it is as quick: no sidestep.
    ahead = Pose(-300.0, 599.5, math.pi, math.pi / 2, 0.4)
    assert sum(m.length for m in travel_moves(3, here, ahead, None, kin, rated, retract=True) if isinstance(m, Pivot)) == 0.0


def test_travel_keeps_clear_of_printed_walls_and_lifts_the_nozzle():
    frame = box(-60, -40, 60, 40).difference(box(-58, -38, 58, 38))
    plan = compiled(walls_of(frame, layers=3))
    assert plan.report.ok, plan.report.violations[:3]
    traj = plan.robots[0].trajectory
    first_layer = (traj.extruding == 1) & (traj.layer == 0)
    done = traj.t[first_layer].max()
    travel = rows_of(traj, "travel") & (traj.t > done)
    assert travel.sum() > 100
    # Distance from the base centre to the first layer's nozzle path: at least base radius + clearance + half a bead.
    printed = shapely.multipoints(np.column_stack([traj.nozzle_x[first_layer], traj.nozzle_y[first_layer]]))
    d = shapely.distance(shapely.points(traj.x[travel], traj.y[travel]), printed)
    assert d.min() >= KEEP - 0.01
    # Every travel sample has the nozzle above the highest layer printed before it.
    top = np.maximum.accumulate(np.where(traj.extruding == 1, traj.z, 0.0))
    assert (traj.z[travel] > top[travel]).all()


def test_the_checker_catches_planted_violations(square_plan):
    from mslice.check import check_plan

    traj = square_plan.robots[0].trajectory
    walls = walls_of(box(-50, -50, 50, 50), layers=2)
    params = square_plan.params
    printing = np.flatnonzero(traj.extruding == 1)
    i = printing[len(printing) // 2]

    def planted(**changes):
        fields = {f.name: getattr(traj, f.name).copy() for f in dataclasses.fields(traj)}
        for name, edit in changes.items():
            edit(fields[name])
        return dataclasses.replace(traj, **fields)

    def shift(delta, rows):
        def edit(column):
            column[rows] += delta
        return edit

    def failing(trajectory):
        return {v.invariant for v in check_plan([trajectory], walls, params).violations}

    assert failing(traj) == set()
    # 1: the whole robot 0.3 mm off the path while printing.
    assert 1 in failing(planted(x=shift(0.3, i), nozzle_x=shift(0.3, i)))
    # 2: the base pushed into the printed wall (late in the print, when walls exist).
    late, early = printing[-10], printing[10]
    dx, dy = traj.nozzle_x[early] + 50.0 - traj.x[late], traj.nozzle_y[early] - traj.y[late]
    assert 2 in failing(planted(x=shift(dx, late), y=shift(dy, late), nozzle_x=shift(dx, late), nozzle_y=shift(dy, late)))
    # 3: a speed above the limit.
    assert 3 in failing(planted(v=shift(10.0, i)))
    # 4: the base stepping sideways (the nozzle with it, so that only the base's motion is wrong).
    side = np.array([-math.sin(traj.theta[i]), math.cos(traj.theta[i])]) * 0.5
    assert 4 in failing(planted(x=shift(side[0], slice(i, None)), y=shift(side[1], slice(i, None)),
                                nozzle_x=shift(side[0], slice(i, None)), nozzle_y=shift(side[1], slice(i, None))))
    # 5: extra filament on some samples.
    assert 5 in failing(planted(feed=shift(1.0, printing[100:110])))
    # 8: the nozzle lowered into the walls while travelling over them (second layer, after the first).
    travel = np.flatnonzero(rows_of(traj, "travel") & (traj.t > traj.t[printing[len(printing) // 2 + 5]]))
    over = [k for k in travel if np.min(np.hypot(traj.nozzle_x[printing] - traj.nozzle_x[k],
                                                  traj.nozzle_y[printing] - traj.nozzle_y[k])) < 0.3]
    assume_over = over[:1] or [int(printing[-1])]
    assert 8 in failing(planted(z=shift(-traj.z[assume_over[0]], assume_over[0])))


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(star_parts(100.0, 250.0))
def test_random_parts_compile_to_a_clean_plan_or_a_clear_refusal(part):
    assume(part.is_valid)
    fast = dataclasses.replace(PROTOTYPE, robot=dataclasses.replace(PROTOTYPE.robot, sample_rate=10.0))
    try:
        plan = compile_plan(walls_of(part), W, fast, homes=((-700.0, -450.0, math.pi),))
    except MsliceError as exc:
        reasons = ("too sharp from that side", "no free path", "keeps the base clear", "outside phi_min..phi_max")
        assert any(reason in str(exc) for reason in reasons), str(exc)
        assert str(exc).startswith("layer ")
        return
    # Where no way of driving keeps every pattern dot off the walls and in sight, the checker refuses the plan by
    # invariant 9 alone, naming the frame and the dot; every other invariant holds.
    assert set(plan.report.counts) <= {9}, plan.report.violations[:3]
    assert all("frame " in v.detail and " dot " in v.detail for v in plan.report.violations)


def test_a_round_wall_is_printed_as_arcs_without_stopping_at_every_vertex():
    disc = shapely.Point(0, 0).buffer(150, quad_segs=64)
    walls = walls_of(disc, layers=2)
    assert len(walls[0].loops[0].points) > 200
    plan = compiled(walls)
    assert plan.report.ok, plan.report.violations[:3]
    moves = [m for m in plan.robots[0].timed.moves if m.layer == 0 and m.extruding]
    # Fitted arcs of at most 270 degrees: two or three moves cover the whole loop.
    assert 2 <= len(moves) <= 4
    traj = plan.robots[0].trajectory
    printing = traj.extruding == 1
    # On an arc the base drives a concentric circle (radius 149.5 + reach) at one steady turn rate.
    r = np.hypot(traj.x[printing], traj.y[printing])
    assert r == pytest.approx(np.full(printing.sum(), 149.5 + REACH), abs=0.05)


def test_a_point_on_the_chord_does_not_break_an_arc():
    from mslice.robot import kinematics_for
    from mslice.motion import PrintSettingsForMotion, loop_moves
    from mslice.motion import PrintArc
    from mslice.motion import Path

    # A round wall's quarter, its vertices 5 mm apart, with a seam point put on one of its chords (as the slicer
    # places seams): the arm need not stop there, the quarter is one fitted arc.
    psi = np.linspace(0.5 * math.pi, 0.0, 126)
    points = 400.0 * np.column_stack([np.cos(psi), np.sin(psi)])
    on_chord = 0.4 * points[60] + 0.6 * points[61]
    points = np.vstack([points[:61], on_chord, points[61:]])
    loop = walls_of(shapely.Point(0, 0).buffer(400.0, quad_segs=64))[0].loops[0]
    settings = PrintSettingsForMotion(bead_width=W, filament_area=1.0, z_hop=1.0, retract_length=1.0,
                                      arc_tolerance=0.025)
    moves = loop_moves(Path(0, loop, points, False, 1.0), 0.4, 0.4, kinematics_for(PROTOTYPE.robot), settings,
                       -0.5 * math.pi, 0.5 * math.pi)
    printing = [m for m in moves if m.extruding]
    assert len(moves) == len(printing) == 1 and isinstance(moves[0], PrintArc)
    assert printing[0].length == pytest.approx(400.0 * 0.5 * math.pi, rel=1e-3)


def gcode_arcs(text):
    """(start, centre, end, counterclockwise) of every G2/G3 line, and the filament of all printing lines."""
    import re

    here, arcs, extruded = None, [], 0.0
    for line in text.splitlines():
        m = re.match(r"G([0-3]) X([-\d.]+) Y([-\d.]+)(?: Z[-\d.]+)?(?: I([-\d.]+) J([-\d.]+))?(?: E([-\d.]+))?", line)
        if not m:
            continue
        end = np.array([float(m.group(2)), float(m.group(3))])
        if m.group(1) in "23":
            arcs.append((here, here + [float(m.group(4)), float(m.group(5))], end, m.group(1) == "3"))
        extruded += float(m.group(6) or 0.0)
        here = end
    return arcs, extruded


def test_robot_gcode_writes_curved_printing_as_arcs(fixed_arm_plan):
    from mslice.io.formats.gcode import robot_gcode

    disc = shapely.Point(0, 0).buffer(150, quad_segs=64)
    plan = compiled(walls_of(disc, layers=1))
    arcs, extruded = gcode_arcs(robot_gcode(plan.robots[0], PROTOTYPE, source_name="disc"))
    # The round wall: arcs about the disc's centre of radius 149.5, start and end on the circle.
    assert len(arcs) >= 2
    for start, centre, end, _ in arcs:
        assert centre == pytest.approx([0.0, 0.0], abs=2e-3)
        assert [np.linalg.norm(start - centre), np.linalg.norm(end - centre)] == pytest.approx([149.5, 149.5], abs=5e-3)
    assert extruded == pytest.approx(total_filament([plan.robots[0].trajectory]), rel=1e-3)
    # The fixed-arm sweep: a clockwise or counterclockwise arc about where the base pivots.
    walls, plan = fixed_arm_plan
    arcs, _ = gcode_arcs(robot_gcode(plan.robots[0], FIXED_ARM, source_name="l"))
    assert len(arcs) == 2
    for start, centre, end, counterclockwise in arcs:
        assert centre == pytest.approx([199.5, 199.5], abs=1e-3)
        assert start == pytest.approx([199.5, -0.5], abs=1e-3) and end == pytest.approx([-0.5, 199.5], abs=1e-3)
        assert not counterclockwise  # the outer loop runs counterclockwise, so its inner corner turns clockwise


def test_corner_overprint_passes_are_declared_and_skip_marked_points():
    walls = walls_of(box(-50, -50, 50, 50))
    settings = dataclasses.replace(PROTOTYPE.print, overprint_length=10.0, overprint_flow=0.5, overprint_passes=2,
                                   overprint_skip=((49.5, 49.5),))
    profile = dataclasses.replace(PROTOTYPE, print=settings)
    plan = compiled(walls, profile)
    assert plan.report.ok, plan.report.violations[:3]
    robot = plan.robots[0]
    passes = [m for m in robot.timed.moves if m.kind == MoveKind.OVERPRINT]
    # Four corners, one marked as a point: three corners, two back-and-forth passes of 10 mm each.
    assert len(passes) == 3 * 2 * 2
    assert sum(m.length for m in passes) == pytest.approx(3 * 2 * 2 * 10.0)
    traj = robot.trajectory
    over = rows_of(traj, "overprint")
    assert (traj.v[over] < -1e-6).any() and (traj.v[over] > 1e-6).any()  # the base backs up and comes forward
    bead = (W - 0.4) * 0.4 + math.pi * 0.04
    filament = math.pi * 1.75**2 / 4
    assert total_filament([traj], motion=MoveKind.OVERPRINT) == pytest.approx(120.0 * 0.5 * bead / filament, rel=1e-3)
    assert total_filament([traj]) == pytest.approx(design_filament(walls, W, 1.75), rel=1e-3)


def test_a_part_whose_lower_layers_block_the_base_is_refused_with_where():
    # A cone 240 mm across: near its tip the base would have to stand on the walls of lower layers.
    layers = []
    for i in range(40):
        radius = 120.0 - 3.0 * i
        layers.append(Layer(index=i, z=0.4 * (i + 1), height=0.4, outline=MultiPolygon([shapely.Point(0, 0).buffer(radius, quad_segs=16)])))
    walls, _ = plan_walls(layers, bead_width=W, walls=1, seam="rear")
    with pytest.raises(MsliceError, match=r"^layer \d+ at \(-?\d+\.\d, -?\d+\.\d\) mm: no arm direction keeps the base clear"):
        compiled(walls)


def test_pressure_advance_leads_the_feed_and_keeps_the_total():
    walls = walls_of(box(-50, -50, 50, 50))
    plain = compiled(walls)
    ahead = compiled(walls, dataclasses.replace(PROTOTYPE, print=dataclasses.replace(PROTOTYPE.print, pressure_advance=0.2)))
    assert ahead.report.ok, ahead.report.violations[:3]
    a, b = plain.robots[0].trajectory, ahead.robots[0].trajectory
    assert np.array_equal(a.t, b.t)
    printing = a.extruding == 1
    # While speeding up the feed runs ahead of the plain one, while slowing down behind it.
    accelerating = printing & (np.gradient(a.v, a.t) > 1.0)
    braking = printing & (np.gradient(a.v, a.t) < -1.0)
    assert (b.feed[accelerating] > a.feed[accelerating]).all()
    assert (b.feed[braking] < a.feed[braking]).all()
    assert total_filament([b]) == pytest.approx(total_filament([a]), rel=1e-3)


def _driving(x0, x1, y, theta, seconds=20.0, dt=0.02):
    """A synthetic schedule: a robot driving straight from x0 to x1 at height y, arm across its heading."""
    from mslice.motion import Trajectory

    t = np.arange(0.0, seconds + dt / 2, dt)
    n = len(t)
    x = np.linspace(x0, x1, n)
    phi = np.full(n, math.pi / 2)
    nozzle = np.column_stack([x + REACH * np.cos(theta + phi), y + REACH * np.sin(theta + phi)])
    zeros = np.zeros(n)
    return Trajectory(t=t, x=x, y=np.full(n, y), theta=np.full(n, theta), v=np.full(n, (x1 - x0) / seconds), v_side=zeros, omega=zeros,
                      phi=phi, z=np.full(n, 5.0), nozzle_x=nozzle[:, 0], nozzle_y=nozzle[:, 1], feed=zeros,
                      extruding=np.zeros(n, dtype=np.int8), layer=np.full(n, -1), motion=np.full(n, MoveKind.TRAVEL, dtype=np.int8),
                      move=np.zeros(n, dtype=np.int64))


def test_the_checker_finds_robots_that_come_too_close():
    from mslice.check import check_plan
    from mslice.check import check_params

    params = check_params(PROTOTYPE, W)
    walls = walls_of(box(-50, -50, 50, 50))
    # Head-on along y = -600: the bases (radius 105) meet, 50 mm safety; arms point away (+y for the first, -y for the other).
    one, other = _driving(-600.0, 0.0, -600.0, 0.0), _driving(600.0, 0.0, -600.0, math.pi)
    found = [v for v in check_plan([one, other], walls, params).violations if v.invariant == 6]
    assert found
    # Centres approach at 60 mm/s from 1200 mm apart; trouble starts when they are 2 * 105 + 50 = 260 mm apart.
    assert found[0].t == pytest.approx((1200 - 260) / 60.0, abs=0.05)
    assert "robots 1 and 2 closer than the safety distance" in str(found[0])
    # The same drive 700 mm apart sideways, arms pointing away from each other: no trouble.
    far = _driving(600.0, 0.0, 100.0, math.pi)
    assert not [v for v in check_plan([one, far], walls, params).violations if v.invariant == 6]


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_an_open_path_ends_with_the_arm_turned_and_the_heading_steady(side):
    from mslice.robot import kinematics_for
    from mslice.motion import EXIT_TURN, PrintSettingsForMotion, loop_moves
    from mslice.motion import Path

    # A pass ending on a 30 mm stretch of wall (a sword's pommel face): the arm turns by EXIT_TURN there, the way
    # that lets the base run ahead; turned the other way the base all but stops and its heading swings round.
    kin = kinematics_for(PROTOTYPE.robot)
    loop = walls_of(box(0, 0, 30, 30))[0].loops[0]
    points = np.array([[0.0, 0.0], [30.0, 0.0]])
    settings = PrintSettingsForMotion(bead_width=W, filament_area=1.0, z_hop=1.0, retract_length=1.0,
                                      arc_tolerance=0.025)
    moves = loop_moves(Path(0, loop, points, False, side), 0.4, 0.4, kin, settings, 0.0, side * 0.5 * math.pi)
    printing = [m for m in moves if m.extruding]
    end = printing[-1].state(np.linspace(0.0, printing[-1].length, 101))
    assert np.ptp(end.theta) < EXIT_TURN
    # The base ends reach * (1 - cos EXIT_TURN) nearer the wall than at a right angle.
    assert abs(end.y[-1]) == pytest.approx(kin.reach * math.cos(EXIT_TURN), abs=1e-6)
    assert abs(end.x[-1] - 30.0) == pytest.approx(kin.reach * math.sin(EXIT_TURN), abs=1e-6)


def test_a_moves_profile_key_holds_every_field_but_its_layer_and_height():
    """The key the speed profiles are cached by is derived from the move whole: any other field changed, another
    key; on another layer at another height, the same (but for the first layer, whose print speed is its own)."""
    import dataclasses

    from mslice.motion import PrintLine, profile_key
    from mslice.motion.move import on_layer

    line = PrintLine(3, np.array([0.0, 0.0]), 0.0, 50.0, 1.5, 1.7, 200.0, 1.2, 0.03, 0.0)
    assert profile_key(on_layer(line, 7, 2.0)) == profile_key(line)
    assert profile_key(on_layer(line, 0, -1.0)) != profile_key(line)
    changed = {"start": np.array([0.0, 1.0]), "direction": 0.1, "length": 40.0, "alpha0": 1.4, "alpha1": 1.6,
               "reach": 190.0, "feed_per_mm": 0.04, "theta_hint": 0.2, "extruding": False}
    assert {f.name for f in dataclasses.fields(line)} - set(changed) == {"layer", "z", "kind", "_grid"}
    for name, value in changed.items():
        assert profile_key(dataclasses.replace(line, **{name: value})) != profile_key(line), name


def test_a_leg_past_a_notch_in_the_floor_is_driven_the_way_that_keeps_the_pattern_on_the_image():
    from mslice.geometry import frame_to_floor
    from mslice.motion.move import Pose
    from mslice.motion.path import PrintSettingsForMotion
    from mslice.motion.travel import states_along, travel_moves

    # The pattern 310 mm to the base's right; a notch 200 mm wide reaches to 200 mm south of a leg driven east
    # (a floor of two projectors, one shorter). Forwards, the pattern would cross the notch, though both ends of
    # the leg see it on the image; backwards (the base facing west) it passes north of the leg.
    dots = ((0.0, -310.0), (30.0, -310.0), (-30.0, -310.0))
    image = box(-1000.0, -1000.0, 1000.0, 1000.0).difference(box(-100.0, -1000.0, 100.0, -200.0))
    settings = PrintSettingsForMotion(bead_width=W, filament_area=1.0, z_hop=1.0, retract_length=1.0,
                                      arc_tolerance=0.025, image=image, pattern_dots=dots)
    kin = kinematics_for(PROTOTYPE.robot)
    moves = travel_moves(0, Pose(-500.0, 0.0, 0.0, 0.5 * math.pi, 0.4), Pose(500.0, 0.0, 0.0, 0.5 * math.pi, 0.4),
                         None, kin, settings, retract=False)
    drives = [m for m in moves if m.kind == MoveKind.TRAVEL and m.unit == "mm" and m.length > 1.0]
    assert len(drives) == 1 and drives[0].length == pytest.approx(1000.0)
    assert np.allclose(np.cos(drives[0].state(np.array([0.0, 500.0])).theta), -1.0)
    for move in moves:
        state = states_along(move)
        floor = frame_to_floor(state.x, state.y, state.theta, np.array(dots)).reshape(-1, 2)
        assert shapely.contains_xy(image, floor[:, 0], floor[:, 1]).all(), move
