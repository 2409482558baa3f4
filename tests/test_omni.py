"""The holonomic robot kind (``robot.kind = "omni"``): its wheels, its moves, and what it buys a plan over the
differential drive on the same walls, checked by the same checker."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings, strategies as st
from shapely.geometry import MultiPolygon, Polygon, box

from mslice.check import check_params
from mslice.check.checker import check_calibration_run
from mslice.motion import MoveKind, Trajectory
from mslice.plan import compile_plan
from mslice.profile import load_profile
from mslice.robot import kinematics_for
from mslice.slicing import Layer, plan_walls

from conftest import invoke

OMNI = load_profile("omni")
DIFF = load_profile("prototype")
W = DIFF.print.bead_width
KIN = kinematics_for(OMNI.robot)


def walls_of(shape, layers=1):
    stack = [Layer(index=i, z=0.4 * (i + 1), height=0.4, outline=MultiPolygon([shape])) for i in range(layers)]
    return plan_walls(stack, bead_width=W, walls=1, seam="rear")[0]


def l_shape() -> Polygon:
    return Polygon([(0, 0), (300, 0), (300, 120), (120, 120), (120, 300), (0, 300)])


def test_the_four_mecanum_wheels_drive_as_the_textbook_says():
    # Lever (l_x + l_y) = (160 + 160) / 2 mm: forward moves every wheel alike, sideways the diagonals against
    # each other, turning the left side against the right.
    speeds = lambda v, side, omega: [a * v + b * side + c * omega for a, b, c in KIN.drives]  # noqa: E731
    assert speeds(10, 0, 0) == [10, 10, 10, 10]
    assert speeds(0, 10, 0) == [-10, 10, 10, -10]
    assert speeds(0, 0, 0.1) == pytest.approx([-16, 16, -16, 16])
    assert kinematics_for(DIFF.robot).drives == ((1.0, 0.0, -80.0), (1.0, 0.0, 80.0))


@settings(max_examples=40, deadline=None)
@given(direction=st.floats(-math.pi, math.pi), alpha0=st.floats(-3.0, 3.0), blend=st.floats(-1.0, 1.0),
       length=st.floats(5.0, 400.0), at=st.floats(0.05, 0.95))
def test_a_held_line_moves_as_its_rates_say(direction, alpha0, blend, length, at):
    """The base's velocity over the floor, seen from its heading, is (v, v_side); the heading turns at omega and the
    arm's angle stays put: central differences of the states agree with the rates."""
    line = KIN.line(0, np.array([10.0, -20.0]), direction, length, alpha0, alpha0 + blend, 0.4, 0.03, 0.3, math.pi / 2)
    u = at * length
    h = 1e-4 * length
    s = line.state(np.array([u - h, u, u + h]))
    r = line.rates(np.array([u]))
    dx, dy = (s.x[2] - s.x[0]) / (2 * h), (s.y[2] - s.y[0]) / (2 * h)
    c, sn = math.cos(s.theta[1]), math.sin(s.theta[1])
    assert dx * c + dy * sn == pytest.approx(r.v[0], abs=1e-5)
    assert dy * c - dx * sn == pytest.approx(r.side[0], abs=1e-5)
    assert (s.theta[2] - s.theta[0]) / (2 * h) == pytest.approx(r.omega[0], abs=1e-7)
    assert np.ptp(s.phi) == 0.0 and r.phi[0] == 0.0
    # The nozzle runs along the wall at one mm per mm, where the arm puts it.
    assert math.hypot(s.nozzle_x[2] - s.nozzle_x[0], s.nozzle_y[2] - s.nozzle_y[0]) / (2 * h) == pytest.approx(1.0)
    assert KIN.nozzle(s.x, s.y, s.theta, s.phi) == pytest.approx(np.column_stack([s.nozzle_x, s.nozzle_y]))


def test_a_slide_crosses_the_floor_without_turning():
    slide = KIN.slide(0, [0.0, 0.0], [30.0, 40.0], 0.0, math.pi / 2, 5.0)
    end = slide.state(np.array([slide.length]))
    assert slide.length == pytest.approx(50.0)
    assert (end.x[0], end.y[0], end.theta[0]) == pytest.approx((30.0, 40.0, 0.0))
    r = slide.rates(np.array([0.0]))
    assert (r.v[0], r.side[0], r.omega[0]) == pytest.approx((0.6, 0.8, 0.0))
    assert kinematics_for(DIFF.robot).slide(0, [0.0, 0.0], [30.0, 40.0], 0.0, math.pi / 2, 5.0) is None


def test_the_inner_corner_of_an_l_takes_no_pivot_and_the_plan_is_quicker():
    """The differential drive stands on the inner corner's bisector and turns in place there (0.05 rad/s); the
    omni base turns with the arm along the walls either side and never stops to pivot. Same checker, clean."""
    walls = walls_of(l_shape(), layers=2)
    diff = compile_plan(walls, W, DIFF, homes=((-700.0, -450.0, math.pi),))
    omni = compile_plan(walls, W, OMNI, homes=((-700.0, -450.0, math.pi),))
    assert diff.report.ok and omni.report.ok, omni.report.violations[:3]
    pivoting = lambda plan: sum(m.length for m in plan.robots[0].timed.moves if m.kind == MoveKind.PIVOT)  # noqa: E731
    assert pivoting(diff) > 1.5 * math.pi / 2
    assert pivoting(omni) == 0.0
    assert omni.makespan < 0.9 * diff.makespan
    traj = omni.robots[0].trajectory
    printing = traj.extruding == 1
    # Printing, the arm stays at a right angle to the heading, on the wall's side.
    assert np.abs(traj.phi[printing] - traj.phi[printing][0]) == pytest.approx(0.0, abs=1e-9)
    # Somewhere (a blend into the corner's bisector, travel) the base moves sideways, within the wheel limit.
    assert np.abs(traj.v_side).max() > 1.0
    wheels = np.array([a * traj.v + b * traj.v_side + c * traj.omega for a, b, c in KIN.drives])
    assert np.abs(wheels).max() <= OMNI.robot.max_wheel_speed * (1 + 1e-6)


def _sliding(v: float, side: float, seconds: float = 4.0) -> Trajectory:
    """A robot sliding at (v, side) mm/s in its own frame, heading 0, arm across its heading, nozzle lifted."""
    t = np.arange(0.0, seconds + 1e-9, 0.02)
    n = len(t)
    zeros, ones = np.zeros(n), np.ones(n)
    ramp = np.minimum(1.0, np.minimum(t, seconds - t) / 0.2)
    ramp = ramp * ramp * (3 - 2 * ramp)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (ramp[1:] + ramp[:-1]) * v * 0.02)])
    y = x * (side / v)
    phi = np.full(n, math.pi / 2)
    nozzle = KIN.nozzle(x, y, zeros, phi)
    return Trajectory(t=t, x=x, y=y, theta=zeros, v=ramp * v, v_side=ramp * side, omega=zeros, phi=phi, z=5 * ones,
                      nozzle_x=nozzle[:, 0], nozzle_y=nozzle[:, 1], feed=zeros, extruding=np.zeros(n, dtype=np.int8),
                      layer=np.full(n, -1), motion=np.full(n, MoveKind.TRAVEL, dtype=np.int8),
                      move=np.zeros(n, dtype=np.int64))


def test_each_kind_is_checked_against_its_own_drives():
    """Sliding diagonally at 15 + 15 mm/s: the mecanum wheels on one diagonal turn at 30 mm/s, the prototype's
    max_wheel_speed, and the checker passes it for the omni base; at 16 + 16 mm/s they exceed it by 2 mm/s. The
    differential drive cannot slide at all: invariant 4, by the full 15 mm/s."""
    relaxed = dict(max_accel=1000.0, max_jerk=1e5)
    omni = check_params(load_profile("omni", {f"robot.{k}": v for k, v in relaxed.items()}), W)
    diff = check_params(load_profile("prototype", {f"robot.{k}": v for k, v in relaxed.items()}), W)
    assert check_calibration_run(_sliding(15.0, 15.0), omni).ok
    over = check_calibration_run(_sliding(16.0, 16.0), omni).violations
    assert {v.invariant for v in over} == {3}
    assert all("wheel speed above max_wheel_speed" in str(v) for v in over)
    assert max(v.amount for v in over) == pytest.approx(2.0, abs=1e-6)
    sideways = [v for v in check_calibration_run(_sliding(15.0, 15.0), diff).violations if v.invariant == 4]
    assert max(v.amount for v in sideways) == pytest.approx(15.0, rel=1e-3)
    # An omni schedule whose v_side does not say how the base moves is refused too.
    lying = _sliding(15.0, 15.0)
    lying.v_side[:] = 0.0
    assert {v.invariant for v in check_calibration_run(lying, omni).violations} == {4}


def test_an_omni_job_writes_its_sideways_speed_and_checks_clean_from_its_files(tmp_path):
    from conftest import extrude, write_mesh

    mesh = write_mesh(tmp_path / "l.stl", extrude(l_shape(), 0.8))
    job = tmp_path / "l.job"
    assert invoke("slice", mesh, "-o", job, "-q", "--no-previews", "--profile", "omni").exit_code == 0
    result = invoke("split", job, "-q", "--no-previews", "--homes", "-700,-450,180")
    assert result.exit_code == 0, result.output
    with (job / "robot1.schedule.csv").open() as f:
        rows = list(csv.reader(f))
    assert rows[0][:7] == ["t", "x", "y", "theta", "v", "v_side", "omega"]
    assert max(abs(float(r[5])) for r in rows[1:]) > 1.0
    checked = invoke("check", job)
    assert checked.exit_code == 0, checked.output
    # The same files read as a differential drive's would not parse: the header is the kind's.
    text = (job / "job.json").read_text().replace('"kind": "omni"', '"kind": "diff-drive-arm"')
    (job / "job.json").write_text(text)
    again = invoke("check", job)
    assert again.exit_code == 1 and "robot1.schedule.csv" in again.output


def test_the_plus_sign_prints_without_pivots():
    """Four inner corners per layer, each a pivot for the differential drive; none for the omni base."""
    plus = shapely.union_all([box(-360, -60, 360, 60), box(-60, -360, 60, 360)])
    plan = compile_plan(walls_of(plus), W, OMNI, homes=((-700.0, -450.0, math.pi),))
    assert plan.report.ok
    assert not [m for m in plan.robots[0].timed.moves if m.kind == MoveKind.PIVOT]


def test_the_simulated_mecanum_base_slides_and_a_slipping_wheel_turns_it():
    """Rims (-10, 10, 10, -10) mm/s slide the base 10 mm/s to its left. The front left wheel slipping 10 % leaves
    (-9, 10, 10, -10): the mean 0.25 mm/s forward, 9.75 mm/s sideways, and a turn of -1 / (4 * 160) rad/s."""
    from mslice.sim.world import drive, wheels_for

    profile = load_profile("omni", {"sim.slip": 0.0, "sim.slip_noise": 0.0, "sim.speed_step": 0.0})
    wheels = wheels_for(profile)
    seconds = 10.0
    ticks = int(round(seconds / wheels.period))
    for slips, expected in (((0.0,) * 4, (0.0, 10.0, 0.0)), ((0.1, 0.0, 0.0, 0.0), (0.25, 9.75, -1 / 640))):
        pose, rims = (0.0, 0.0, 0.0), (0.0,) * 4
        for _ in range(ticks):
            pose, rims = drive(pose, rims, (-10.0, 10.0, 10.0, -10.0), wheels, slips)
        v, side, omega = expected
        # The 1000 mm/s^2 ramp to 10 mm/s costs 0.05 mm; the turn is small enough to leave the travel straight.
        assert pose[2] == pytest.approx(omega * (seconds - 0.005), rel=1e-3, abs=1e-12)
        assert math.hypot(pose[0], pose[1]) == pytest.approx(math.hypot(v, side) * (seconds - 0.005), rel=1e-3)
    assert kinematics_for(OMNI.robot).twist((-10.0, 10.0, 10.0, -10.0)) == pytest.approx((0.0, 10.0, 0.0))


def test_an_omni_plan_holds_its_walls_in_closed_loop(tmp_path):
    """The L's walls simulated with the camera, noise, quantisation and slip of the prototype's [sim]: the
    feedforward law corrects sideways error sideways, and the nozzle stays within half a millimetre of the wall."""
    from conftest import extrude, write_mesh

    mesh = write_mesh(tmp_path / "l.stl", extrude(l_shape(), 0.4))
    job = tmp_path / "l.job"
    assert invoke("slice", mesh, "-o", job, "-q", "--no-previews", "--profile", "omni").exit_code == 0
    assert invoke("split", job, "-q", "--no-previews", "--homes", "-700,-450,180").exit_code == 0
    result = invoke("simulate", job, "-q")
    assert result.exit_code == 0, result.output
    import json

    report = json.loads((job / "sim.json").read_text())
    assert report["nozzle_deviation"]["p95"] < 0.3 and report["nozzle_deviation"]["max"] < 0.6
    with (job / "robot1.sim.csv").open() as f:
        header = next(csv.reader(f))
    assert header[6:9] == ["v", "v_side", "omega"]
