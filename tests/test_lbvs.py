"""mslice lbvs: the calibration run, synthetic and tracked recordings, learning L_e, its files and picture."""

from __future__ import annotations

import json
import math
import re
import zipfile

import numpy as np
import pytest
import shapely

from mslice.camera import camera_for, sees
from mslice.geometry import floor_to_frame
from mslice.io.formats.recordings import read_model, read_recording, read_run, recording_bytes
from mslice.lbvs import poses_at
from mslice.lbvs.run import view_points
from mslice.projector.homography import homography_for
from mslice.robot.kinematics import kinematics_for

from conftest import invoke


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """A 30 s mixed calibration run and its synthetic recording (150 dots a frame)."""
    base = tmp_path_factory.mktemp("lbvs")
    run = base / "c.run"
    assert invoke("lbvs", "plan", "-o", run, "--duration", 30, "-q").exit_code == 0
    result = invoke("lbvs", "synth", run, "--max-dots", 150, "-q")
    assert result.exit_code == 0, result.output
    return run


def test_the_run_keeps_every_limit_and_stays_inside_the_projected_floor(short_run):
    profile, run, dots, doc = read_run(short_run)
    r = profile.robot
    assert len(dots) == 10000 and doc["style"] == "mixed"
    assert 30.0 <= run.duration < 36.0
    assert np.abs(run.v).max() <= 0.9 * r.max_speed + 1e-6
    assert np.abs(run.omega).max() <= 0.9 * r.max_angular_speed + 1e-6
    wheels = np.abs(run.v) + 0.5 * r.wheel_separation * np.abs(run.omega)
    assert wheels.max() <= 0.9 * r.max_wheel_speed + 1e-6
    dt = np.diff(run.t)
    assert (np.abs(np.diff(run.v)) / dt).max() <= r.max_accel
    assert (np.abs(np.diff(run.omega)) / dt).max() <= r.max_angular_accel
    assert run.v[0] == 0 and run.omega[0] == 0 and run.v[-1] == 0 and run.omega[-1] == 0
    # Driving and turning at once for much of the run, both ways round, at several speeds.
    both = (np.abs(run.v) > 0.1 * r.max_speed) & (np.abs(run.omega) > 0.1 * r.max_angular_speed)
    assert both.mean() > 0.5
    assert (run.v > 0).any() and (run.v < 0).any() and (run.omega > 0).any() and (run.omega < 0).any()
    assert len({round(abs(c["v"]), 3) for c in doc["commands"]}) >= 3
    # The base and the floor the middle of the image sees stay inside the projected floor.
    homography = homography_for(profile.projector)
    w, h = profile.projector.resolution
    floor = shapely.Polygon(homography.to_floor([[0, 0], [w, 0], [w, h], [0, h]]))
    points = view_points(camera_for(profile.camera), kinematics_for(r))
    world = floor_to_frame(run.x, run.y, run.theta, points).reshape(-1, 2)
    assert shapely.contains_xy(floor, world[:, 0], world[:, 1]).all()


def test_the_papers_run_drives_straight_then_spins(tmp_path):
    run_dir = tmp_path / "p.run"
    assert invoke("lbvs", "plan", "-o", run_dir, "--style", "paper", "--duration", 20, "-q").exit_code == 0
    _, run, _, doc = read_run(run_dir)
    assert all(c["v"] == 0 or c["omega"] == 0 for c in doc["commands"])
    assert not ((np.abs(run.v) > 1e-6) & (np.abs(run.omega) > 1e-6) & (run.t > 5)).all()


def test_the_run_is_the_same_for_the_same_seed_and_differs_for_another(tmp_path):
    for name, seed in (("a", 3), ("b", 3), ("c", 4)):
        assert invoke("lbvs", "plan", "-o", tmp_path / name, "--duration", 10, "--seed", seed, "-q").exit_code == 0
    same = [(tmp_path / x / "run.schedule.csv").read_bytes() for x in "abc"]
    assert same[0] == same[1] != same[2]
    assert (tmp_path / "a" / "pattern.png").read_bytes() == (tmp_path / "b" / "pattern.png").read_bytes()


@pytest.mark.parametrize("args, message", [
    (["--at", "1150,0"], "outside the projected floor"),
    (["--duration", "0"], "--duration must be more than 0"),
    (["--seed", "-1"], "--seed must be a whole number"),
])
def test_impossible_runs_are_refused_in_one_line(tmp_path, args, message):
    result = invoke("lbvs", "plan", "-o", tmp_path / "x.run", "-q", *args)
    assert result.exit_code == 1
    assert message in result.output and len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "x.run").exists()


def test_a_synthetic_recording_follows_the_camera_model(short_run):
    profile, run, dots, _ = read_run(short_run)
    rec = read_recording(short_run / "recording.npz")
    c = profile.camera
    assert rec.source == "synth" and rec.frames == int(run.duration * c.frame_rate) + 1
    # Stamped a latency after exposure.
    assert rec.t[0] == pytest.approx(c.latency) and np.diff(rec.t) == pytest.approx(1 / c.frame_rate)
    per_frame = np.bincount(rec.frame, minlength=rec.frames)
    # 150 tracked, 2 % lost in any frame.
    assert per_frame.max() <= 150 and per_frame.mean() == pytest.approx(150 * 0.98, rel=0.02)
    # Positions: the model's projection of each dot plus noise of 0.25 px.
    camera = camera_for(c)
    exposed = rec.t - c.latency
    poses = poses_at(run, exposed[rec.frame])
    local = np.stack([floor_to_frame(*p, dots[[d]])[0, 0] for p, d in zip(poses[:3000], rec.dot[:3000])])
    exact, seen = sees(camera, local)
    assert seen.all()
    error = rec.u[:3000] - exact
    assert np.std(error) == pytest.approx(0.25, rel=0.08) and abs(np.mean(error)) < 0.02


@pytest.fixture(scope="module")
def trained(short_run):
    model = short_run / "robot.lbvs.npz"
    result = invoke("lbvs", "train", short_run / "recording.npz", "-o", model, "--epochs", 4, "-q")
    assert result.exit_code == 0, result.output
    return model, result.output


def test_training_recovers_the_interaction_matrix_and_the_latency(trained):
    path, output = trained
    model = read_model(path)
    m = model.metrics
    assert m["delay"] == pytest.approx(0.1, abs=0.01)
    # The structured and the lens fits are exact for a pinhole lens: far inside 2 %; the MLP after four short
    # epochs within 5 %.
    assert m["planar"]["truth"]["median"] < 0.005 and m["camera"]["truth"]["median"] < 0.005
    assert m["mlp"]["truth"]["median"] < 0.05
    assert model.default in ("planar", "camera")
    # The held-out flow error is the noise floor: two noisy positions of 0.25 px, 0.5 px.
    assert m["noise_floor"] == pytest.approx(0.5)
    assert m["planar"]["held_out_rms"] == pytest.approx(0.5, rel=0.05)
    assert m["camera"]["held_out_rms"] == pytest.approx(0.5, rel=0.05)
    assert "(default)" in output and "latency 0.1" in output
    # Each column on its own, over the floor within 1.2 m past the body.
    columns = m["camera"]["truth"]["columns"]
    assert columns["pixels"] > 1000 and columns["v"]["p90"] < 0.015 and columns["omega"]["p90"] < 0.015
    assert "lens fit (pinhole), found against the profile's and the recording's truth:" in output


@pytest.mark.parametrize("camera, profile", [
    # The default camera pitched 8 degrees further down than its profile says.
    (["--set", "camera.mount_angles=[-1.570796,0.959626,0]"], []),
    # A 160 degree fisheye on a mount turned 70 degrees from the default, its profile right.
    (["--set", "camera.model=fisheye", "--set", "camera.fov=[2.792527,2.094395]",
      "--set", "camera.mount_angles=[-0.349066,0.82,0]"], None),
])
def test_the_lens_fit_finds_the_camera_and_its_matrix(short_run, tmp_path, camera, profile):
    recording, model = tmp_path / "r.npz", tmp_path / "r.lbvs.npz"
    assert invoke("lbvs", "synth", short_run, "-o", recording, "--max-dots", 150, "-q", *camera).exit_code == 0
    result = invoke("lbvs", "train", recording, "-o", model, "--epochs", 1, "-q",
                    *(camera if profile is None else profile))
    assert result.exit_code == 0, result.output
    trained = read_model(model)
    m = trained.metrics
    assert trained.default == "camera"
    for column in ("v", "omega"):
        assert m["camera"]["truth"]["columns"][column]["median"] < 0.005
        assert m["camera"]["truth"]["columns"][column]["p90"] < 0.015
    found = m["camera"]["found"]["mount_angles"]
    truth = m["camera"]["truth_settings"]["mount_angles"]
    assert found == pytest.approx(truth, abs=0.01)
    assert trained.lens.model == ("fisheye" if profile is None else "pinhole")


def test_training_is_deterministic_for_a_seed(short_run, trained, tmp_path):
    again = tmp_path / "again.npz"
    assert invoke("lbvs", "train", short_run / "recording.npz", "-o", again, "--epochs", 4, "-q").exit_code == 0
    assert again.read_bytes() == trained[0].read_bytes()


def test_the_profiles_figures_reach_the_recording_and_the_training(short_run, tmp_path):
    """Planted: a camera three times later and four times noisier than the profile says by default."""
    noisy = tmp_path / "noisy.npz"
    result = invoke("lbvs", "synth", short_run, "-o", noisy, "--max-dots", 60, "-q", "--set", "camera.latency=0.3",
                    "--set", "camera.pixel_noise=1.0", "--set", "camera.dropout=0.5")
    assert result.exit_code == 0, result.output
    rec = read_recording(noisy)
    assert rec.t[0] == pytest.approx(0.3)
    assert np.bincount(rec.frame).mean() == pytest.approx(30, rel=0.1)
    model = tmp_path / "noisy.lbvs.npz"
    assert invoke("lbvs", "train", noisy, "-o", model, "--epochs", 1, "-q").exit_code == 0
    m = read_model(model).metrics
    assert m["delay"] == pytest.approx(0.3, abs=0.03)
    assert m["noise_floor"] == pytest.approx(2.0) and m["planar"]["held_out_rms"] == pytest.approx(2.0, rel=0.05)


def test_show_prints_the_matrix_at_a_pixel_beside_the_camera_models(trained):
    path, _ = trained
    result = invoke("lbvs", "show", path, "--at", "320,300")
    assert result.exit_code == 0, result.output
    rows = [re.findall(r"-?\d+\.\d+", line) for line in result.output.splitlines()[1:]]
    learned, true = (np.array(r, dtype=float) for r in rows)
    assert np.allclose(learned, true, rtol=0.01, atol=0.01 * np.abs(true).max())
    picture = path.with_name("robot.lbvs.png")
    assert invoke("lbvs", "show", path).exit_code == 0
    assert picture.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    outside = invoke("lbvs", "show", path, "--at", "700,10")
    assert outside.exit_code == 2 and "outside the 640 x 480 image" in outside.output


def test_tracking_rendered_frames_recovers_the_dots_within_a_tenth_of_a_pixel(tmp_path):
    run_dir = tmp_path / "t.run"
    assert invoke("lbvs", "plan", "-o", run_dir, "--duration", 1, "-q").exit_code == 0
    frames = tmp_path / "frames"
    assert invoke("lbvs", "synth", run_dir, "--frames", frames, "-q").exit_code == 0
    out = tmp_path / "tracked.npz"
    result = invoke("lbvs", "track", frames, "--velocities", frames / "velocities.csv", "-o", out, "-q")
    assert result.exit_code == 0, result.output
    rec = read_recording(out)
    profile, run, dots, _ = read_run(run_dir)
    camera = camera_for(profile.camera)
    kin = kinematics_for(profile.robot)
    assert rec.source == "track" and rec.frames == int(run.duration * profile.camera.frame_rate + 1e-9) + 1
    errors = []
    for k in range(0, rec.frames, 10):
        pose = poses_at(run, np.array([k / profile.camera.frame_rate]))[0]
        exact, seen = sees(camera, floor_to_frame(*pose, dots)[0], kin.base_radius, profile.robot.body_height)
        exact = exact[seen]
        found = rec.u[rec.frame == k]
        assert len(found) >= 100
        errors += np.min(np.linalg.norm(found[:, None, :] - exact[None, :, :], axis=2), axis=1).tolist()
    assert np.median(errors) < 0.1
    # Tracks last: most dots are followed from frame to frame under one id.
    first, last = set(rec.dot[rec.frame == 0]), set(rec.dot[rec.frame == 1])
    assert len(first & last) >= 0.9 * len(first)


def _tamper(source, target, **changes):
    with np.load(source) as data:
        arrays = {name: data[name] for name in data.files}
    for name, value in changes.items():
        if value is None:
            arrays.pop(name)
        else:
            arrays[name] = value
    np.savez(target, **arrays)
    return target


@pytest.mark.parametrize("change, message", [
    ({"u": "nan"}, "u[0, 0] is nan, not a finite number"),
    ({"frame": "reversed"}, "frame is not in order"),
    ({"log_t": None}, "log_t is missing"),
    ({"meta": "version"}, "format version 99"),
    ({"u": "outside"}, "outside the 640 x 480 image"),
])
def test_a_damaged_recording_is_refused_in_one_line(short_run, tmp_path, change, message):
    source = short_run / "recording.npz"
    with np.load(source) as data:
        arrays = {name: data[name] for name in data.files}
    (name, how), = change.items()
    if how == "nan":
        arrays["u"] = arrays["u"].copy()
        arrays["u"][0, 0] = np.nan
    elif how == "reversed":
        arrays["frame"] = arrays["frame"][::-1].copy()
    elif how == "outside":
        arrays["u"] = arrays["u"].copy()
        arrays["u"][5] = [700.0, 10.0]
    elif how == "version":
        meta = json.loads(str(arrays["meta"]))
        meta["version"] = 99
        arrays["meta"] = np.array(json.dumps(meta))
    else:
        arrays.pop(name)
    target = tmp_path / "bad.npz"
    np.savez(target, **arrays)
    result = invoke("lbvs", "train", target, "-o", tmp_path / "m.npz", "-q")
    assert result.exit_code == 1, result.output
    assert message in result.output and len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "m.npz").exists()


def test_files_that_are_not_recordings_or_models_are_refused(tmp_path, trained):
    text = tmp_path / "notes.npz"
    text.write_text("hello")
    assert "not an mslice calibration recording" in invoke("lbvs", "train", text, "-q").output
    with zipfile.ZipFile(tmp_path / "empty.npz", "w"):
        pass
    assert "no metadata" in invoke("lbvs", "show", tmp_path / "empty.npz").output
    with np.load(trained[0]) as data:
        arrays = {name: data[name] for name in data.files}
    arrays["weight1"] = arrays["weight1"][:, :10]
    np.savez(tmp_path / "cut.npz", **arrays)
    result = invoke("lbvs", "show", tmp_path / "cut.npz", "--at", "1,1")
    assert result.exit_code == 1 and "weight1 has shape 64 x 10, not 64 x 64" in result.output


def test_recordings_are_written_byte_for_byte_the_same(short_run):
    rec = read_recording(short_run / "recording.npz")
    assert recording_bytes(rec) == (short_run / "recording.npz").read_bytes()


def test_a_recording_the_robot_never_turned_in_cannot_teach_the_turn_column(short_run, tmp_path):
    rec = read_recording(short_run / "recording.npz")
    still = _tamper(short_run / "recording.npz", tmp_path / "still.npz", log_omega=np.zeros_like(rec.log_omega))
    result = invoke("lbvs", "train", still, "--delay", "0.1", "-q")
    assert result.exit_code == 1 and "never turned" in result.output
    assert math.isfinite(rec.t[-1])


def _damaged_run(source, target, how):
    import shutil

    shutil.copytree(source, target)
    if how == "no run.json":
        (target / "run.json").unlink()
    elif how == "dot_radius":
        doc = json.loads((target / "run.json").read_text())
        doc["dot_radius"] = "big"
        (target / "run.json").write_text(json.dumps(doc))
    elif how == "dot renumbered":
        lines = (target / "pattern.csv").read_text().splitlines(keepends=True)
        lines[3] = "7" + lines[3][lines[3].index(","):]
        (target / "pattern.csv").write_text("".join(lines))
    elif how == "schedule cut":
        lines = (target / "run.schedule.csv").read_text().splitlines(keepends=True)
        (target / "run.schedule.csv").write_text("".join(lines[:50] + lines[51:]))
    return target


@pytest.mark.parametrize("how, message", [
    ("no run.json", "not a calibration run folder (no run.json"),
    ("dot_radius", "dot_radius is 'big', not a size in mm"),
    ("dot renumbered", "pattern.csv: line 4: dot is 7, not 2"),
    ("schedule cut", "run.schedule.csv: line 51: t = "),
])
def test_a_damaged_run_folder_is_refused_in_one_line(short_run, tmp_path, how, message):
    run = _damaged_run(short_run, tmp_path / "d.run", how)
    result = invoke("lbvs", "synth", run, "-o", tmp_path / "r.npz", "-q")
    assert result.exit_code == 1, result.output
    assert message in result.output and len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "r.npz").exists()


@pytest.mark.parametrize("case, message", [
    ("log backwards", "velocities.csv: line 4: t = 0.01 s is not after the row before (0.02 s)"),
    ("log too short", "the log runs from 0 to 0.02 s, but the frames from 0 to 0.0333333 s"),
    ("no frames", "no PNG frames in this folder"),
    ("junk frame", "frame_00001.png: not a readable PNG image"),
    ("frame rate", "--frame-rate must be more than 0 and at most 1000 Hz, got 0"),
])
def test_tracking_bad_input_is_refused_in_one_line(tmp_path, case, message):
    from PIL import Image

    frames = tmp_path / "frames"
    frames.mkdir()
    if case != "no frames":
        for k in range(2):
            Image.fromarray(np.zeros((48, 64), dtype=np.uint8), mode="L").save(frames / f"frame_{k:05d}.png")
    if case == "junk frame":
        (frames / "frame_00001.png").write_bytes(b"not a picture")
    times = {"log backwards": "0,0.02,0.01", "log too short": "0,0.01,0.02"}.get(case, "0,0.5,1")
    log = tmp_path / "velocities.csv"
    log.write_text("t,v,omega\n" + "".join(f"{t},1.0,0.0\n" for t in times.split(",")))
    extra = ["--frame-rate", "0"] if case == "frame rate" else ["--frame-rate", "30"]
    result = invoke("lbvs", "track", frames, "--velocities", log, "-o", tmp_path / "r.npz", "-q", *extra)
    assert result.exit_code == 1, result.output
    assert message in result.output and len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "r.npz").exists()
