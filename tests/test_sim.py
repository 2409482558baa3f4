"""`mslice simulate`: the controller, the world, the walls it predicts, and planted faults the figures must show."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import re

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings, strategies as st
from shapely.geometry import box

from mslice.camera.model import camera_for, dots_in_view, on_floor
from mslice.cli import main
from mslice.io.readback import read_plan
from mslice.io.formats.simulation import read_sim_run, sim_names
from mslice.profile import load_profile, profile_from_dict
from mslice.projector.homography import tiles_for
from mslice.projector.pattern import Track, pattern_params
from mslice.robot import RobotId
from mslice.robot.kinematics import kinematics_for
from mslice.sim import Controller, control_settings, flow_table, simulate_plan, simulate_robot
from mslice.sim import deposit, metrics
from mslice.sim.world import drive, misregistrations, wheels_for

from conftest import EXAMPLES, extrude, invoke, probe_page, write_mesh


@pytest.fixture(scope="module")
def box_job(tmp_path_factory):
    """A 300 mm x 150 mm box, two layers of two walls, one robot, the prototype's profile at its own rates."""
    base = tmp_path_factory.mktemp("sim")
    mesh = write_mesh(base / "box.stl", extrude(box(-150, -75, 150, 75), 0.8))
    job = base / "box.job"
    assert invoke("slice", mesh, "-o", job, "-q", "--no-previews").exit_code == 0
    result = invoke("split", job, "-q", "--no-previews")
    assert result.exit_code == 0, result.output
    return job


@pytest.fixture(scope="module")
def stored(box_job):
    return read_plan(box_job)


def simulated(stored, overrides=None, **options):
    profile = profile_from_dict(stored.job["profile"], "job", overrides or {})
    return simulate_plan(stored.trajectories, stored.tracks, stored.walls, stored.job["plan"]["junctions"], profile,
                         **options)


@pytest.fixture(scope="module")
def clean(stored):
    return simulated(stored)


def test_feedforward_lays_the_designed_wall(clean):
    r = clean.report
    robot = r["robots"][0]
    # The nozzle stays on the wall: well under a bead's tenth 95 % of the time, under a third of a bead at worst.
    assert r["nozzle_deviation"]["p95"] < 0.1
    assert r["nozzle_deviation"]["max"] < 0.4
    # The base follows the pattern within a millimetre or so (the projector holds each frame 1/30 s: a lag of a
    # few tenths at 20 mm/s).
    assert robot["trajectory_error"]["unaligned"]["median"] < 0.6
    assert robot["trajectory_error"]["unaligned"]["max"] < 2.0
    assert -0.5 < robot["trajectory_error"]["ahead"]["mean"] < 0.0
    # Late by a few hundredths of a second, a tenth at worst: well inside fleet.lag_margin (2 s).
    late = robot["trajectory_error"]["late"]
    assert 0.0 < late["median"] <= late["p95"] <= late["max"] < 0.3
    assert robot["tracking"]["losses"] == 0
    assert abs(robot["speed_ratio"] - 1.0) < 0.005
    # The walls: 2 mm as designed, within 2 % on average, at hundreds of stations along the box's straight sides.
    walls = r["walls"]
    assert walls["design"] == 2.0 and walls["stations"] > 300
    assert abs(walls["simulated"]["mean"] - 2.0) < 0.04 and walls["simulated"]["std"] < 0.1
    assert walls["plan"]["std"] < 0.01 and walls["no_wall"] == 0


def test_the_papers_law_lags_the_pattern(stored, clean):
    # On the dots' offset from their targets: pure feedback trails a moving pattern by about speed / gain,
    # millimetres where feed-forward has tenths, and in time about the loop's time constant, tenths of a second.
    offset = simulated(stored, mode="paper", overrides={"sim.paper_error": "offset"}).report
    lag = offset["robots"][0]["trajectory_error"]
    assert offset["robots"][0]["stopped"] is None
    assert lag["ahead"]["mean"] < -2.0
    assert lag["late"]["median"] > 0.3 and lag["late"]["max"] > 1.5
    assert lag["late"]["median"] > 5 * clean.report["robots"][0]["trajectory_error"]["late"]["median"]
    assert offset["nozzle_deviation"]["p95"] > 5 * clean.report["nozzle_deviation"]["p95"]
    # On the flow between frames, as the paper states its law for a moving pattern: it sums every frame's motion
    # and never sees where the pattern should be, so whatever offset it picks up stays (here, reversing at the
    # speed cap on its first travel, a centimetre) until a turn at the cap loses it altogether.
    flow = simulated(stored, mode="paper").report
    error = flow["robots"][0]["trajectory_error"]["unaligned"]
    assert error["median"] > 2 * lag["unaligned"]["median"]
    assert error["median"] > 20 * clean.report["robots"][0]["trajectory_error"]["unaligned"]["median"]
    assert flow["nozzle_deviation"]["median"] > 5.0


@pytest.mark.parametrize("fault, shows", [
    ({"camera.latency": 0.5}, lambda r, c: r["nozzle_deviation"]["max"] > 1.5 * c["nozzle_deviation"]["max"]),
    ({"sim.wheel_radius_error": 0.03}, lambda r, c: abs(r["robots"][0]["speed_ratio"] - 1 / 1.03) < 0.003),
    ({"projector.dot_rendering": "whole-pixel"},
     lambda r, c: r["nozzle_deviation"]["p95"] > 5 * c["nozzle_deviation"]["p95"]
     and r["walls"]["simulated"]["std"] > 3 * c["walls"]["simulated"]["std"]),
])
def test_planted_faults_show_in_the_figures(stored, clean, fault, shows):
    assert shows(simulated(stored, fault).report, clean.report)


def test_a_pattern_in_the_same_colour_misleads_the_tracker(stored):
    """Another robot's pattern a few millimetres off this one's: ignored in another colour, followed in the same."""
    track = stored.tracks[0]
    decoy = Track(track.frame, track.t, track.x + 6.0, track.y, track.theta, track.u, track.v, track.angle)
    schedule = stored.trajectories[0]
    errors = {}
    for name, colours in (("own", [[255, 0, 0], [0, 255, 255]]), ("shared", [[255, 0, 0], [255, 0, 0]])):
        profile = profile_from_dict(stored.job["profile"], "job", {"projector.pattern_colours": colours})
        result = simulate_robot(RobotId(0), [schedule, schedule], [track, decoy], profile)
        errors[name] = metrics.trajectory_error(result, schedule)["unaligned"]["median"]
    assert errors["own"] < 0.6
    assert errors["shared"] > 3.0


def test_two_robots_meet_at_their_junctions(tmp_path):
    mesh = write_mesh(tmp_path / "long.stl", extrude(box(-300, -75, 300, 75), 0.8))
    job = tmp_path / "long.job"
    assert invoke("slice", mesh, "-o", job, "-q", "--no-previews").exit_code == 0
    assert invoke("split", job, "-q", "--no-previews", "--robots", "2").exit_code == 0
    result = invoke("simulate", job, "-q", "--jobs", "2")
    assert result.exit_code == 0, result.output
    report = json.loads((job / "sim.json").read_text())
    assert [r["robot"] for r in report["robots"]] == [1, 2]
    # Two junctions on each of the two loops of each of the two layers; each robot's arc runs on 1 mm past each,
    # so 2 mm of bead is printed by both (measured in 0.5 mm steps, the beads' ends square, one step either way).
    # Each robot runs on from one wall into the other robot's arc of the next wall in: the bead beside is not
    # taken for the junction's own.
    assert len(report["junctions"]) == 8
    for junction in report["junctions"]:
        assert junction["design_overlap"] == 2.0
        assert 1.5 <= junction["plan"]["overlap"] <= 3.0 and junction["plan"]["gap"] == 0.0
        assert 1.5 <= junction["simulated"]["overlap"] <= 3.5 and junction["simulated"]["gap"] == 0.0
    assert report["nozzle_deviation"]["p95"] < 0.1 and report["tracking_losses"] == 0


def test_a_robot_that_strays_stops_and_says_where(box_job):
    # Wheels 30 % larger than believed and a feedback too weak to make up for them: the base runs ahead of its
    # pattern at about 6 mm/s, and passes sim.give_up (100 mm) well before the print's end.
    result = invoke("simulate", box_job, "--set", "sim.wheel_radius_error=0.3", "--set", "sim.gain=0.01")
    assert result.exit_code == 0, result.output
    assert re.search(r"robot 1 strayed 100 mm from its plan at t = [0-9.]+ s, \(-?\d+, -?\d+\): the print fails "
                     r"there", result.output)
    report = json.loads((box_job / "sim.json").read_text())
    stopped = report["robots"][0]["stopped"]
    assert stopped is not None and stopped["t"] < 0.5 * report["robots"][0]["print_time"]
    assert report["robots"][0]["trajectory_error"]["unaligned"]["max"] == pytest.approx(100.0, abs=1.0)


def test_the_papers_trajectory_experiment():
    """The paper's rectangle (examples/trajectory_experiment.py): its law with its constraints errs as the paper
    measured, and worse without them; feed-forward holds to a fraction of a millimetre."""
    spec = importlib.util.spec_from_file_location("experiment", EXAMPLES / "trajectory_experiment.py")
    experiment = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(experiment)
    rows = {r["controller"]: r["runs"] for r in experiment.experiment(seeds=3)}
    free, constrained, fed = (rows[name] for name in ("LBVS without constraints", "LBVS with constraints",
                                                      "feed-forward"))

    def median(runs, figure):
        return float(np.median([run["aligned"][figure] for run in runs]))

    assert not any(run["stopped"] for runs in rows.values() for run in runs)
    assert median(constrained, "median") == pytest.approx(3.12, rel=0.35)
    assert median(constrained, "max") == pytest.approx(7.30, rel=0.35)
    assert median(free, "median") > 1.3 * median(constrained, "median")
    # Without its constraints the law needs the whole pattern in both frames: the dropouts leave it short of it
    # for several seconds, holding its command; with them it steers on any three dots.
    assert min(run["lost"] for run in free) > 10.0 and max(run["lost"] for run in constrained) < 1.0
    assert max(run["aligned"]["max"] for run in fed) < 1.0


def test_the_papers_law_servos_on_the_flow_between_frames():
    """With the error the dots' flow from the previous frame, each frame changes the command by -lambda L^+ e: a
    pattern that moves 1 mm ahead between two frames adds lambda x 1 mm/s, and a still one changes nothing."""
    profile = load_profile("prototype", {"sim.control_mode": "paper"})
    camera = camera_for(profile.camera)
    dots = pattern_params(profile).dots
    desired = dots_in_view(camera, dots)
    controller = Controller(control_settings(profile, kinematics_for(profile.robot)), desired, flow_table(camera))

    def frame(ahead: float) -> list[tuple[int, float, float]]:
        pixels = camera.project(on_floor(dots + [ahead, 0.0]))[0]
        return [(i, float(u), float(v)) for i, (u, v) in enumerate(pixels)]

    assert controller.command(frame(0.0), (0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)
    v, _, omega = controller.command(frame(1.0), (0.0, 0.0, 0.0))
    assert v == pytest.approx(profile.sim.gain_near * 1.0, rel=0.05) and abs(omega) < 1e-3
    # The pattern still: the command holds (no new error), where the offset law would keep pushing.
    assert controller.command(frame(1.0), (0.0, 0.0, 0.0))[0] == pytest.approx(v, abs=1e-9)
    # A frame without a dot: the dot's flow is taken from where the others say it was.
    again = controller.command(frame(2.0)[1:], (0.0, 0.0, 0.0))
    assert again[0] == pytest.approx(2 * v, rel=0.05)
    assert controller.command(frame(3.0), (0.0, 0.0, 0.0))[0] == pytest.approx(3 * v, rel=0.05)


def test_same_seed_same_run_whatever_the_workers(stored, clean):
    again = simulated(stored, jobs=2)
    assert json.dumps(again.report, sort_keys=True) == json.dumps(clean.report, sort_keys=True)
    other = simulated(stored, seed=1)
    assert other.report["nozzle_deviation"] != clean.report["nozzle_deviation"]


def test_the_controller_reads_a_planted_pose_error_from_the_dots():
    profile = load_profile("prototype")
    camera = camera_for(profile.camera)
    dots = pattern_params(profile).dots
    desired = dots_in_view(camera, dots)
    controller = Controller(control_settings(profile, kinematics_for(profile.robot)), desired, flow_table(camera))
    for dx, dy, dtheta in ((2.0, 0.0, 0.0), (0.0, 1.5, 0.0), (0.0, 0.0, 0.004), (1.0, -0.8, -0.003)):
        # The robot stands off its plan by (dx, dy, dtheta) in its own frame: the dots, fixed on the floor where the
        # plan puts them, appear shifted as if the base had moved that much.
        c, s = math.cos(dtheta), math.sin(dtheta)
        shifted = (dots - [dx, dy]) @ np.array([[c, -s], [s, c]])
        pixels = camera.project(on_floor(shifted))[0]
        error = controller.pose_error([(i, float(u), float(v)) for i, (u, v) in enumerate(pixels)])
        assert error == pytest.approx((dx, dy, dtheta), abs=0.05 * max(abs(dx), abs(dy), 1.0) + 1e-4)


def test_wheels_quantise_slip_and_turn_as_told():
    profile = load_profile("prototype", {"sim.wheel_radius_error": 0.03, "sim.slip": 0.0, "sim.slip_noise": 0.0})
    wheels = wheels_for(profile)
    # One servo step is 0.229 rpm of a 33 mm wheel: 0.79 mm/s.
    assert wheels.step == pytest.approx(0.229 * 2 * math.pi / 60 * 33.0)
    assert wheels.quantised(10.0) == pytest.approx(round(10.0 / wheels.step) * wheels.step)
    assert wheels.quantised(1e4) == pytest.approx(round(220.0 / wheels.step) * wheels.step)
    pose, rims = (0.0, 0.0, 0.0), (0.0, 0.0)
    for _ in range(300):
        pose, rims = drive(pose, rims, (20.0, 20.0), wheels, (0.0, 0.0))
    # 10 s at 20 mm/s on wheels 3 % larger than believed, the 1000 mm/s^2 ramp costing 0.2 mm.
    assert pose[0] == pytest.approx(20.0 * 1.03 * (10.0 - 0.01), abs=1e-6)
    assert pose[1] == pytest.approx(0.0) and pose[2] == pytest.approx(0.0)
    pose, rims = (0.0, 0.0, 0.0), (0.0, 0.0)
    for _ in range(30):
        pose, rims = drive(pose, rims, (-4.0, 4.0), wheels, (0.0, 0.0))
    # Turning in place: rims 4 mm/s apart on an 80 mm half track (3 % faster): 0.0515 rad/s.
    assert pose[2] == pytest.approx(4.0 * 1.03 / 80.0 * (1.0 - 0.002), rel=1e-3)
    assert math.hypot(pose[0], pose[1]) < 1e-9


def test_beads_widen_where_the_nozzle_slows():
    t = np.linspace(0.0, 10.0, 501)
    x = 20.0 * t
    # Feed for a 1 mm x 0.4 mm bead at 20 mm/s: area (1 - 0.4) 0.4 + pi 0.16 / 4 = 0.3657 mm^2.
    area = (1.0 - 0.4) * 0.4 + math.pi * 0.16 / 4
    feed = np.full_like(t, 20.0 * area / (math.pi * 1.75**2 / 4))
    beads = deposit.lay_beads(1, t, x, np.zeros_like(t), feed, np.ones(len(t), np.int8), np.zeros(len(t), np.int64),
                              {0: 0.4}, 1.75, 1.0, 0.8)
    assert np.allclose(beads.width[5:-5], 1.0, atol=1e-9)
    slow = deposit.lay_beads(1, t, 10.0 * t, np.zeros_like(t), feed, np.ones(len(t), np.int8),
                             np.zeros(len(t), np.int64), {0: 0.4}, 1.75, 1.0, 0.8)
    # Half the speed, twice the area: (2 area - pi h^2 / 4) / h + h.
    assert np.allclose(slow.width[5:-5], (2 * area - math.pi * 0.04) / 0.4 + 0.4, atol=1e-9)


def test_thickness_is_taken_across_the_beads(stored):
    lw = stored.walls[1]
    st = deposit.stations(lw, 1.0, deposit.STATION_SPACING, 2)
    loops = [loop for loop in lw.loops]

    def beads_of(offset: float, width: float) -> deposit.Beads:
        starts, ends = [], []
        for loop in loops:
            # The loop's centre line moved outwards by ``offset`` (to the right of its direction).
            points = loop.points
            nxt = np.roll(points, -1, axis=0)
            d = nxt - points
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            right = np.column_stack([d[:, 1], -d[:, 0]])
            starts.append(points + offset * right)
            ends.append(nxt + offset * right)
        start, end = np.concatenate(starts), np.concatenate(ends)
        n = len(start)
        return deposit.Beads(start, end, np.full(n, width), np.full(n, lw.layer.index), np.ones(n, np.int64))

    exact, gaps = deposit.thickness(st, beads_of(0.0, 1.0))
    straight = np.abs(exact - 2.0) < 0.1
    assert straight.mean() > 0.9 and not gaps[straight].any()
    wide, _ = deposit.thickness(st, beads_of(0.0, 1.4))
    assert np.allclose(wide[straight], 2.4, atol=0.02)
    apart, gaps = deposit.thickness(st, beads_of(0.0, 0.6))
    assert np.allclose(apart[straight], 1.6, atol=0.02) and gaps[straight].all()


@settings(max_examples=40, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(-500, 500), st.floats(-500, 500), st.integers(0, 2**31))
def test_se2_alignment_undoes_a_rigid_motion(angle, sx, sy, seed):
    points = np.random.default_rng(seed).uniform(-300, 300, size=(50, 2))
    rotation = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    moved = points @ rotation.T + [sx, sy]
    found, shift = metrics.se2_alignment(points, moved)
    assert np.allclose(points @ found.T + shift, moved, atol=1e-6)


def test_the_cli_writes_the_simulation_into_the_job(box_job, tmp_path):
    result = invoke("simulate", box_job, "-q", "--seed", "3")
    assert result.exit_code == 0, result.output
    job = json.loads((box_job / "job.json").read_text())
    assert job["simulation"]["runs"] == ["robot1.sim.csv"] and job["simulation"]["seed"] == 3
    for name in ["sim.json", "robot1.sim.csv", *job["simulation"]["pictures"]]:
        assert (box_job / name).is_file() and name in job["files"]
    first = (box_job / "robot1.sim.csv").read_bytes()
    header = first.split(b"\n", 1)[0].decode()
    assert header == "t,x,y,theta,nozzle_x,nozzle_y,v,omega,error,deviation,dots,in_view,state,extruding,layer"
    assert invoke("simulate", box_job, "-q", "--seed", "3").exit_code == 0
    assert (box_job / "robot1.sim.csv").read_bytes() == first
    report = json.loads((box_job / "sim.json").read_text())
    assert report["format"] == "mslice.sim" and report["settings"]["camera"]["latency"] == 0.1
    # The plan's own checks still pass; a new split drops the simulation, which no longer belongs to the plan.
    assert invoke("check", box_job, "-q").exit_code == 0
    assert invoke("split", box_job, "-q", "--no-previews").exit_code == 0
    assert "simulation" not in json.loads((box_job / "job.json").read_text())
    assert not (box_job / "sim.json").exists() and not (box_job / "robot1.sim.csv").exists()


def test_the_replay_shows_the_simulated_robots_over_the_plan(box_job, tmp_path):
    assert invoke("simulate", box_job, "-q").exit_code == 0
    page = tmp_path / "replay.html"
    result = invoke("view", box_job, "-o", page, "-q")
    assert result.exit_code == 0, result.output
    columns = read_sim_run(box_job / "robot1.sim.csv", 30.0, ("v", "omega"))
    times = [5.0, 0.4 * columns["t"][-1], 0.9 * columns["t"][-1]]
    probe = probe_page(page, "probe=" + ",".join(f"{t:.3f}" for t in times))
    assert probe["errors"] == []
    for seen, t in zip(probe["times"], times):
        sim = seen["drawn"][0]["sim"]
        for name, value in (("x", sim["x"]), ("y", sim["y"]), ("nozzle_x", sim["nozzle"][0]),
                            ("nozzle_y", sim["nozzle"][1])):
            # Thinned for display within 0.5 mm of the run.
            assert value == pytest.approx(np.interp(t, columns["t"], columns[name]), abs=0.55), (t, name)
        assert sim["off"] < 2.0


def test_a_simulated_run_on_disk_is_checked_before_it_is_shown(box_job, tmp_path):
    assert invoke("simulate", box_job, "-q").exit_code == 0
    path = box_job / "robot1.sim.csv"
    kept = path.read_bytes()
    try:
        lines = kept.decode().splitlines()
        fields = lines[100].split(",")
        fields[sim_names(("v", "omega")).index("state")] = "dreaming"
        lines[100] = ",".join(fields)
        path.write_text("\n".join(lines) + "\n")
        result = invoke("view", box_job, "-o", tmp_path / "page.html", "-q")
        assert result.exit_code == 1
        assert "robot1.sim.csv: line 101: state 'dreaming' is none of tracking, lost" in result.output
        assert not (tmp_path / "page.html").exists()
    finally:
        path.write_bytes(kept)


@pytest.mark.parametrize("args, message", [
    (["--set", "robot.max_speed=10"], "robot.max_speed is part of the plan"),
    (["--set", "sim.gain=-1"], "[sim] gain: -1 1/s must be more than 0"),
    (["--set", "projector.pattern_colours=[[300, 0, 0]]"], "pattern_colours must be [r, g, b] values from 0 to 255"),
])
def test_bad_settings_are_refused_in_one_line(box_job, args, message):
    result = CliRunner().invoke(main, ["simulate", str(box_job), "-q", *args])
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.output


def test_a_model_that_is_not_one_is_refused(box_job, tmp_path):
    before = {p.name: p.read_bytes() for p in box_job.iterdir()}
    missing = invoke("simulate", box_job, "-q", "--model", tmp_path / "none.npz")
    assert missing.exit_code == 1 and missing.output.strip() == f"mslice: error: {tmp_path / 'none.npz'}: no such file"
    walls = invoke("simulate", box_job, "-q", "--model", box_job / "walls.json")
    assert walls.exit_code == 1 and "not an mslice LBVS model" in walls.output
    assert len(walls.output.strip().splitlines()) == 1
    assert {p.name: p.read_bytes() for p in box_job.iterdir()} == before


def test_a_damaged_simulation_entry_is_refused_before_anything_is_drawn(box_job, tmp_path):
    assert invoke("simulate", box_job, "-q").exit_code == 0
    path = box_job / "job.json"
    kept = path.read_bytes()
    try:
        job = json.loads(kept)
        job["simulation"]["runs"] = job["simulation"]["runs"] * 2
        path.write_text(json.dumps(job))
        result = invoke("view", box_job, "-o", tmp_path / "page.html", "-q")
        assert result.exit_code == 1 and not (tmp_path / "page.html").exists()
        assert result.output.strip() == f"mslice: error: {path}: simulation.runs lists 2 runs for 1 robots"
    finally:
        path.write_bytes(kept)


def test_fewer_pattern_colours_than_robots_are_refused_before_planning(tmp_path):
    mesh = write_mesh(tmp_path / "b.stl", extrude(box(-300, -75, 300, 75), 0.4))
    job = tmp_path / "b.job"
    assert invoke("slice", mesh, "-o", job, "-q", "--no-previews").exit_code == 0
    before = sorted(p.name for p in job.iterdir())
    result = invoke("split", job, "-q", "--robots", "2", "--set", "projector.pattern_colours=[[255, 0, 0]]")
    assert result.exit_code == 1
    assert result.output.strip() == ("mslice: error: [projector] pattern_colours gives 1 colour(s) for 2 robots: give "
                                     "one per robot, or none")
    assert sorted(p.name for p in job.iterdir()) == before


def test_a_job_without_a_plan_is_refused(tmp_path):
    mesh = write_mesh(tmp_path / "b.stl", extrude(box(0, 0, 40, 40), 0.4))
    job = tmp_path / "b.job"
    assert invoke("slice", mesh, "-o", job, "-q", "--no-previews").exit_code == 0
    result = invoke("simulate", job, "-q")
    assert result.exit_code == 1 and "holds no plan yet" in result.output
    assert not (job / "sim.json").exists()



def _still(robot: RobotId, x: float, y: float, theta: float, phi: float, rows: int, kin):
    """A simulated run of ``rows`` motor updates standing at (x, y, theta), the arm at ``phi``."""
    from mslice.sim.run import SimRun

    nozzle = kin.nozzle([x], [y], [theta], [phi])[0]
    full = lambda value: np.full(rows, float(value))  # noqa: E731
    whole = lambda value: np.full(rows, value, dtype=np.int64)  # noqa: E731
    return SimRun(robot=robot, t=np.arange(rows) / 30.0, x=full(x), y=full(y), theta=full(theta),
                  nozzle_x=full(nozzle[0]), nozzle_y=full(nozzle[1]), v=full(0), v_side=full(0), omega=full(0), dots=whole(5),
                  in_view=whole(5), error=full(0), state=np.zeros(rows, dtype=np.int8), extruding=np.zeros(rows, np.int8),
                  layer=whole(0), feed=full(0), clock_offset=0.0)


def test_the_simulated_robots_gap_is_measured_where_they_truly_are():
    """Two robots 600 mm apart facing each other with their arms (200 mm, 40 mm wide) reaching sideways: bases
    105 mm in radius, 390 mm between their discs. The second's run ends early: it stays where it stopped, and a
    third that drives at the first is measured at its closest, 50 mm from the first's disc."""
    from mslice.sim import metrics

    kin = kinematics_for(load_profile("prototype").robot)
    one = _still(RobotId(0), 0.0, 0.0, 0.0, math.pi / 2, 90, kin)
    two = _still(RobotId(1), 600.0, 0.0, math.pi, math.pi / 2, 30, kin)
    pairs = metrics.robots_apart([one, two], kin)
    assert pairs == [{"robots": [1, 2], "least": pytest.approx(390.0), "t": 0.0, "x": 300.0, "y": 0.0}]
    three = dataclasses.replace(two, robot=RobotId(2), x=np.linspace(600.0, 260.0, 30), nozzle_x=np.linspace(600.0, 260.0, 30))
    three = dataclasses.replace(three, nozzle_x=kin.nozzle(three.x, three.y, three.theta, np.full(30, math.pi / 2))[:, 0],
                                nozzle_y=kin.nozzle(three.x, three.y, three.theta, np.full(30, math.pi / 2))[:, 1])
    least = metrics.robots_apart([one, three], kin)[0]
    assert least["least"] == pytest.approx(260.0 - 2 * 105.0) and least["t"] == pytest.approx(29 / 30.0)


def test_each_projector_is_misregistered_by_the_stated_shift_and_turn_and_no_more():
    profile = load_profile("room")
    tiles = tiles_for(profile.projector)
    offset, rotation = profile.sim.tile_offset, profile.sim.tile_rotation
    wrong = misregistrations(tiles, tuple(profile.projector.resolution), offset, rotation, seed=3)
    assert len(wrong) == 4 and len({w.shift for w in wrong}) == 4
    width, height = profile.projector.resolution
    corners = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
    for h, w in zip(tiles, wrong):
        assert math.hypot(*w.shift) == pytest.approx(offset) and abs(w.turn) == pytest.approx(rotation)
        floor = h.to_floor(corners)
        moved = np.linalg.norm(w.apply(floor) - floor, axis=1)
        # 0.3 px (0.9 mm on the prototype's 3 mm pixels) at most, at the image's corners.
        assert moved.max() <= 0.92 and moved.max() > offset
    assert misregistrations(tiles[:1], tuple(profile.projector.resolution), offset, rotation, seed=3)[0].shift == (0, 0)
