"""Files are input, and writing loses nothing: tampered job directories are refused with one line, never checked
clean, never a crash; every write is all or nothing under signals, full disks and permissions."""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from conftest import EXAMPLES, FAST, PROGRESS, invoke
from mslice.io.formats.csvtext import csv_text, fixed, labelled, shortest


def contents(folder: Path) -> dict[str, bytes]:
    """Every file below ``folder`` (hidden ones too), by relative name, with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def one_error_line(result, *fragments):
    """The command refused its input with exit status 1 and one line that says each fragment."""
    assert result.exit_code == 1, (result.exit_code, result.output)
    lines = [line for line in result.stderr.strip().splitlines() if not PROGRESS.match(line)]
    assert len(lines) == 1 and lines[0].startswith("mslice: error: "), lines
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


@pytest.fixture
def plan(tiny_plan, tmp_path):
    job = tmp_path / "tiny.job"
    shutil.copytree(tiny_plan, job)
    return job


def edit_lines(path: Path, change) -> None:
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(change(lines)))


def set_field(line: str, column: int, value: str) -> str:
    fields = line.rstrip("\n").split(",")
    fields[column] = value
    return ",".join(fields) + "\n"


SCHEDULE_EDITS = {
    "first row deleted": (lambda rows: rows[:1] + rows[2:], "line 2: t = 0.100000 s where the 10 Hz clock's tick is 0.000000 s"),
    "a row deleted": (lambda rows: rows[:100] + rows[101:], "line 101: t = 10.000000 s where"),
    "fifty rows deleted": (lambda rows: rows[:200] + rows[250:], "line 201: t = 24.900000 s where"),
    "the last row deleted": (lambda rows: rows[:-1], "the file was changed or cut short"),
    "a row repeated": (lambda rows: rows[:300] + rows[299:], "line 301: t = 29.800000 s where"),
    "a blank line": (lambda rows: rows[:10] + ["\n"] + rows[10:], "line 11 is blank"),
    "x is nan": (lambda rows: rows[:5] + [set_field(rows[5], 1, "nan")] + rows[6:], "line 6: x is nan, not a finite number"),
    "t is nan": (lambda rows: rows[:5] + [set_field(rows[5], 0, "nan")] + rows[6:], "line 6: t is nan, not a finite number"),
    "extruding is 2": (lambda rows: rows[:7] + [set_field(rows[7], 11, "2")] + rows[8:], "line 8: extruding is 2, not 0 or 1"),
    "a layer of 1.5": (lambda rows: rows[:7] + [set_field(rows[7], 12, "1.5")] + rows[8:], "line 8: layer is 1.5"),
    "an unknown motion": (lambda rows: rows[:7] + [set_field(rows[7], 13, "jump")] + rows[8:], "line 8: motion 'jump' is none of"),
    "a motion in capitals": (lambda rows: rows[:7] + [set_field(rows[7], 13, "PRINT")] + rows[8:], "line 8: motion 'PRINT' is none of"),
    "a motion cut short": (lambda rows: rows[:9] + [set_field(rows[9], 13, "prin")] + rows[10:], "line 10: motion 'prin' is none of"),
    "a motion with a carriage return": (lambda rows: rows[:9] + [rows[9].rstrip("\n") + "\r\n"] + rows[10:], "line 10: motion 'travel\\r' is none of"),
    "a column too many": (lambda rows: rows[:5] + [rows[5].rstrip("\n") + ",print\n"] + rows[6:], "line 6 has 15 columns, not 14"),
    "a column missing": (lambda rows: rows[:3] + [rows[3].rsplit(",", 1)[0] + "\n"] + rows[4:], "line 4 has 13 columns, not 14"),
    "a word for a number": (lambda rows: rows[:3] + [set_field(rows[3], 4, "fast")] + rows[4:], "line 4: v is 'fast', not a number"),
    "cut short": (lambda rows: rows[:-1] + [rows[-1][:10]], "the last line is cut short"),
    "another header": (lambda rows: [rows[0].replace("theta", "heading")] + rows[1:], "not an mslice schedule"),
}


@pytest.mark.parametrize("edit", sorted(SCHEDULE_EDITS))
def test_check_refuses_a_tampered_schedule(plan, edit):
    change, message = SCHEDULE_EDITS[edit]
    edit_lines(plan / "robot1.schedule.csv", change)
    one_error_line(invoke("check", plan), "robot1.schedule.csv", message)


def test_a_plan_read_on_two_workers_is_the_one_read_on_one_and_refused_at_the_same_file(tmp_path, monkeypatch):
    """Every robot's schedule and track are read on their own workers (a plan of many rows: here all of them): the
    same arrays as read in one process, and of several tampered files the one first in order (schedules, then
    tracks) is the one refused."""
    from conftest import extrude, write_mesh
    from shapely.geometry import box

    import mslice.io.readback as readback
    from mslice.io.readback import read_plan

    monkeypatch.setattr(readback, "PARALLEL_ROWS", 0)

    mesh = write_mesh(tmp_path / "long.stl", extrude(box(-300, -75, 300, 75), 0.4))
    job = tmp_path / "long.job"
    assert invoke("slice", mesh, "-o", job, "-q", "--no-previews").exit_code == 0
    assert invoke("split", job, "-q", "--no-previews", "--robots", "2", *FAST).exit_code == 0
    one, two = read_plan(job, jobs=1), read_plan(job, jobs=2)
    assert len(two.trajectories) == len(two.tracks) == 2
    for a, b in zip(one.trajectories + one.tracks, two.trajectories + two.tracks):
        for name, value in vars(a).items():
            assert np.array_equal(value, vars(b)[name]), name
    edit_lines(job / "robot1.pattern.csv", lambda rows: rows[:4] + [set_field(rows[4], 5, "nan")] + rows[5:])
    edit_lines(job / "robot2.schedule.csv", lambda rows: rows[:5] + [set_field(rows[5], 1, "nan")] + rows[6:])
    for jobs in ("1", "2"):
        one_error_line(invoke("check", job, "-j", jobs), "robot2.schedule.csv", "line 6: x is nan")


TRACK_EDITS = {
    "rows deleted": (lambda rows: rows[:20] + rows[30:], "line 21: frame 29 where frame 19 comes"),
    "u is nan": (lambda rows: rows[:4] + [set_field(rows[4], 5, "nan")] + rows[5:], "line 5: u is nan, not a finite number"),
    "a time off its frame": (lambda rows: rows[:4] + [set_field(rows[4], 1, "7.5")] + rows[5:], "line 5: t = 7.500000 s, but frame 3"),
}


def test_a_schedule_saved_with_windows_line_ends_is_refused_saying_so(plan):
    path = plan / "robot1.schedule.csv"
    path.write_bytes(path.read_bytes().replace(b"\n", b"\r\n"))
    result = invoke("check", plan)
    assert result.exit_code == 1
    assert result.output.strip().splitlines()[-1] == (f"mslice: error: {path}: not an mslice schedule: its lines end in "
                                                      "CR LF (an editor or spreadsheet saved it); mslice writes LF")


@pytest.mark.parametrize("edit", sorted(TRACK_EDITS))
def test_check_refuses_a_tampered_pattern_track(plan, edit):
    change, message = TRACK_EDITS[edit]
    edit_lines(plan / "robot1.pattern.csv", change)
    one_error_line(invoke("check", plan), "robot1.pattern.csv", message)


def test_check_fails_a_pattern_track_moved_on_the_floor_or_cut_at_its_end(plan):
    original = (plan / "robot1.pattern.csv").read_text()
    edit_lines(plan / "robot1.pattern.csv", lambda rows: rows[:50] + [set_field(rows[50], 2, f"{float(rows[50].split(',')[2]) + 5:.4f}")] + rows[51:])
    result = invoke("check", plan)
    assert result.exit_code == 1 and "invariant 7" in result.stdout
    assert "pattern frame 49 is not where the schedule's pose puts it on the floor by 4.99" in result.stdout
    (plan / "robot1.pattern.csv").write_text(original)
    edit_lines(plan / "robot1.pattern.csv", lambda rows: rows[:-1])
    result = invoke("check", plan)
    assert result.exit_code == 1 and "frames, the plan" in result.stdout


def test_pattern_refuses_a_schedule_with_nan_and_writes_nothing(plan):
    edit_lines(plan / "robot1.schedule.csv", lambda rows: rows[:9] + [set_field(rows[9], 2, "nan")] + rows[10:])
    before = contents(plan)
    one_error_line(invoke("pattern", plan, "--no-video"), "line 10: y is nan")
    assert contents(plan) == before


def rewrite_walls(job: Path, change) -> None:
    """Edit walls.json as a person might, and the digest job.json keeps of it too (so that the edit itself is seen)."""
    walls = json.loads((job / "walls.json").read_text())
    change(walls)
    data = json.dumps(walls).encode()
    (job / "walls.json").write_bytes(data)
    record = json.loads((job / "job.json").read_text())
    record["walls_sha256"] = hashlib.sha256(data).hexdigest()
    (job / "job.json").write_text(json.dumps(record))


def test_walls_changed_since_the_slice_are_refused_with_how_to_slice_again(plan):
    walls = json.loads((plan / "walls.json").read_text())
    walls["layers"][1]["loops"][0]["points"] = [[x + 500.0, y] for x, y in walls["layers"][1]["loops"][0]["points"]]
    (plan / "walls.json").write_text(json.dumps(walls))
    for command in ("check", "split", "pattern"):
        one_error_line(invoke(command, plan), "walls.json: changed since the model was sliced", "run mslice slice MODEL")


WALLS_EDITS = {
    "a nan point": (lambda w: w["layers"][0]["loops"][0]["points"][3].__setitem__(0, float("nan")), "not valid walls"),
    "a one-point loop": (lambda w: w["layers"][0]["loops"][0].__setitem__("points", [[0.0, 0.0]]),
                         "layer 0, loop 0: 1 points do not make a closed loop"),
    "an empty loop": (lambda w: w["layers"][1]["loops"][0].__setitem__("points", []), "layer 1, loop 0: points must be"),
    "a nan bead width": (lambda w: w.__setitem__("bead_width", float("nan")), "not valid walls"),
    "a string for a height": (lambda w: w["layers"][1].__setitem__("height", "0.4"), "layer 1: height must be a positive number"),
    "a loop of another island": (lambda w: w["layers"][0]["loops"][0].__setitem__("island", 7), "island 7 is none of"),
}


@pytest.mark.parametrize("edit", sorted(WALLS_EDITS))
def test_hand_edited_walls_are_refused_naming_the_layer(plan, edit):
    change, message = WALLS_EDITS[edit]
    rewrite_walls(plan, change)
    one_error_line(invoke("check", plan), "walls.json", message)


def edit_job(job: Path, change) -> None:
    record = json.loads((job / "job.json").read_text())
    change(record)
    (job / "job.json").write_text(json.dumps(record))


JOB_EDITS = {
    "no profile": (lambda j: j.pop("profile"), "job.json: profile is missing"),
    "a number for the profile": (lambda j: j.__setitem__("profile", 5), "the profile must be a table of sections"),
    "a number for the files": (lambda j: j.__setitem__("files", 7), "job.json: files must be a list"),
    "max_speed removed": (lambda j: j["profile"]["robot"].pop("max_speed"), "[robot] max_speed is missing from the profile"),
    "an unknown section": (lambda j: j.__setitem__("extras", {}), "job.json: unknown field 'extras'"),
    "an unknown profile section": (lambda j: j["profile"].__setitem__("lights", {}), "unknown profile section or key 'lights'"),
    "a schedule outside the job": (lambda j: j["robots"][0].__setitem__("schedule", "../robot1.schedule.csv"),
                                   "robots[0].schedule '../robot1.schedule.csv' is not a plain file name"),
    "a robot numbered twice": (lambda j: j["robots"][0].__setitem__("robot", 2), "robots[0].robot is 2, where robot 1 comes"),
    "a nan makespan": (lambda j: j["plan"].__setitem__("makespan", float("nan")), "not valid job"),
    "a junction on no layer": (lambda j: j["plan"]["junctions"].append({"layer": 9, "at": [0, 0], "overlap": 2, "robots": [1, 1]}),
                               "plan.junctions[0].layer is 9, outside 0 .. 1"),
    "another sample rate": (lambda j: j["plan"].__setitem__("sample_rate", 50), "plan.sample_rate is 50, but the profile's is 10"),
}


@pytest.mark.parametrize("edit", sorted(JOB_EDITS))
def test_hand_edited_job_files_are_refused_naming_the_field(plan, edit):
    change, message = JOB_EDITS[edit]
    edit_job(plan, change)
    one_error_line(invoke("check", plan), message)


def test_homes_far_off_or_turned_absurdly_are_refused_cleanly(plan):
    before = contents(plan)
    for homes in ("700,450,1e17", "700,450,1e15"):
        result = invoke("split", plan, "--homes", homes)
        assert result.exit_code == 2 and "a heading of 1e+" in result.stderr and "Warning" not in result.stderr
    one_error_line(invoke("split", plan, "--homes", "1e15,450"), "robot 1's home", "outside the projected image")
    assert contents(plan) == before


def test_no_python_warning_reaches_a_user(tmp_path):
    """In a real process, where no test filter is in force: a run that divides by zero somewhere shows nothing."""
    program = ("import sys, numpy, mslice.cli, mslice.profile as p\n"
               "listed = p.bundled_profiles\n"
               "p.bundled_profiles = lambda: (numpy.float64(1) / numpy.float64(0), listed())[1]\n"
               "sys.argv = ['mslice', 'profiles']\n"
               "mslice.cli.run()\n")
    done = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True)
    assert done.returncode == 0 and "Warning" not in done.stderr and done.stderr == ""


def trouble_while_writing(monkeypatch, name: str, trouble) -> None:
    """Make the writing of file ``name`` meet ``trouble()`` halfway through."""
    import mslice.io.files

    stage = mslice.io.files._stage

    def staged(target, data):
        if target.name != name:
            return stage(target, data)

        def write(out):
            out.write(b"half a file")
            trouble()

        return stage(target, write)

    monkeypatch.setattr(mslice.io.files, "_stage", staged)


def sigterm_while_writing(monkeypatch, name: str):
    """Make the writing of file ``name`` receive SIGTERM halfway, as a user's kill would."""
    trouble_while_writing(monkeypatch, name, lambda: os.kill(os.getpid(), signal.SIGTERM))


def disk_full_while_writing(monkeypatch, name: str):
    def full():
        raise OSError(errno.ENOSPC, "No space left on device")

    trouble_while_writing(monkeypatch, name, full)


@pytest.mark.parametrize("trouble", [sigterm_while_writing, disk_full_while_writing])
def test_split_stopped_while_writing_leaves_the_job_as_it_was(plan, monkeypatch, trouble):
    before = contents(plan)
    trouble(monkeypatch, "robot1.gcode")
    result = invoke("split", plan, "-q", "--no-previews", "--homes", "-330,0,0", *FAST)
    if trouble is sigterm_while_writing:
        assert result.exit_code == 128 + signal.SIGTERM and "stopped by SIGTERM: nothing was written" in result.stderr
    else:
        one_error_line(result, "robot1.gcode: cannot write: No space left on device")
    assert contents(plan) == before


@pytest.mark.parametrize("trouble", [sigterm_while_writing, disk_full_while_writing])
def test_pattern_stopped_while_writing_leaves_the_job_as_it_was(plan, monkeypatch, trouble):
    before = contents(plan)
    trouble(monkeypatch, "job.json")
    result = invoke("pattern", plan, "-q")
    assert result.exit_code in (1, 128 + signal.SIGTERM)
    assert contents(plan) == before


def test_sigint_during_the_video_leaves_no_video_and_no_temporary(plan, monkeypatch):
    import mslice.projector.frames

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(mslice.projector.frames, "render", interrupted)
    before = contents(plan)
    result = invoke("pattern", plan, "-q")
    assert result.exit_code != 0
    assert contents(plan) == before


def test_calibration_pattern_on_a_full_disk_leaves_neither_file(tmp_path, monkeypatch):
    disk_full_while_writing(monkeypatch, "calib.png")
    one_error_line(invoke("calib-pattern", "-o", tmp_path / "calib", "--dots", "50"), "No space left on device")
    assert os.listdir(tmp_path) == []


@pytest.fixture
def tiny_disk(tmp_path):
    """A 256 kB file system, full after a few files; skipped where mounting one is not allowed."""
    where = tmp_path / "disk"
    where.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(where)], capture_output=True).returncode:
        pytest.skip("cannot mount a small file system here")
    yield where
    subprocess.run(["umount", str(where)], capture_output=True)


def test_slice_onto_a_really_full_disk_leaves_no_folders(tiny_disk):
    result = invoke("slice", EXAMPLES / "sword.stl", "-o", tiny_disk / "new" / "folders" / "sword.job", "-q")
    one_error_line(result, "No space left on device")
    assert os.listdir(tiny_disk) == []


def test_a_read_only_job_is_refused_and_left_alone(plan):
    before = contents(plan)
    plan.chmod(0o555)
    try:
        one_error_line(invoke("split", plan, "-q", *FAST), "is read-only; refusing to change the job")
        assert contents(plan) == before
        assert oct(plan.stat().st_mode & 0o777) == "0o555"
    finally:
        plan.chmod(0o755)


def test_a_job_that_is_a_symbolic_link_is_updated_where_it_points(plan, tmp_path):
    link = tmp_path / "link.job"
    link.symlink_to(plan)
    result = invoke("split", link, "-q", "--no-previews", "--homes", "-330,0,0", *FAST, "--set", "fleet.safety_distance=40")
    assert result.exit_code == 0, result.output
    assert link.is_symlink() and json.loads((plan / "job.json").read_text())["profile"]["fleet"]["safety_distance"] == 40
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_split_from_inside_the_job_directory(plan):
    script = Path(sys.executable).with_name("mslice")
    command = [str(script)] if script.exists() else [sys.executable, "-m", "mslice"]
    done = subprocess.run(command + ["split", ".", "-q", "--no-previews", "--homes", "-330,0,0", *FAST], cwd=plan,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in plan.iterdir()) == ["job.json", "robot1.gcode", "robot1.pattern.csv",
                                                      "robot1.schedule.csv", "walls.gcode", "walls.json"]


def test_sigterm_during_planning_in_a_real_process_leaves_the_job_as_it_was(plan):
    before = contents(plan)
    script = Path(sys.executable).with_name("mslice")
    command = [str(script)] if script.exists() else [sys.executable, "-m", "mslice"]
    process = subprocess.Popen(command + ["split", str(plan), "--homes", "-330,0,0", *FAST], stderr=subprocess.PIPE,
                               text=True)
    for line in process.stderr:
        if "planning moves" in line:
            break
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 128 + signal.SIGTERM, stderr
    assert contents(plan) == before


def test_an_inherited_profile_is_found_beside_the_one_that_names_it(tmp_path):
    folder = tmp_path / "profiles"
    folder.mkdir()
    (folder / "base.toml").write_text('inherits = "prototype"\n[print]\nwalls = 3\n')
    (folder / "mine.toml").write_text('inherits = "base.toml"\ndescription = "three walls, fine layers"\n[print]\nlayer_height = 0.3\n')
    result = invoke("profiles", "show", folder / "mine.toml")
    assert result.exit_code == 0, result.output
    assert "walls = 3" in result.output and "layer_height = 0.3" in result.output
    (folder / "mine.toml").write_text('inherits = "base.toml"\ndescription = 7\n')
    one_error_line(invoke("profiles", "show", folder / "mine.toml"), "mine.toml: description must be a string, got 7")


@pytest.mark.parametrize("option, message", [
    (["--radius", "1e9"], "--radius must be more than 0 and at most 149 px"),
    (["--radius", "inf"], "--radius must be more than 0"),
    (["--radius", "nan"], "--radius must be more than 0"),
    (["--seed", "-1"], "--seed must be a whole number from 0 up, got -1"),
    (["--dots", "2000000000"], "--dots must be at most 1000000, got 2000000000"),
])
def test_calibration_pattern_refuses_what_it_cannot_draw(tmp_path, option, message):
    one_error_line(invoke("calib-pattern", "-o", tmp_path / "calib", *option), message)
    assert os.listdir(tmp_path) == []


def test_the_exit_statuses_a_script_can_rely_on(plan, tmp_path):
    assert invoke("check", plan, "-q").exit_code == 0
    assert invoke("check", tmp_path / "nothing").exit_code == 1
    assert invoke("check", plan, "--no-such-option").exit_code == 2
    readme = (EXAMPLES.parent / "README.md").read_text()
    assert "| 70 |" in readme and "| 2 |" in readme and "128 + the signal" in readme


def test_rows_of_a_checked_schedule_all_stand_on_the_tick(tiny_plan):
    """The file a controller reads: 10 Hz rows, the last at the end of the print."""
    rows = np.loadtxt(tiny_plan / "robot1.schedule.csv", delimiter=",", skiprows=1, usecols=0)
    assert np.allclose(rows[:-1], np.arange(len(rows) - 1) * 0.1, atol=1e-6)
    assert 0 < rows[-1] - rows[-2] <= 0.1 + 1e-6
    assert json.loads((tiny_plan / "job.json").read_text())["robots"][0]["samples"] == len(rows)


@given(st.lists(st.floats(min_value=-1e7, max_value=1e7) | st.just(math.nan), min_size=1, max_size=60),
       st.integers(min_value=0, max_value=7))
@settings(max_examples=300, deadline=None)
def test_numpy_formatted_cells_are_pythons_bytes(values, digits):
    """The vectorised CSV cells are exactly what %-formatting of the rounded values writes (NaN empty)."""
    values = np.array(values + [0.5, -0.5, 1e-9, -1e-9, 2.5e-7, -0.0, 9.9999999], dtype=float)
    want = [b"" if v != v else (b"%d" % v if digits == 0 else b"%.*f" % (digits, v))
            for v in (np.round(values, digits) + 0.0).tolist()]
    got = csv_text([fixed(values, digits)]).split(b"\n")[:-1]
    assert got == want


@given(st.lists(st.floats(min_value=1e-4, max_value=1e7) | st.floats(min_value=-1e7, max_value=-1e-4) |
                st.just(0.0), min_size=1, max_size=60))
@settings(max_examples=300, deadline=None)
def test_walls_json_numbers_are_the_ones_json_writes(values):
    """walls.json's coordinates, formatted by numpy (trailing zeros dropped), are json's text of the rounded
    values, and read back as those values."""
    values = np.array(values + [0.5, -1.0, 12.25, 100.0, 1e-4, -0.0], dtype=float)
    rounded = (np.round(values, 6) + 0.0).tolist()
    got = csv_text([shortest(values, 6)]).decode().split("\n")[:-1]
    assert got == [json.dumps(v) for v in rounded]
    assert [json.loads(text) for text in got] == rounded


def test_huge_values_are_formatted_by_python_the_same():
    values = np.array([3.0e9, -1.25e11, 7.0])
    assert csv_text([fixed(values, 7), labelled(np.array([1, 0, 1]), ["print", "travel"])]) == \
        b"3000000000.0000000,travel\n-125000000000.0000000,print\n7.0000000,travel\n"


def test_workers_die_with_a_parent_killed_outright(tmp_path):
    """SIGKILL leaves the parent no time to stop its workers: they die with it, printing nothing (they worked on
    and then printed a broken pipe's traceback)."""
    marker = tmp_path / "worker"
    script = (
        "import os, sys, time\n"
        "from mslice.pool import map_in_order\n"
        "def work(k):\n"
        f"    open({str(marker)!r} + str(os.getpid()), 'w').close()\n"
        "    time.sleep(20)\n"
        "    return k\n"
        "map_in_order(work, list(range(4)), 2)\n"
    )
    process = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE, text=True)
    for _ in range(100):
        if len(list(tmp_path.glob("worker*"))) == 2:
            break
        time.sleep(0.1)
    workers = [int(p.name[len("worker"):]) for p in tmp_path.glob("worker*")]
    assert len(workers) == 2
    process.kill()
    _, stderr = process.communicate(timeout=30)
    for _ in range(50):
        alive = [pid for pid in workers if Path(f"/proc/{pid}").exists()
                 and Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"]
        if not alive:
            break
        time.sleep(0.1)
    assert alive == [] and stderr == ""
