"""Invariant 9: every pattern dot seen by its robot's camera. Planted faults must be caught, named by frame, robot
and dot; the planner keeps real plans clean."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import shutil

import numpy as np
import shapely
import pytest
from click.testing import CliRunner
from hypothesis import assume, given, settings, strategies as st

from mslice.check.checker import check_plan
from mslice.check.material import printed_material
from mslice.check.report import Collector, check_params
from mslice.check.visibility import check_visibility
from mslice.cli import main
from mslice.io.readback import read_plan
from mslice.motion.move import MoveKind
from mslice.motion.timing import Trajectory
from mslice.profile import load_profile
from mslice.projector.pattern import pattern_params, pattern_track
from mslice.robot.kinematics import kinematics_for


def _dots(lines):
    """The dot numbers violations name."""
    return {int(re.search(r"at frame \d+ dot (\d+)", line).group(1)) for line in lines}


def _check(job):
    return CliRunner().invoke(main, ["check", str(job), "-q"])


def test_the_tiny_plan_is_clean_and_a_camera_turned_a_quarter_round_sees_no_dot(tiny_plan, tmp_path):
    assert _check(tiny_plan).exit_code == 0
    job = tmp_path / "turned.job"
    shutil.copytree(tiny_plan, job)
    doc = json.loads((job / "job.json").read_text())
    doc["profile"]["camera"]["mount_angles"][0] = 0.0
    (job / "job.json").write_text(json.dumps(doc))
    result = _check(job)
    assert result.exit_code == 1
    lines = [line for line in result.output.splitlines() if line.startswith("invariant 9")]
    # The camera looks ahead instead of to the right: all five dots of robot 1's pattern are out of the image from
    # frame 0.
    assert len(lines) == 5
    assert all("robot 1 at t = 0.00 s" in line and "at frame 0 dot" in line and "is not in its camera's image" in line
               for line in lines)
    assert _dots(lines) == {0, 1, 2, 3, 4}


def test_a_pattern_moved_under_a_wall_is_caught_at_that_frame(tiny_plan):
    stored = read_plan(tiny_plan)
    track = stored.tracks[0]
    pattern = pattern_params(stored.profile)
    # Late in the print (the first layer is down): put the pattern's centre dot on the box's wall at (30, 0).
    frame = int(0.9 * len(track.t))
    heading = float(track.theta[frame])
    x, y = track.x.copy(), track.y.copy()
    x[frame], y[frame] = 30.0, 0.0
    moved = dataclasses.replace(track, x=x, y=y)
    report = check_plan(stored.trajectories, stored.walls, stored.params(), [moved], pattern)
    on_wall = [v for v in report.violations if v.invariant == 9 and "falls on printed material" in v.detail]
    assert on_wall, [str(v) for v in report.violations]
    assert all(v.robot.number == 1 and f"at frame {frame} " in v.detail for v in on_wall)
    # The dot at the pattern's centre (dot 0) lands on the bead, 0.5 mm wide: it overlaps by its radius, 6 mm,
    # plus half the bead.
    centre = [v for v in on_wall if " dot 0 " in v.detail]
    assert centre and centre[0].amount == pytest.approx(6.0 + 0.5, abs=0.6)
    assert abs(heading) < 10 * math.pi
    # The robot was on its way home then, and the message says so; moved while it lays the second layer, the
    # message names that layer.
    assert centre[0].layer == -1 and f"t = {centre[0].t:.2f} s while parking, (30.0, 0.0) mm" in str(centre[0])
    traj = stored.trajectories[0]
    laying = np.flatnonzero((traj.layer == 1) & (traj.extruding == 1))
    frame = int(np.searchsorted(track.t, traj.t[laying[len(laying) // 2]]))
    x, y = track.x.copy(), track.y.copy()
    x[frame], y[frame] = 30.0, 0.0
    report = check_plan(stored.trajectories, stored.walls, stored.params(), [dataclasses.replace(track, x=x, y=y)],
                        pattern)
    centre = [v for v in report.violations if v.invariant == 9 and f"at frame {frame} dot 0 " in v.detail]
    assert centre and centre[0].layer == 1 and " s in layer 1, (30.0, 0.0) mm: " in str(centre[0])


def _standing(x, y, theta, phi, seconds=2.0, rate=10.0):
    n = int(seconds * rate) + 1
    kin = kinematics_for(load_profile("prototype").robot)
    nozzle = kin.nozzle([x], [y], [theta], [phi])[0]
    full = lambda value: np.full(n, float(value))  # noqa: E731
    return Trajectory(t=np.arange(n) / rate, x=full(x), y=full(y), theta=full(theta), v=full(0), v_side=full(0), omega=full(0),
                      phi=full(phi), z=full(5.0), nozzle_x=full(nozzle[0]), nozzle_y=full(nozzle[1]), feed=full(0),
                      extruding=np.zeros(n, dtype=np.int8), layer=np.full(n, -1), motion=np.full(n, int(MoveKind.WAIT),
                      dtype=np.int8), move=np.zeros(n, dtype=np.int64))


def _visibility(trajectories, settings=None):
    profile = load_profile("prototype", {"projector.frame_rate": 5.0, **(settings or {})})
    pattern = pattern_params(profile)
    tracks = [pattern_track(t, pattern.homography, pattern.offset, 5.0, 2.0) for t in trajectories]
    params = check_params(profile, 1.0)
    out = Collector()
    check_visibility(out, trajectories, tracks, params.kinematics, pattern, params.sight, printed_material(trajectories))
    return out


def test_another_robots_arm_across_the_line_of_sight_is_caught():
    alone = _visibility([_standing(-600.0, 0.0, -math.pi / 2, math.pi), _standing(600.0, 0.0, -math.pi / 2, math.pi)])
    assert alone.violations == []
    # Robot 1 faces -y, its camera at x = -700 looking at its dots at x = -870 and -910, y = -80 to 40. Robot 2
    # stands beside them facing -x, its arm reaching across (to -y), low, between the camera and the dots.
    out = _visibility([_standing(-600.0, 0.0, -math.pi / 2, math.pi), _standing(-870.0, 230.0, math.pi, math.pi / 2)])
    hidden = [v for v in out.violations if "hidden from its camera by robot 2's arm" in v.detail]
    assert hidden, [str(v) for v in out.violations]
    assert all(v.robot.number == 1 and "at frame 0 " in v.detail for v in hidden)
    # Only the dots whose lines of sight pass under the arm (those at y > 10 mm where they cross it): dot 4, at
    # (-910, 40), whose line of sight crosses the arm's strip 39 mm up, under its top at 65 mm.
    assert _dots(v.detail for v in hidden) == {4}
    # Every frame of the two seconds at 5 Hz.
    assert out.counts[9] == 11
    # The line of sight passes 20 mm inside the strip's edge where it crosses it.
    assert hidden[0].amount == pytest.approx(20.0, abs=0.5) and hidden[0].unit == "mm"


def test_the_robots_own_body_hides_a_dot_from_a_camera_mounted_behind_it():
    """A camera behind the body, 120 mm up, aimed at the pattern: the line of sight to dot 2, at (80, -310) mm,
    passes 37200 / |(200, -310)| = 100.84 mm from the base's centre, 4.16 mm inside its 105 mm disc, all of it below
    the body's top."""
    behind = {"camera.mount": [-120.0, 0.0, 120.0], "camera.mount_angles": [-1.094, 0.331, 0.0]}
    out = _visibility([_standing(0.0, 0.0, 0.0, math.pi / 2)], behind)
    own = [v for v in out.violations if "by its own robot's base" in v.detail]
    assert _dots(v.detail for v in own) == {2}
    assert own[0].amount == pytest.approx(105.0 - 37200.0 / math.hypot(200.0, 310.0), abs=1e-9)
    assert out.counts[9] == 11


def _bead(x0, x1, y, z, seconds=0.5, rate=10.0, after=2.0):
    """A robot far off that prints a straight bead from (x0, y) to (x1, y) at height z, then stands."""
    n = int(seconds * rate) + 1
    m = n + int(after * rate)
    x = np.concatenate([np.linspace(x0, x1, n), np.full(m - n, x1)])
    full = lambda value: np.full(m, float(value))  # noqa: E731
    extruding = (np.arange(m) < n).astype(np.int8)
    return Trajectory(t=np.arange(m) / rate, x=full(900), y=full(700), theta=full(0), v=full(0), v_side=full(0), omega=full(0),
                      phi=full(0), z=full(z), nozzle_x=x, nozzle_y=full(y), feed=full(0), extruding=extruding,
                      layer=np.zeros(m, dtype=np.int64), motion=np.full(m, int(MoveKind.PRINT), dtype=np.int8),
                      move=np.zeros(m, dtype=np.int64))


def test_a_bead_narrower_than_any_sampling_hides_the_dot_beyond_it(monkeypatch):
    """Robot 1's camera at (0, -100) mm, 205 mm up, sees dot 3 at (0, -270) over a 1 mm bead 10 mm high across
    the line 7.5 mm short of the dot, where the line is 205 * 7.5 / 170 = 9.04 mm up: hidden, from the frame after
    the bead's stretch across the line (printed from 0.2 to 0.3 s) is down, at every 5 Hz frame: 0.4 s to 2.4 s,
    11 frames. The line is under 10 mm for its last 8.3 mm, so points 2 mm apart along it would step over the bead."""
    from mslice.check import visibility

    robots = [_standing(0.0, 0.0, 0.0, math.pi / 2, seconds=2.5), _bead(-50.0, 50.0, -262.5, 10.0)]
    out = _visibility(robots)
    hidden = [v for v in out.violations if v.robot.number == 1 and "printed material" in v.detail]
    assert [(_dots([v.detail]), v.t, v.amount) for v in hidden] == [({3}, pytest.approx(0.4), pytest.approx(0.5))]
    mine = {(v.robot, v.detail, v.t, v.amount) for v in out.violations}
    monkeypatch.setattr(visibility, "FRAMES", 3)
    again = _visibility(robots)
    assert {(v.robot, v.detail, v.t, v.amount) for v in again.violations} == mine
    assert again.counts == out.counts
    # A bead 8 mm high there is under the line (9.04 mm): nothing hidden.
    low = _visibility([robots[0], _bead(-50.0, 50.0, -262.5, 8.0)])
    assert not [v for v in low.violations if v.robot.number == 1 and "printed material" in v.detail]


def test_the_own_arm_swung_to_the_camera_side_hides_the_pattern():
    out = _visibility([_standing(0.0, 0.0, 0.0, -math.pi / 2)])
    hidden = [v for v in out.violations if "by its own robot's arm" in v.detail]
    # The arm reaches 200 mm straight to the right (its strip 20 mm further), from the nozzle 5 mm up to 65 mm: the
    # line of sight from the camera 205 mm up at y = -100 to the dot at (0, -270) passes under 65 mm there (60 mm at
    # y = -220); those to the dots 310 mm out pass over it (88 mm and more).
    assert _dots(v.detail for v in hidden) == {3}


@given(st.tuples(st.floats(-150, 150), st.floats(-150, 150)),
       st.lists(st.tuples(st.floats(-400, 400), st.floats(-400, 400)), min_size=1, max_size=6),
       st.floats(5.0, 60.0))
@settings(max_examples=40, deadline=None)
def test_the_arms_hiding_angles_are_looked_up_as_the_strip_test_says(camera_at, dots, width):
    """arm_in_sight looks the arm angles up in arcs worked out once per geometry: the count is the plain test's,
    whether the strip from the joint comes within half its width of each line of sight, at every angle."""
    from mslice.geometry import segment_segment
    from mslice.motion.travel import arm_in_sight

    kin = dataclasses.replace(kinematics_for(load_profile("prototype").robot), arm_width=width)
    phi = np.random.default_rng(7).uniform(-7.0, 7.0, 3000)
    dots = np.array(dots)
    n, k = len(phi), len(dots)
    joint = np.tile(np.asarray(kin.pivot, dtype=float), (n * k, 1))
    tip = joint + kin.reach * np.repeat(np.column_stack([np.cos(phi), np.sin(phi)]), k, axis=0)
    gap = segment_segment(joint, tip, np.tile(np.array(camera_at), (n * k, 1)), np.tile(dots, (n, 1)))
    near_edge = np.abs(gap - 0.5 * width) < 1e-6
    plain = (gap < 0.5 * width).reshape(n, k)
    assume(not near_edge.any())
    assert arm_in_sight(kin, phi, camera_at, dots) == int(plain.sum())
    assert [arm_in_sight(kin, phi[i:i + 1], camera_at, dots) for i in range(50)] == plain[:50].sum(axis=1).tolist()


@given(st.integers(0, 2**32 - 1), st.floats(0.5, 150.0))
@settings(max_examples=40, deadline=None)
def test_the_footprint_never_clears_a_point_that_printed_material_is_near(seed, distance):
    """The clearance checks first rule out points by the footprint in plan and its distance field: no point within
    ``distance`` of any printed piece may be ruled out, however the walls wind and stack."""
    from mslice.check.material import maybe_within

    rng = np.random.default_rng(seed)
    n = 400
    angle = np.cumsum(rng.normal(0.0, 0.3, n))
    step = rng.uniform(0.05, 3.0)
    nozzle = np.cumsum(step * np.column_stack([np.cos(angle), np.sin(angle)]), axis=0) + rng.uniform(-500, 500, 2)
    extruding = (rng.random(n) < 0.8).astype(np.int8)
    zeros = np.zeros(n)
    traj = Trajectory(t=np.arange(n) * 0.1, x=zeros, y=zeros, theta=zeros, v=zeros, v_side=zeros, omega=zeros, phi=zeros,
                      z=np.repeat(np.arange(4) * 0.4, n // 4), nozzle_x=nozzle[:, 0], nozzle_y=nozzle[:, 1], feed=zeros,
                      extruding=extruding, layer=np.zeros(n, dtype=np.int64), motion=np.zeros(n, dtype=np.int8),
                      move=np.zeros(n, dtype=np.int64))
    material = printed_material([traj])
    assume(len(material.pieces))
    points = nozzle[rng.integers(0, n, 300)] + rng.normal(0.0, distance, (300, 2))
    exact = np.array([float(shapely.distance(shapely.Point(p), shapely.MultiLineString(
        [g.coords for g in material.pieces if g.geom_type == "LineString"]))) for p in points])
    kept = maybe_within(material, points[:, 0], points[:, 1], distance)
    assert kept[exact <= distance].all()
    # And it rules out points far from everything.
    assert not kept[exact > distance + 2 * material.footprint_slack + 1e-9].any()


def test_the_checkers_parts_are_named_in_one_table():
    """Every part the checker runs is in its table; a name that is not (a typo) is an error, never a silent run of
    another part."""
    from mslice.check import checker

    assert [name for name, _ in checker.parts(3)] == ["visibility", "patterns", "robot", "robot", "robot", "total",
                                                      "separation", "material", "lag"]
    assert {name for name, _ in checker.parts(3)} == set(checker.PARTS)
    with pytest.raises(KeyError):
        checker._part(None, ("visibilty", None))


def test_a_try_is_dropped_at_the_pattern_s_first_failure_and_a_passing_plan_is_checked_whole(tiny_plan):
    """The placement search keeps or drops a try: with verdict_only the visibility part stops at the first frames
    that fail (the report says it is partial), and with pattern_first the pattern's parts run first and the rest
    not at all where they fail; a plan that passes is checked whole, the same report as without."""
    stored = read_plan(tiny_plan)
    pattern = pattern_params(stored.profile)
    clean = check_plan(stored.trajectories, stored.walls, stored.params(), stored.tracks, pattern)
    judged = check_plan(stored.trajectories, stored.walls, stored.params(), stored.tracks, pattern, verdict_only=True,
                        pattern_first=True)
    assert clean.ok and judged.ok and not judged.partial and judged.samples == clean.samples
    track = stored.tracks[0]
    frame = int(0.9 * len(track.t))
    x, y = track.x.copy(), track.y.copy()
    x[frame], y[frame] = 30.0, 0.0
    moved = dataclasses.replace(track, x=x, y=y)
    # A second fault the pattern's parts do not look at: the schedule claims a base speed over max_speed.
    fast = dataclasses.replace(stored.trajectories[0], v=stored.trajectories[0].v + 100.0)
    whole = check_plan([fast], stored.walls, stored.params(), [moved], pattern)
    verdict = check_plan([fast], stored.walls, stored.params(), [moved], pattern, verdict_only=True)
    first = check_plan([fast], stored.walls, stored.params(), [moved], pattern, verdict_only=True, pattern_first=True)
    # The moved track also leaves the pose the schedule gives (invariant 7): both of the pattern's parts found it.
    assert set(whole.counts) == {3, 7, 9} and not whole.partial
    assert set(verdict.counts) == {3, 7, 9} and verdict.partial
    assert first.partial and set(first.counts) == {7, 9}
    assert [str(v) for v in first.violations] == [str(v) for v in whole.violations if v.invariant != 3]


@given(st.floats(0.0, 2 * math.pi), st.tuples(st.floats(-1500, 1500), st.floats(-1500, 1500)), st.floats(1.0, 300.0))
@settings(max_examples=30, deadline=None)
def test_an_arm_in_line_with_the_camera_and_a_dot_beyond_them_hides_nothing(heading, base, gap):
    """With the arm straight out to the left (phi = pi / 2), the camera on the right and the pattern's middle dot
    on the robot's y axis, the arm and the line of sight lie on one line, apart: their round-off sides once made
    segment_segment call them crossed (a dot hidden by its own arm, 20 mm, at one frame of an L's plan). Every
    heading of many robots at once: the distance is the gap between their ends."""
    from mslice.geometry import segment_segment

    n = 2000
    theta = heading + np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    right = np.column_stack([np.sin(theta), -np.cos(theta)])
    centre = np.asarray(base)
    nozzle, joint = centre - 200.0 * right, np.tile(centre, (n, 1))
    camera = centre + gap * right
    dot = centre + (gap + 210.0) * right
    assert segment_segment(camera, dot, joint, nozzle) == pytest.approx(np.full(n, gap), abs=1e-6)
