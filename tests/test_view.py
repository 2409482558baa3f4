"""`mslice view`: the replay's thinned data, the page, and the page itself in a real headless browser."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
from shapely.geometry import box

from mslice.io.readback import read_plan
from mslice.view import kept_rows, motion_runs, replay
from mslice.view.replay import binned_least

from conftest import FAST, extrude, invoke, probe_page, write_mesh


@pytest.fixture(scope="module")
def two_robot_job(tmp_path_factory):
    """A 700 mm x 400 mm block in three layers of one wall, split between two robots."""
    base = tmp_path_factory.mktemp("view")
    mesh = write_mesh(base / "block.stl", extrude(box(-350, -200, 350, 200), 1.2))
    job = base / "block.job"
    assert invoke("slice", mesh, "-o", job, "-q", "--walls", "1", "--no-previews").exit_code == 0
    result = invoke("split", job, "--robots", "2", "-q", "--no-previews", *FAST)
    assert result.exit_code == 0, result.output
    return job


def _interpolated(thin, t, name):
    return np.interp(t, thin.t, getattr(thin, name))


def test_thinned_schedules_keep_every_change_and_stay_within_a_millimetre(two_robot_job):
    stored = read_plan(two_robot_job, tracks=False)
    for traj in stored.trajectories:
        rows = kept_rows(traj, 0.5)
        # Far fewer rows than the schedule's (here 10 a second), but every change of motion, layer or extrusion kept
        # on both sides.
        assert len(rows) < 0.5 * len(traj.t)
        change = np.flatnonzero(np.diff(traj.motion) != 0)
        assert np.isin(change, rows).all() and np.isin(change + 1, rows).all()
        assert rows[0] == 0 and rows[-1] == len(traj.t) - 1
    shown = replay(stored.trajectories, stored.params().kinematics, 50.0, np.zeros((1, 2)), 12.0, np.zeros((4, 2)))
    for traj, thin in zip(stored.trajectories, shown.robots):
        for name in ("x", "y", "nozzle_x", "nozzle_y"):
            error = np.abs(_interpolated(thin, traj.t, name) - getattr(traj, name))
            assert error.max() <= 0.5 + 1e-9, (name, error.max())
        # The motion runs tile the schedule: each begins where the one before ends, the last at the schedule's end.
        runs = motion_runs(traj)
        assert np.allclose(runs[1:, 0], runs[:-1, 1]) and runs[-1, 1] == traj.t[-1]
        assert len(runs) == 1 + int((np.diff(traj.motion) != 0).sum())


def test_the_gaps_keep_the_least_between_samples():
    t = np.arange(0.0, 5.0, 0.25)
    gap = 100.0 - np.where(np.isclose(t, 2.75), 60.0, 0.0)
    # The dip at 2.75 s lies between the 1 s grid's samples: its interval, 2 s to 3 s, holds it.
    assert binned_least(t, gap, np.arange(0.0, 6.0)).tolist() == [100.0, 100.0, 40.0, 100.0, 100.0, 100.0]


def test_view_writes_one_self_contained_page(two_robot_job, tmp_path):
    page = tmp_path / "replay.html"
    result = invoke("view", two_robot_job, "-o", page, "-q")
    assert result.exit_code == 0, result.output
    text = page.read_text()
    # No network: nothing loaded from elsewhere.
    assert not re.search(r"(src|href)\s*=\s*[\"'](https?:)?//", text)
    data = json.loads(re.search(r'<script id="data" type="application/json">(.*?)</script>', text, re.S).group(1))
    job = json.loads((two_robot_job / "job.json").read_text())
    assert data["makespan"] == pytest.approx(job["plan"]["makespan"], abs=0.1)
    assert [r["robot"] for r in data["robots"]] == [1, 2] and [g["pair"] for g in data["gaps"]] == [[1, 2]]
    assert len(data["waits"]) == job["plan"]["waits"]["count"] and data["check"]["ok"]
    # Same plan, same page.
    again = tmp_path / "again.html"
    assert invoke("view", two_robot_job, "-o", again, "-q").exit_code == 0
    assert again.read_bytes() == page.read_bytes()
    assert invoke("view", tmp_path / "missing.job", "-q").exit_code == 1


def test_view_of_a_job_without_a_plan_is_refused_in_one_line_and_writes_nothing(tmp_path):
    mesh = write_mesh(tmp_path / "small.stl", extrude(box(-30, -20, 30, 20), 0.8))
    job = tmp_path / "small.job"
    assert invoke("slice", mesh, "-o", job, "-q", "--walls", "1", "--no-previews").exit_code == 0
    before = sorted(p.name for p in job.iterdir())
    result = invoke("view", job, "-q")
    assert result.exit_code == 1
    assert result.stderr.strip().splitlines() == [f"mslice: error: {job}: holds no plan yet; make one with mslice split"]
    assert sorted(p.name for p in job.iterdir()) == before


def test_the_page_draws_the_robots_where_the_schedules_put_them(two_robot_job, tmp_path):
    page = tmp_path / "replay.html"
    assert invoke("view", two_robot_job, "-o", page, "-q").exit_code == 0
    stored = read_plan(two_robot_job, tracks=False)
    makespan = max(t.t[-1] for t in stored.trajectories)
    times = [0.0, 37.3, 0.31 * makespan, 0.77 * makespan, makespan]
    probe = probe_page(page, "probe=" + ",".join(f"{t:.3f}" for t in times) + "&layers=0,1,2")
    assert probe["errors"] == []
    assert probe["layer_count"] == 3
    for seen, t in zip(probe["times"], times):
        assert seen["t"] == pytest.approx(t, abs=1e-3)
        for drawn, traj in zip(seen["drawn"], stored.trajectories):
            for name, value in (("x", drawn["x"]), ("y", drawn["y"]), ("nozzle_x", drawn["nozzle"][0]),
                                ("nozzle_y", drawn["nozzle"][1])):
                assert value == pytest.approx(np.interp(t, traj.t, getattr(traj, name)), abs=1.0), (t, name)
            assert drawn["theta"] == pytest.approx(np.interp(t, traj.t, traj.theta), abs=0.01)
    for seen in probe["layers"]:
        # A layer slider's step opens the layer where its first bead is laid.
        first = min(traj.t[np.flatnonzero((traj.layer == seen["layer"]) & (traj.extruding == 1))[0]]
                    for traj in stored.trajectories)
        assert seen["shown"] == seen["layer"] and seen["t"] == pytest.approx(first, abs=1e-3)


def test_view_with_the_checker_places_its_findings(two_robot_job, tmp_path):
    tampered = tmp_path / "tampered.job"
    shutil.copytree(two_robot_job, tampered)
    path = tampered / "robot1.schedule.csv"
    lines = path.read_text().splitlines()
    row = len(lines) // 2
    fields = lines[row].split(",")
    fields[4] = "99.0"  # base speed far above 25 mm/s
    lines[row] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")
    page = tmp_path / "replay.html"
    result = invoke("view", tampered, "-o", page, "-q", "--check")
    assert result.exit_code == 0, result.output
    text = page.read_text()
    data = json.loads(re.search(r'<script id="data" type="application/json">(.*?)</script>', text, re.S).group(1))
    assert not data["check"]["ok"]
    found = [f for f in data["check"]["findings"] if f["invariant"] == 3]
    # The row tampered with, at its time (10 rows a second) and where the base stood.
    assert found and all(f["robot"] == 1 for f in found)
    assert min(abs(f["t"] - (row - 1) / 10.0) for f in found) < 0.2
    # The page draws them without an error, at their time.
    probe = probe_page(page, f"probe={found[0]['t']:.3f}")
    assert probe["errors"] == [] and probe["times"][0]["t"] == pytest.approx(found[0]["t"], abs=1e-3)
