"""The robot's side trusts no file either: recordings, models, calibration runs, velocity logs, videos, simulated runs
and sim.json are input, refused in one line with exit status 1 and nothing written; random damage to any of them
never gives an internal error or a traceback."""

from __future__ import annotations

import io
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, strategies as st

from conftest import PROGRESS, invoke
from test_mutations import EXAMPLES, cell_damage, damage_cell, damage_json, damage_rows, json_damage, row_damage

from mslice.io.formats.recordings import npz_bytes


def refused(result, *fragments: str) -> str:
    """The one error line of a refused command, holding every fragment."""
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output and "internal error" not in result.output
    lines = [line for line in result.stderr.splitlines() if line and not PROGRESS.match(line)]
    assert len(lines) == 1 and lines[0].startswith("mslice: error: "), lines
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def clean(result, written: Path | None = None) -> None:
    """Done (exit 0), or refused in one line with nothing written at ``written``; ``written`` is then removed for
    the next try."""
    assert result.exit_code in (0, 1), (result.exit_code, result.output)
    if result.exit_code == 1:
        refused(result)
        assert written is None or not written.exists(), written
    elif written is not None:
        written.unlink()


def damaged(path: Path, content: bytes, attempt) -> None:
    """Run ``attempt()`` with ``path`` holding ``content``, then put the file back as it was."""
    original = path.read_bytes()
    try:
        path.write_bytes(content)
        attempt()
    finally:
        path.write_bytes(original)


# Calibration: the run, the recording, the model ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def calibration(tmp_path_factory):
    """A 4 s calibration run, its recording (30 dots a frame) and a model trained on it for one epoch."""
    base = tmp_path_factory.mktemp("calibration")
    run = base / "c.run"
    assert invoke("lbvs", "plan", "-o", run, "--duration", 4, "--dots", 400, "-q").exit_code == 0
    assert invoke("lbvs", "synth", run, "--max-dots", 30, "-q").exit_code == 0
    model = base / "c.lbvs.npz"
    result = invoke("lbvs", "train", run / "recording.npz", "-o", model, "--epochs", 1, "-q")
    assert result.exit_code == 0, result.output
    return run, model


@pytest.mark.parametrize("setting, message", [
    ("camera.mount=[0,-100,-5]", "the camera stands -5 mm above the floor"),
    ("camera.mount=[0,-100,0]", "the camera stands 0 mm above the floor"),
    ("camera.mount_angles=[-1.5708,-0.5,0]", "no pixel of the camera sees the floor"),
])
def test_a_camera_that_never_sees_the_floor_is_refused(calibration, tmp_path, setting, message):
    run, _ = calibration
    refused(invoke("lbvs", "plan", "-o", tmp_path / "x.run", "--duration", 4, "-q", "--set", setting), "[camera]",
            message)
    assert not (tmp_path / "x.run").exists()
    refused(invoke("lbvs", "synth", run, "-o", tmp_path / "r.npz", "-q", "--set", setting), message)
    assert not (tmp_path / "r.npz").exists()


def test_synth_writes_its_frames_and_recording_together_or_neither(calibration, tmp_path):
    run, _ = calibration
    (tmp_path / "a file").write_text("in the way")
    refused(invoke("lbvs", "synth", run, "-q", "--frames", tmp_path / "frames", "-o", tmp_path / "a file" / "r.npz"),
            "cannot write")
    assert not (tmp_path / "frames").exists()


def test_a_text_file_is_not_an_npz_and_no_advice_to_unpickle_it(calibration, tmp_path):
    _, model = calibration
    text = tmp_path / "notes.npz"
    text.write_text("x,y\n1,2\n")
    line = refused(invoke("lbvs", "train", text, "-q"), "not an mslice calibration recording (not an NPZ archive)")
    assert "pickle" not in line
    refused(invoke("lbvs", "show", text), "not an mslice LBVS model (not an NPZ archive)")
    objects = tmp_path / "objects.npz"
    buffer = io.BytesIO()
    np.savez(buffer, meta=np.array([{"format": "mslice.lbvs.model"}], dtype=object))
    objects.write_bytes(buffer.getvalue())
    line = refused(invoke("lbvs", "show", objects), "it holds objects, which mslice never writes")
    assert "allow_pickle" not in line


@st.composite
def npz_damage(draw, arrays: dict[str, np.ndarray]):
    """A change to one of our NPZ files: a value, an array's type, shape or presence, the metadata, or its bytes."""
    kind = draw(st.sampled_from(["value", "value", "remove", "dtype", "shape", "meta", "bytes", "truncate"]))
    names = sorted(n for n in arrays if n != "meta" and arrays[n].size)
    name = draw(st.sampled_from(names))
    index = draw(st.integers(0, arrays[name].size - 1))
    value = draw(st.sampled_from([np.nan, np.inf, -np.inf, -1.0, 0.0, 1e300, -7.0, 0.5, 12345.0]))
    step = draw(st.sampled_from([-1.0, 1.0])) * 10.0 ** draw(st.floats(-7.0, 3.0))
    dtype = draw(st.sampled_from([np.float32, np.int64, np.uint8, np.bool_, "U4", np.complex128]))
    cut = draw(st.integers(1, 5000))
    meta = json.loads(str(arrays["meta"]))
    return kind, name, index, (value if draw(st.booleans()) else step), dtype, cut, draw(json_damage(meta))


def damaged_npz(content: bytes, arrays: dict[str, np.ndarray], damage) -> bytes:
    with np.errstate(all="ignore"):
        return _damaged_npz(content, arrays, damage)


def _damaged_npz(content: bytes, arrays: dict[str, np.ndarray], damage) -> bytes:
    kind, name, index, change, dtype, cut, meta_damage = damage
    if kind == "bytes":
        position = cut * 97 % len(content)
        return content[:position] + bytes([content[position] ^ 0xFF]) + content[position + 1:]
    if kind == "truncate":
        return content[:max(0, len(content) - cut * 50)]
    arrays = {n: a.copy() for n, a in arrays.items()}
    if kind == "remove":
        del arrays[name]
    elif kind == "dtype":
        arrays[name] = arrays[name].astype(dtype)
    elif kind == "shape":
        a = arrays[name]
        arrays[name] = a.reshape(-1)[:max(0, a.size - cut)] if a.ndim != 1 else a[:max(0, len(a) - cut)]
    elif kind == "meta":
        arrays["meta"] = np.array(damage_json(json.loads(str(arrays["meta"])), meta_damage))
    else:
        flat = arrays[name].reshape(-1)
        if flat.dtype.kind == "f":
            flat[index] = change if abs(change) > 1 or not np.isfinite(change) else flat[index] + change
        else:
            flat[index] = int(change) if np.isfinite(change) and abs(change) < 2**62 else -1
    return npz_bytes(arrays)


def npz_arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {name: data[name] for name in data.files}


@pytest.fixture(scope="module")
def calibration_work(calibration, tmp_path_factory):
    """A copy of the calibration's files that each example damages and puts back, with their arrays."""
    run, model = calibration
    work = tmp_path_factory.mktemp("calibration-work")
    shutil.copytree(run, work / "c.run")
    shutil.copy(model, work / "c.lbvs.npz")
    return work, npz_arrays(run / "recording.npz"), npz_arrays(model)


@given(data=st.data())
@EXAMPLES
def test_recording_damage_is_refused_cleanly(calibration_work, data):
    work, arrays, _ = calibration_work
    path, out = work / "c.run" / "recording.npz", work / "out.lbvs.npz"
    content = damaged_npz(path.read_bytes(), arrays, data.draw(npz_damage(arrays)))
    damaged(path, content, lambda: clean(invoke("lbvs", "train", path, "-o", out, "--epochs", 1, "-q"), out))


@given(data=st.data())
@EXAMPLES
def test_model_damage_is_refused_cleanly(calibration_work, data):
    work, _, arrays = calibration_work
    path = work / "c.lbvs.npz"
    content = damaged_npz(path.read_bytes(), arrays, data.draw(npz_damage(arrays)))
    damaged(path, content, lambda: clean(invoke("lbvs", "show", path, "--at", "0,0")))


RUN_FILES = ("run.json", "run.schedule.csv", "pattern.csv")
"""The calibration run's files that ``mslice lbvs synth`` reads."""


@given(data=st.data())
@EXAMPLES
def test_calibration_run_damage_is_refused_cleanly(calibration_work, data):
    work, _, _ = calibration_work
    name = data.draw(st.sampled_from(RUN_FILES))
    path, out = work / "c.run" / name, work / "r.npz"
    text = path.read_text()
    if name.endswith(".json"):
        text = damage_json(json.loads(text), data.draw(json_damage(json.loads(text))))
    elif data.draw(st.booleans()):
        text = damage_rows(text, data.draw(row_damage(text.count("\n") - 1)))
    else:
        text = damage_cell(text, data.draw(cell_damage(text.count("\n") - 1, text.split("\n", 1)[0].count(",") + 1)))[0]
    content = text.encode("utf-8", "surrogateescape")
    damaged(path, content, lambda: clean(invoke("lbvs", "synth", work / "c.run", "-o", out, "--max-dots", 20, "-q"),
                                         out))


# Tracking: the video and the velocity log ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    """A 24-frame 160 x 120 MP4 of 12 dots drifting right, and a velocity log covering it."""
    import imageio_ffmpeg
    from PIL import Image

    base = tmp_path_factory.mktemp("video")
    frames = base / "frames"
    frames.mkdir()
    yy, xx = np.mgrid[0:120, 0:160]
    start = np.random.default_rng(0).uniform([20, 20], [120, 100], size=(12, 2))
    for k in range(24):
        image = np.zeros((120, 160))
        for x, y in start + [k * 0.8, 0.0]:
            image += 255 * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / 4.0)
        Image.fromarray(np.clip(image, 0, 255).astype(np.uint8), mode="L").save(frames / f"f{k:03d}.png")
    path = base / "camera.mp4"
    subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-framerate", "30", "-i",
                    str(frames / "f%03d.png"), "-c:v", "libx264", "-pix_fmt", "yuv420p", str(path)], check=True)
    log = base / "velocities.csv"
    log.write_text("t,v,omega\n" + "".join(f"{k / 30:.6f},24.0,0.0\n" for k in range(31)))
    return path, log, frames


def test_a_video_tracks_into_a_recording(video, tmp_path):
    path, log, _ = video
    result = invoke("lbvs", "track", path, "--velocities", log, "-o", tmp_path / "r.npz", "-q")
    assert result.exit_code == 0, result.output
    with np.load(tmp_path / "r.npz") as rec:
        assert len(rec["t"]) == 24 and len(np.unique(rec["dot"])) >= 10


@pytest.mark.parametrize("case, message", [
    ("empty", "the file is empty, not a video"),
    ("text", "OpenCV cannot open this as a video"),
])
def test_a_file_that_is_no_video_is_refused_in_mslices_words_alone(video, tmp_path, case, message):
    """OpenCV's ffmpeg writes to the process's stderr from C: only a real process shows whether it stays quiet."""
    _, log, _ = video
    path = tmp_path / "camera.mp4"
    path.write_text("" if case == "empty" else "this is not a video\n")
    done = subprocess.run([sys.executable, "-m", "mslice", "lbvs", "track", str(path), "--velocities", str(log), "-o",
                           str(tmp_path / "r.npz"), "-q"], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 1
    assert done.stderr.splitlines() == [f"mslice: error: {path}: {message}"]
    assert not (tmp_path / "r.npz").exists()


def test_frames_of_two_sizes_and_frames_without_dots_are_refused(video, tmp_path):
    from PIL import Image

    _, log, frames = video
    mixed = tmp_path / "mixed"
    shutil.copytree(frames, mixed)
    Image.fromarray(np.zeros((100, 160), dtype=np.uint8), mode="L").save(mixed / "f005.png")
    refused(invoke("lbvs", "track", mixed, "--velocities", log, "--frame-rate", 30, "-o", tmp_path / "r.npz", "-q"),
            "f005.png: frame 5 is 160 x 100 px, but the first frame is 160 x 120 px")
    dark = tmp_path / "dark"
    dark.mkdir()
    for k in range(5):
        Image.fromarray(np.full((120, 160), 3, dtype=np.uint8), mode="L").save(dark / f"f{k}.png")
    refused(invoke("lbvs", "track", dark, "--velocities", log, "--frame-rate", 30, "-o", tmp_path / "r.npz", "-q"),
            f"{dark}: no dot was found in any of its 5 frames")
    assert not (tmp_path / "r.npz").exists()


@given(data=st.data())
@EXAMPLES
def test_velocity_log_damage_is_refused_cleanly(video, data):
    path, log, _ = video
    text = log.read_text()
    if data.draw(st.booleans()):
        text = damage_rows(text, data.draw(row_damage(text.count("\n") - 1)))
    else:
        text = damage_cell(text, data.draw(cell_damage(text.count("\n") - 1, 3)))[0]
    out = path.with_name("r.npz")
    damaged(log, text.encode("utf-8", "surrogateescape"),
            lambda: clean(invoke("lbvs", "track", path, "--velocities", log, "-o", out, "-q"), out))


@given(data=st.data())
@EXAMPLES
def test_video_damage_is_refused_cleanly(video, data):
    path, log, _ = video
    content = bytearray(path.read_bytes())
    kind = data.draw(st.sampled_from(["flip", "zero", "truncate", "insert"]))
    at = data.draw(st.integers(0, len(content) - 1))
    size = data.draw(st.integers(1, 400))
    if kind == "flip":
        content[at] ^= data.draw(st.integers(1, 255))
    elif kind == "zero":
        content[at:at + size] = bytes(len(content[at:at + size]))
    elif kind == "truncate":
        del content[at:]
    else:
        content[at:at] = bytes(data.draw(st.lists(st.integers(0, 255), min_size=1, max_size=40)))
    out = path.with_name("r.npz")
    damaged(path, bytes(content), lambda: clean(invoke("lbvs", "track", path, "--velocities", log, "--frame-rate", 30,
                                                       "-o", out, "-q"), out))


# The simulation: robotN.sim.csv, sim.json and job.json's simulation entry ------------------------------------------


@pytest.fixture(scope="module")
def simulated(two_robot_plan, tmp_path_factory):
    """The two-robot box (conftest), simulated."""
    job = _copy(two_robot_plan, tmp_path_factory.mktemp("simulated"))
    assert invoke("simulate", job, "-q", "--jobs", 1).exit_code == 0
    return job


def _copy(job: Path, tmp_path: Path) -> Path:
    copy = tmp_path / job.name
    shutil.copytree(job, copy)
    return copy


def test_simulate_refuses_a_negative_seed(simulated, tmp_path):
    job = _copy(simulated, tmp_path)
    before = {p.name: p.read_bytes() for p in job.iterdir()}
    refused(invoke("simulate", job, "--seed", -1, "-q"), "--seed must be a whole number from 0 up, got -1")
    assert {p.name: p.read_bytes() for p in job.iterdir()} == before


def test_view_reads_a_simulation_on_its_own_motor_clock(simulated, tmp_path):
    job = _copy(simulated, tmp_path)
    assert invoke("simulate", job, "-q", "--jobs", 1, "--set", "sim.motor_rate=15").exit_code == 0
    assert invoke("view", job, "-q").exit_code == 0
    report = json.loads((job / "sim.json").read_text())
    assert report["settings"]["sim"]["motor_rate"] == 15
    rows = (job / "robot1.sim.csv").read_text().splitlines()
    assert rows[2].startswith("0.066667,")


def _with_row(text: str, line: int, column: int, value: str) -> str:
    lines = text.split("\n")
    cells = lines[line - 1].split(",")
    cells[column] = value
    lines[line - 1] = ",".join(cells)
    return "\n".join(lines)


@pytest.mark.parametrize("case, message", [
    ("deviation", "robot1.sim.csv: line 701: deviation is 'x1', not a number"),
    ("theta", "robot1.sim.csv: line 501: theta is 'abc', not a number"),
    ("swapped", "robot1.sim.csv: line 2: the base is "),
    ("copied", "robot2.sim.csv: line 2: the base is "),
    ("past the end", "is past the end of the robot's schedule"),
    ("cut short", "says the robot ran its whole"),
    ("other motor clock", "robot1.sim.csv: line 3: t = 0.033333 s where the 15 Hz motor update is at 0.066667 s"),
    ("zero motor rate", "sim.json (settings): [sim] motor_rate: 0 Hz must be more than 0 Hz"),
    ("other plan", "robots[0].print_time is 999 s, but robot 1's schedule lasts"),
])
def test_a_damaged_or_foreign_simulation_is_refused_in_one_line(simulated, tmp_path, case, message):
    job = _copy(simulated, tmp_path)
    one, two = (job / "robot1.sim.csv").read_text(), (job / "robot2.sim.csv").read_text()
    report = json.loads((job / "sim.json").read_text())
    if case == "deviation":
        (job / "robot1.sim.csv").write_text(_with_row(one, 701, 9, "x1"))
    elif case == "theta":
        (job / "robot1.sim.csv").write_text(_with_row(one, 501, 3, "abc"))
    elif case == "swapped":
        (job / "robot1.sim.csv").write_text(two)
        (job / "robot2.sim.csv").write_text(one)
    elif case == "copied":
        (job / "robot2.sim.csv").write_text(one)
    elif case == "past the end":
        last = one.splitlines()[-1].split(",")
        extra = [",".join([f"{float(last[0]) + k / 30:.6f}"] + last[1:]) for k in range(1, 40)]
        (job / "robot1.sim.csv").write_text(one + "\n".join(extra) + "\n")
    elif case == "cut short":
        (job / "robot1.sim.csv").write_text("".join(one.splitlines(keepends=True)[:3000]))
    elif case in ("other motor clock", "zero motor rate"):
        report["settings"]["sim"]["motor_rate"] = 15 if case == "other motor clock" else 0
    else:
        report["robots"][0]["print_time"] = 999
    (job / "sim.json").write_text(json.dumps(report))
    before = {p.name: p.read_bytes() for p in job.iterdir()}
    refused(invoke("view", job, "-o", tmp_path / "page.html", "-q"), message)
    assert not (tmp_path / "page.html").exists()
    assert {p.name: p.read_bytes() for p in job.iterdir()} == before


SIM_TOLERANCE = {"t": 1e-6, "layer": 0.5, "extruding": 0.5, "x": 101.0, "y": 101.0}
"""Columns of ``robotN.sim.csv`` a change of which beyond this makes the run not this robot's (x and y: beyond
``sim.give_up``, 100 mm, from the plan): the check must refuse it."""


@pytest.fixture(scope="module")
def sim_work(simulated, tmp_path_factory):
    """A copy of the simulated job that each example damages and puts back."""
    return _copy(simulated, tmp_path_factory.mktemp("sim-work"))


@given(data=st.data())
@EXAMPLES
def test_simulated_run_damage_is_refused_cleanly(sim_work, data):
    path, page = sim_work / "robot1.sim.csv", sim_work.parent / "page.html"
    text = path.read_text()
    rows = text.count("\n") - 1
    if data.draw(st.booleans()):
        content = damage_rows(text, data.draw(row_damage(rows))).encode("ascii")
        damaged(path, content, lambda: refused(invoke("view", sim_work, "-o", page, "-q")))
        return
    damage = data.draw(cell_damage(rows, text.split("\n", 1)[0].count(",") + 1))
    changed, column, change = damage_cell(text, damage)
    must_refuse = (change is None and not (column == "deviation" and damage[2] == "")) or (
        change is not None and abs(change) > SIM_TOLERANCE.get(column, np.inf))

    def attempt():
        result = invoke("view", sim_work, "-o", page, "-q")
        code = result.exit_code
        clean(result, page)
        assert code == 1 or not must_refuse, (column, damage)

    damaged(path, changed.encode("utf-8", "surrogateescape"), attempt)


@given(data=st.data())
@EXAMPLES
def test_sim_json_damage_is_refused_cleanly(sim_work, data):
    path, page = sim_work / "sim.json", sim_work.parent / "page.html"
    document = json.loads(path.read_text())
    content = damage_json(document, data.draw(json_damage(document))).encode()
    damaged(path, content, lambda: clean(invoke("view", sim_work, "-o", page, "-q"), page))


@given(data=st.data())
@EXAMPLES
def test_the_jobs_simulation_entry_damage_is_refused_cleanly(sim_work, data):
    path, page = sim_work / "job.json", sim_work.parent / "page.html"
    document = json.loads(path.read_text())
    entry = {"simulation": document["simulation"]}
    damage = data.draw(json_damage(entry))
    content = json.dumps({**document, **json.loads(damage_json(entry, damage))}).encode()
    damaged(path, content, lambda: clean(invoke("view", sim_work, "-o", page, "-q"), page))


def test_simulate_reports_how_close_the_robots_came_in_closed_loop(simulated):
    """The two robots of the box follow their plans within a few millimetres: their least simulated gap is the
    plan's closest approach within 5 mm, above the safety distance; their patterns stay apart."""
    report = json.loads((simulated / "sim.json").read_text())["between_robots"]
    planned = json.loads((simulated / "job.json").read_text())["plan"]["closest_approach"]
    assert report["safety_distance"] == 50.0
    assert report["least"]["robots"] == [1, 2]
    assert abs(report["least"]["least"] - planned["gap"]) < 5.0 and report["least"]["least"] > 50.0
    assert report["patterns"]["least"]["least"] > 0.0


def test_training_with_a_profile_of_another_image_size_is_refused(calibration, tmp_path):
    """The lens fit starts from the robot's profile: one whose camera takes another image than the recording's is
    the wrong profile, said in one line, nothing written."""
    run, _ = calibration
    refused(invoke("lbvs", "train", run / "recording.npz", "-o", tmp_path / "m.npz", "--epochs", 1, "-q", "--set",
                   "camera.resolution=[800,600]"), "the profile's camera takes 800x600 px, the recording is of 640x480 px")
    assert not (tmp_path / "m.npz").exists()
