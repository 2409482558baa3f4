"""Stretches of a print with a robot's pattern drawn elsewhere: glides, the U they let one robot print, the files."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

from mslice.projector.pattern import GLIDE, Stretch, stretch_offsets
from mslice.sim.run import drawn_offsets

from conftest import EXAMPLES, invoke, write_mesh

BASE = (0.0, -310.0)


def test_a_pattern_glides_into_a_stretch_holds_there_hands_over_to_the_next_and_glides_back():
    """Two touching stretches, then one 20 s later: the place before, halfway through each glide, held, and after."""
    first, second, third = (Stretch(10.0, 20.0, (-60.0, -370.0)), Stretch(20.0, 30.0, (60.0, -370.0)),
                            Stretch(50.0, 60.0, (0.0, -430.0)))
    t = np.array([0.0, 10.0 - GLIDE, 10.0 - GLIDE / 2, 10.0, 20.0 - GLIDE, 20.0 - GLIDE / 2, 20.0, 25.0, 30.0 + GLIDE / 2,
                  30.0 + GLIDE, 40.0, 50.0 - GLIDE / 2, 55.0, 60.0 + GLIDE / 2, 70.0])
    at = stretch_offsets(BASE, (first, second, third), t)
    assert at == pytest.approx(np.array([
        [0, -310], [0, -310], [-30, -340], [-60, -370], [-60, -370], [0, -370], [60, -370], [60, -370],
        [30, -340], [0, -310], [0, -310], [0, -370], [0, -430], [0, -370], [0, -310]], dtype=float), abs=1e-9)
    assert stretch_offsets(BASE, (), t).tolist() == [list(BASE)] * len(t)


@pytest.fixture(scope="module")
def u_job(tmp_path_factory):
    """The U of examples/make_examples.py (its channel 200 mm wide, a base drives into it), two 1 mm layers, split
    for one robot."""
    sys.path.insert(0, str(EXAMPLES))
    from make_examples import PARTS, shell

    tmp = tmp_path_factory.mktemp("u")
    mesh = write_mesh(tmp / "U.stl", shell(PARTS["U"], 2.0))
    job = tmp / "U.job"
    assert invoke("slice", mesh, "-o", job, "-q", "--no-previews", "--layer-height", "1",
                  "--first-layer-height", "1").exit_code == 0
    result = invoke("split", job, "--no-previews")
    return job, result


def test_a_u_one_robot_could_not_print_is_planned_with_its_pattern_drawn_elsewhere_round_the_channel(u_job):
    """At every single placement the pivots round the channel's corners sweep the pattern onto its walls
    (invariant 9); drawn elsewhere in the camera's view for those stretches, the plan passes every invariant, and
    split says what it did."""
    job, result = u_job
    assert result.exit_code == 0, result.output
    assert "warning: the pattern drawn elsewhere in the camera's view for" in result.output
    assert "recovered:" in result.output
    plan = json.loads((job / "job.json").read_text())["plan"]
    assert plan["check"]["ok"]
    stretches = plan["pattern_stretches"][0]
    assert len(stretches) >= 2
    assert all(s["to"] - s["from"] >= 5.0 and s["offset"] != plan["pattern_offset"] for s in stretches)
    assert invoke("check", job).exit_code == 0


def test_the_pattern_track_draws_each_stretch_where_job_json_says_and_the_controller_reads_it_off(u_job):
    job, _ = u_job
    from mslice.io.readback import read_plan

    stored = read_plan(job)
    stretch = stored.pattern.robot_stretches(0)[0]
    track, schedule = stored.tracks[0], stored.trajectories[0]
    rows = np.flatnonzero((track.t >= stretch.start) & (track.t <= stretch.end))
    x, y, theta = (np.interp(track.t[rows], schedule.t, getattr(schedule, name)) for name in ("x", "y", "theta"))
    ox, oy = stretch.offset
    assert track.x[rows] == pytest.approx(x + ox * np.cos(theta) - oy * np.sin(theta), abs=2e-3)
    assert track.y[rows] == pytest.approx(y + ox * np.sin(theta) + oy * np.cos(theta), abs=2e-3)
    times, offsets = track.t, drawn_offsets(schedule, track)
    inside = (times >= stretch.start) & (times <= stretch.end)
    assert offsets[inside] == pytest.approx(np.tile(stretch.offset, (inside.sum(), 1)), abs=2e-3)
    assert offsets[times < stored.pattern.robot_stretches(0)[0].start - GLIDE] == pytest.approx(
        np.tile(stored.pattern.offset, ((times < stretch.start - GLIDE).sum(), 1)), abs=2e-3)


def test_check_refuses_a_track_whose_stretches_job_json_no_longer_lists_and_stretches_that_overlap(u_job):
    job, _ = u_job
    path = job / "job.json"
    kept = path.read_bytes()
    try:
        document = json.loads(kept)
        first = document["plan"]["pattern_stretches"][0][0]
        document["plan"]["pattern_stretches"][0] = []
        path.write_text(json.dumps(document))
        checked = invoke("check", job)
        assert checked.exit_code == 1
        assert "invariant 7 (patterns on the shared clock, in the image, off the robots) fails for robot 1" in \
            checked.output
        assert "is not where the schedule's pose puts it on the floor" in checked.output
        document["plan"]["pattern_stretches"][0] = [first, dict(first, **{"from": first["from"] + 1.0})]
        path.write_text(json.dumps(document))
        refused = invoke("check", job)
        assert refused.exit_code == 1
        line = refused.output.strip()
        assert line.startswith(f"mslice: error: {path}: plan.pattern_stretches[0][1].from is ") and \
            "a stretch starts where the one before ends" in line, line
    finally:
        path.write_bytes(kept)


def test_a_plan_drawn_at_one_place_gives_the_controller_no_stretches(two_robot_plan):
    from mslice.io.readback import read_plan

    stored = read_plan(two_robot_plan)
    assert stored.pattern.stretches == ((), ())
    assert all(drawn_offsets(s, t) is None for s, t in zip(stored.trajectories, stored.tracks))
    assert not math.isnan(stored.pattern.offset[0])


def test_the_view_draws_the_pattern_where_the_stretches_put_it(u_job, tmp_path):
    """In the middle of a stretch and halfway through its glide in, the page's dots are the pattern track's."""
    from conftest import probe_page
    from mslice.io.readback import read_plan
    from mslice.projector.pattern import dots_on_floor

    job, _ = u_job
    page = tmp_path / "u.html"
    assert invoke("view", job, "-o", page, "-q").exit_code == 0
    stored = read_plan(job)
    stretch = stored.pattern.robot_stretches(0)[0]
    track = stored.tracks[0]
    times = [0.5 * (stretch.start + stretch.end), stretch.start - 0.5 * GLIDE, stretch.start - 2 * GLIDE]
    probe = probe_page(page, "probe=" + ",".join(f"{t:.3f}" for t in times))
    assert probe["errors"] == []
    for seen, t in zip(probe["times"], times):
        frame = int(round(t * stored.pattern.frame_rate))
        expected = dots_on_floor(track.part(slice(frame, frame + 1)), stored.pattern.layout)[0]
        assert np.array(seen["drawn"][0]["dots"]) == pytest.approx(expected, abs=1.5), t


def test_the_simulated_robot_follows_its_pattern_through_every_glide(u_job, tmp_path):
    """The U's robot simulated through its stretches: the nozzle stays within 1 mm of the wall all print long, as
    without them (the controller reading its wanted view between projector frames ran up to a frame's glide ahead
    of what its camera saw, and strayed 2.1 mm in the farthest glide)."""
    import shutil

    job, _ = u_job
    copy = tmp_path / "U.job"
    shutil.copytree(job, copy)
    assert invoke("simulate", copy, "-q").exit_code == 0
    robot = json.loads((copy / "sim.json").read_text())["robots"][0]
    assert robot["tracking"]["losses"] == 0
    assert robot["nozzle_deviation"]["max"] < 1.0, robot["nozzle_deviation"]
