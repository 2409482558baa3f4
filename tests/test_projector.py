"""The projector: homography fitted from measured corners or a survey of many points, and the calibration pattern."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from click.testing import CliRunner
from matplotlib.image import imread

from mslice.cli import main
from mslice.errors import MsliceError
from mslice.profile import load_profile
from mslice.projector import Homography, calibration_pattern, fit_homography, homography_for
from mslice.projector.homography import fit_points

RESOLUTION = (800, 600)


def test_fit_from_four_corners_reproduces_a_known_projection():
    # A projector tilted over the floor: a real perspective, not just scale and shift.
    known = Homography(np.array([[0.31, 0.02, 410.0], [0.015, -0.34, 290.0], [2e-5, -3e-5, 1.0]]))
    image_corners = np.array([[0.0, 0.0], [800.0, 0.0], [800.0, 600.0], [0.0, 600.0]])
    floor_corners = known.to_floor(image_corners)
    fitted = fit_homography(floor_corners, RESOLUTION)
    rng = np.random.default_rng(3)
    floor = known.to_floor(np.column_stack([rng.uniform(0, 800, 500), rng.uniform(0, 600, 500)]))
    assert np.abs(fitted.to_pixels(floor) - known.to_pixels(floor)).max() < 1e-6
    assert np.abs(fitted.to_floor(fitted.to_pixels(floor)) - floor).max() < 1e-6


def test_prototype_floor_maps_to_the_whole_image():
    projector = load_profile("prototype").projector
    h = homography_for(projector)
    corners = h.to_pixels(projector.floor_corners)
    assert corners == pytest.approx(np.array([[0, 0], [800, 0], [800, 600], [0, 600]]), abs=1e-6)
    smallest, mean, largest = h.pixel_size(RESOLUTION)
    assert smallest == pytest.approx(1820 / 600, rel=1e-6) and largest == pytest.approx(2440 / 800, rel=1e-6)


@pytest.mark.parametrize("corners, message", [
    ([(0, 0), (100, 0), (200, 0), (0, 100)], "do not define a projection"),
    ([(0, 0), (100, 100), (100, 0), (0, 100)], "in order round the image"),
])
def test_bad_corners_are_refused(corners, message):
    with pytest.raises(MsliceError, match=message):
        fit_homography(corners, RESOLUTION)


def test_projector_fit_command():
    result = CliRunner().invoke(main, ["projector", "fit", "--corners", "-1000,800;1000,800;1000,-700;-1000,-700"])
    assert result.exit_code == 0, result.output
    first = result.stdout.splitlines()[0]
    assert first.startswith("homography = [[0.4")
    assert "one pixel covers" in result.stdout
    bad = CliRunner().invoke(main, ["projector", "fit", "--corners", "0,0;1,1"])
    assert bad.exit_code == 2 and "expected four corners" in bad.output


TRUE = fit_homography([(-1220, 910), (1220, 910), (1220, -910), (-1220, -910)], RESOLUTION)
"""The prototype's projector, as a survey would measure it."""


def _survey(seed: int, noise: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Twelve pixels on a 4 x 3 grid reaching the image's edges, their floor points read off a tape with
    ``noise`` mm of error."""
    u, v = np.meshgrid(np.linspace(8, 792, 4), np.linspace(8, 592, 3))
    pixels = np.column_stack([u.ravel(), v.ravel()])
    return TRUE.to_floor(pixels) + np.random.default_rng(seed).normal(0.0, noise, pixels.shape), pixels


def _edges() -> np.ndarray:
    """Pixels along the image's four edges: where a neighbouring tile takes over."""
    along, down = np.linspace(0, 800, 81), np.linspace(0, 600, 61)
    return np.vstack([np.column_stack([along, np.zeros(81)]), np.column_stack([along, np.full(81, 600.0)]),
                      np.column_stack([np.zeros(61), down]), np.column_stack([np.full(61, 800.0), down])])


def test_a_survey_of_twelve_points_fits_the_seams_within_the_tapes_error():
    """0.5 mm of tape error on each of 12 points: the fit puts the image's edges 0.34 mm (RMS) from the truth, and
    says what the survey's scatter was (0.44 mm, the noise it can see after the fit's eight unknowns)."""
    floor, pixels = _survey(0)
    fit = fit_points(floor, pixels)
    assert fit.outliers == ()
    off = np.linalg.norm(fit.homography.to_floor(_edges()) - TRUE.to_floor(_edges()), axis=1)
    assert math.sqrt((off ** 2).mean()) == pytest.approx(0.338, abs=0.001) and off.max() < 0.75
    assert fit.scatter == pytest.approx(0.439, abs=0.001)
    # Every point's residual, in mm and in pixels, and against the fit of the others.
    assert fit.floor_error == pytest.approx(np.linalg.norm(fit.homography.to_floor(pixels) - floor, axis=1))
    assert fit.pixel_error == pytest.approx(fit.floor_error / 3.04, rel=0.02)
    assert (fit.held_out > fit.floor_error).all()
    # Exact points give the projection exactly.
    exact = fit_points(TRUE.to_floor(pixels), pixels)
    assert np.abs(exact.homography.to_pixels(TRUE.to_floor(_edges())) - _edges()).max() < 1e-6


def test_a_misread_point_is_named_and_left_out():
    """One floor point read 20 mm off: judged by the fit of the other eleven it lies 19 mm away, 45 times their
    scatter; left out, the fit is as good as without it."""
    floor, pixels = _survey(0)
    floor[7] += [12.0, 16.0]
    fit = fit_points(floor, pixels)
    assert fit.outliers == (7,)
    assert fit.held_out[7] == pytest.approx(19.1, abs=0.1)
    off = np.linalg.norm(fit.homography.to_floor(_edges()) - TRUE.to_floor(_edges()), axis=1)
    assert math.sqrt((off ** 2).mean()) < 0.4


def test_the_fit_command_prints_every_residual_and_names_the_outlier(tmp_path):
    floor, pixels = _survey(0)
    floor[7] += [12.0, 16.0]
    survey = tmp_path / "survey.csv"
    survey.write_text("x,y,u,v\n" + "".join(f"{x:.2f},{y:.2f},{u:g},{v:g}\n" for (x, y), (u, v) in zip(floor, pixels)))
    result = CliRunner().invoke(main, ["projector", "fit", "--points", str(survey)])
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    assert lines[0].startswith("homography = [[0.327")
    assert lines[2].startswith("# fitted to 11 of 12 points: floor error 0.4")
    rows = [line.split() for line in lines[4:]]
    assert [int(r[1]) for r in rows] == list(range(2, 14))
    assert rows[7][-3:] == ["outlier,", "left", "out"] and float(rows[7][6]) == pytest.approx(19.1, abs=0.1)
    assert f"{survey} line 9: the floor point" in result.stderr and "recovered: fitted to the other 11" in result.stderr
    # Saved by a spreadsheet, its lines ending in CR LF: the same fit, the same residuals.
    saved = tmp_path / "saved.csv"
    saved.write_bytes(survey.read_bytes().replace(b"\n", b"\r\n"))
    again = CliRunner().invoke(main, ["projector", "fit", "--points", str(saved)])
    assert again.exit_code == 0, again.output
    assert again.stdout == result.stdout
    # Too few points, points on one line, a pixel off the image, a cell that is no number: one line each, exit 1.
    for text, message in (("x,y,u,v\n0,0,0,0\n1,0,1,0\n0,1,0,1\n", "at least 4 measured points, got 3"),
                          ("x,y,u,v\n" + "".join(f"{k},0,{k},0\n" for k in range(6)), "do not define a projection"),
                          ("x,y,u,v\n0,0,900,0\n", "line 2: pixel (900, 0) is outside the 800 x 600 image"),
                          ("x,y,u,v\n0,0,1,one\n", "line 2: v is 'one', not a number")):
        survey.write_text(text)
        refused = CliRunner().invoke(main, ["projector", "fit", "--points", str(survey)])
        assert refused.exit_code == 1 and message in refused.output, refused.output
        assert len(refused.output.strip().splitlines()) == 1
    both = CliRunner().invoke(main, ["projector", "fit", "--points", str(survey), "--corners", "0,0;1,0;1,1;0,1"])
    assert both.exit_code == 2


def test_calibration_pattern_dots_are_where_the_file_says(tmp_path):
    prefix = tmp_path / "calib"
    result = CliRunner().invoke(main, ["calib-pattern", "-o", str(prefix), "--dots", "2000", "--seed", "7"])
    assert result.exit_code == 0, result.output
    rows = np.loadtxt(tmp_path / "calib.csv", delimiter=",", skiprows=1)
    assert len(rows) == 2000
    image = np.round(imread(tmp_path / "calib.png")[:, :, :3] * 255).astype(int)
    assert image.shape == (600, 800, 3)
    floor, pixels, colours = rows[:, 1:3], rows[:, 3:5], rows[:, 5:8].astype(int)
    h = homography_for(load_profile("prototype").projector)
    assert np.abs(h.to_pixels(floor) - pixels).max() < 1e-3
    # Each dot's centre pixel shows its colour, unless a later dot painted over it.
    for i in range(len(rows)):
        u, v = np.floor(pixels[i]).astype(int)
        shown = image[v, u]
        if not np.array_equal(shown, colours[i]):
            later = np.flatnonzero(np.hypot(*(pixels[i + 1:] - pixels[i]).T) < 2 * 2.0 + 2) + i + 1
            assert any(np.array_equal(shown, colours[j]) for j in later), i
    again = tmp_path / "again"
    CliRunner().invoke(main, ["calib-pattern", "-o", str(again), "--dots", "2000", "--seed", "7"])
    assert (tmp_path / "again.png").read_bytes() == (tmp_path / "calib.png").read_bytes()
    assert (tmp_path / "again.csv").read_bytes() == (tmp_path / "calib.csv").read_bytes()


def test_calibration_pattern_is_seeded():
    h = homography_for(load_profile("prototype").projector)
    a = calibration_pattern(h, RESOLUTION, dots=100, seed=1)
    b = calibration_pattern(h, RESOLUTION, dots=100, seed=2)
    assert not np.allclose(a.pixels, b.pixels)
    assert ((a.pixels > 0) & (a.pixels < [800, 600])).all()


def _square_plan():
    from mslice.plan import compile_plan
    from mslice.slicing import Layer
    from mslice.slicing import plan_walls
    from shapely.geometry import MultiPolygon, box

    layer = Layer(index=0, z=0.4, height=0.4, outline=MultiPolygon([box(-50, -50, 50, 50)]))
    walls, _ = plan_walls([layer], bead_width=1.0, walls=1, seam="rear")
    profile = load_profile("prototype")
    return compile_plan(walls, 1.0, profile, homes=((-700.0, -450.0, math.pi),)), walls, profile


def test_pattern_track_follows_the_schedule_through_the_homography():
    from mslice.projector import base_pose_at, pattern_pose

    plan, _, profile = _square_plan()
    assert plan.report.ok, plan.report.violations[:3]
    robot = plan.robots[0]
    track = robot.track
    # One frame per 1/30 s from 0 to the end of the plan.
    assert len(track.t) == int(np.floor(plan.makespan * 30 + 1e-9)) + 1
    assert np.diff(track.t) == pytest.approx(np.full(len(track.t) - 1, 1 / 30))
    # At frames that fall on schedule samples the pose is exactly the sample's, 310 mm to the right of the base.
    traj = robot.trajectory
    on_sample = np.flatnonzero(np.isclose((track.t * 50) % 1, 0, atol=1e-9))[:200]
    rows = np.round(track.t[on_sample] * 50).astype(int)
    centre, _ = pattern_pose(traj.x[rows], traj.y[rows], traj.theta[rows], (0.0, -310.0))
    pixels = homography_for(profile.projector).to_pixels(centre)
    assert np.abs(pixels - np.column_stack([track.u[on_sample], track.v[on_sample]])).max() < 1e-6
    x, y, theta = base_pose_at(traj, track.t)
    assert np.hypot(track.x - (x + 310 * np.sin(theta)), track.y - (y - 310 * np.cos(theta))).max() < 1e-6


def test_the_checker_catches_bad_patterns():
    import dataclasses

    from mslice.check import check_plan

    plan, walls, profile = _square_plan()
    robot = plan.robots[0]
    track, traj = robot.track, robot.trajectory

    def failing(tracks, pattern=plan.pattern, trajectories=(traj,)):
        return [v for v in check_plan(list(trajectories), walls, plan.params, tracks, pattern).violations if v.invariant == 7]

    shifted = dataclasses.replace(track, u=track.u + 1.0)
    assert any("off the schedule's pose" in v.detail for v in failing([shifted]))
    # A pattern far out beside the robot leaves the image when the robot nears the floor's edge.
    from mslice.projector import pattern_track

    def moved(offset):
        pattern = dataclasses.replace(plan.pattern, offset=offset)
        return [pattern_track(traj, pattern.homography, offset, 30.0, plan.makespan)], pattern

    far = failing(*moved((0.0, 900.0)))
    assert any("leaves the projected image" in v.detail for v in far)
    assert not any("off the schedule's pose" in v.detail for v in far)
    # A pattern under the robot falls on its own body.
    assert any("falls on its own body" in v.detail for v in failing(*moved((-50.0, 0.0))))


def test_dots_are_drawn_anti_aliased_at_their_sub_pixel_centres():
    from mslice.projector.frames import dot_stamp, render

    radius = 1.97  # the prototype's 12 mm dots on its 2.44 m x 1.82 m floor at 800 x 600
    rng = np.random.default_rng(3)
    centres = rng.uniform(20.0, 80.0, (40, 2))
    stamp = dot_stamp(radius)
    for centre in centres:
        image = render([centre[None, None, :]], 0, [(255, 0, 0)], (100, 100), stamp, False, radius)
        weight = image[:, :, 0].astype(np.float64)
        rows, cols = np.mgrid[0:100, 0:100]
        found = np.array([(weight * (cols + 0.5)).sum(), (weight * (rows + 0.5)).sum()]) / weight.sum()
        # The intensity-weighted centroid is the track's position, not the pixel it falls in.
        assert np.hypot(*(found - centre)) < 0.05
        # The disc's area in whole-pixel units of light: pi r^2, and pi / 12 more for the ramp across its edge.
        assert weight.sum() / 255 == pytest.approx(math.pi * (radius**2 + 1 / 12), rel=0.03)
        assert image[:, :, 1:].max() == 0
    # Two positions a quarter pixel apart draw different frames: the pattern moves smoothly.
    a = render([np.array([[[50.3, 50.5]]])], 0, [(0, 255, 0)], (100, 100), stamp, False, radius)
    b = render([np.array([[[50.55, 50.5]]])], 0, [(0, 255, 0)], (100, 100), stamp, False, radius)
    assert (a != b).any()


@pytest.mark.parametrize("buffers", [1, 3])
def test_the_planes_the_video_encodes_are_the_drawn_frames_converted(buffers):
    """The encoder is fed YUV planes redrawn only where dots were or are, a block of frames at a time: frame for
    frame they are render()'s picture converted (BT.601 studio range, chroma the mean of each 2 x 2 block), with
    dots of one robot overlapping each other and another robot's, dots off the image's edge, the white first
    frame and the black frames after it; drawn in turn on several sets of planes, each frame's stay as they were
    drawn until its set comes round again."""
    from mslice.projector.frames import Canvas, dot_stamp, render, to_yuv

    rng = np.random.default_rng(11)
    width, height, frames, radius = 64, 48, 120, 2.3
    stamp = dot_stamp(radius)
    pixels = [np.cumsum(rng.normal(0.0, 0.7, (frames, 4, 2)), axis=0) + rng.uniform([-3, -3], [67, 51], (1, 4, 2))
              for _ in range(3)]
    pixels[1][:, 0] = pixels[0][:, 0] + 1.5
    colours = [(255, 0, 0), (0, 200, 60), (30, 60, 250)]
    canvas = Canvas((width, height), buffers)
    overlaps, sent = 0, []
    for block in (slice(0, 50), slice(50, 120)):
        part = [p[block] for p in pixels]
        for k, planes in enumerate(canvas.frames(part, colours, stamp, block.start == 0, radius)):
            rgb = render(part, k, colours, (width, height), stamp, block.start == 0 and k == 0, radius)
            luma = to_yuv(rgb.astype(np.float64))[..., 0]
            chroma = to_yuv(rgb.reshape(height // 2, 2, width // 2, 2, 3).astype(np.float64).mean(axis=(1, 3)))
            expected = np.concatenate([luma.ravel(), chroma[..., 1].ravel(), chroma[..., 2].ravel()])
            assert np.array_equal(planes, expected)
            sent.append((planes, expected))
            if len(sent) == buffers:
                first, drawn = sent.pop(0)
                assert np.array_equal(first, drawn)
            overlaps += int(((rgb[..., 0] > 0) & (rgb[..., 1] > 0)).sum())
    assert overlaps > 100


def test_segments_that_ffmpeg_cannot_join_leave_nothing_written_and_say_why(tmp_path, monkeypatch):
    """Where joining the segments fails, writing the video is refused in one line naming the file, and neither
    the video, its segments nor any other file of the same write is left behind."""
    import subprocess

    import mslice.io.render.video as video
    from mslice.errors import MsliceError
    from mslice.io import write_files
    from mslice.io.render.video import video_writer
    from mslice.projector import Track, pattern_params, robot_colours

    monkeypatch.setattr(video, "SEGMENT", 10)
    real = subprocess.run

    def broken_concat(command, *args, **kwargs):
        if "concat" in command:
            return subprocess.CompletedProcess(command, 1, "", "Impossible to open 'part.mp4'\n")
        return real(command, *args, **kwargs)

    monkeypatch.setattr(video.subprocess, "run", broken_concat)
    pattern = pattern_params(load_profile("prototype"))
    count = 25
    t = np.arange(count) / 30.0
    track = Track(np.arange(count), t, np.zeros(count), np.zeros(count), np.zeros(count),
                  np.full(count, 400.0), np.full(count, 300.0), np.zeros(count))
    writer = video_writer([track], pattern.layout, pattern.homography, robot_colours(1), pattern.resolution, 30.0,
                          pattern.dot_radius_px, jobs=2)
    with pytest.raises(MsliceError) as refused:
        write_files({tmp_path / "pattern.mp4": writer, tmp_path / "job.json": b"{}"})
    message = str(refused.value)
    assert "\n" not in message and "pattern.mp4" in message and "could not join the video's segments" in message
    assert os.listdir(tmp_path) == []


def _circling_tracks(pattern, count: int, rate: float = 30.0):
    """Two robots' tracks going round the part's floor, half a turn apart."""
    from mslice.projector import Track

    t = np.arange(count) / rate
    tracks = []
    for robot in (1, 2):
        angle = 0.05 * t + math.pi * (robot - 1)
        x, y = 500 * np.cos(angle), 350 * np.sin(angle)
        pixels = pattern.homography.to_pixels(np.column_stack([x, y]))
        tracks.append(Track(np.arange(count), t, x, y, angle + math.pi / 2, pixels[:, 0], pixels[:, 1], np.zeros(count)))
    return tracks


def _bright_centre(frame: np.ndarray, x0: int, y0: int, size: int) -> np.ndarray:
    """The brightness-weighted centre (px) of the ``size`` x ``size`` window of a decoded RGB frame at (x0, y0)."""
    window = frame[y0:y0 + size, x0:x0 + size].astype(np.float64).sum(axis=2)
    rows, cols = np.mgrid[y0:y0 + size, x0:x0 + size]
    return np.array([(window * (cols + 0.5)).sum(), (window * (rows + 0.5)).sum()]) / window.sum()


def test_a_long_video_encodes_in_segments_joined_as_one_the_same_on_any_workers(tmp_path, monkeypatch):
    """Segments encode apart and join without re-encoding: every frame there once, in order, where the dots are,
    and the file the same byte for byte on one worker or two."""
    import imageio_ffmpeg

    import mslice.io.render.video as video
    from mslice.io.render.video import write_video
    from mslice.projector import pattern_params, robot_colours

    monkeypatch.setattr(video, "SEGMENT", 25)
    pattern = pattern_params(load_profile("prototype"))
    rate, count = 30.0, 70
    tracks = _circling_tracks(pattern, count, rate)
    files = {}
    for jobs in (1, 2):
        files[jobs] = tmp_path / f"{jobs}.mp4"
        assert write_video(str(files[jobs]), tracks, pattern.layout, pattern.homography, robot_colours(2),
                           pattern.resolution, rate, pattern.dot_radius_px, jobs=jobs) == count
    assert files[1].read_bytes() == files[2].read_bytes()
    reader = imageio_ffmpeg.read_frames(str(files[1]))
    meta = reader.__next__()
    assert meta["fps"] == pytest.approx(rate) and meta["duration"] == pytest.approx(count / rate, abs=0.05)
    decoded = [np.frombuffer(f, dtype=np.uint8).reshape(600, 800, 3) for f in reader]
    assert len(decoded) == count
    assert decoded[0].mean() > 200 and decoded[25].mean() < 10
    # Frames after a join show the dots where the track puts them (one frame's motion is under a pixel here).
    for k in (24, 25, 26, 50):
        u, v = tracks[0].u[k], tracks[0].v[k]
        assert decoded[k][int(v) - 2:int(v) + 3, int(u) - 2:int(u) + 3].max() > 100
    # Encoded, each dot's brightness-weighted centre is still where it is drawn: within 0.15 px of its track.
    from mslice.projector.frames import frame_pixels

    drawn = frame_pixels(tracks, pattern.layout, pattern.homography, 0, count)
    misses = []
    for k in range(1, count):
        for dots in drawn:
            for u, v in dots[k]:
                misses.append(np.hypot(*(_bright_centre(decoded[k], int(u) - 4, int(v) - 4, 9) - (u, v))))
    assert len(misses) == 2 * 5 * (count - 1) and max(misses) < 0.15


def test_frames_handed_to_the_pipe_encode_the_same_file_as_frames_copied_into_it(tmp_path, monkeypatch):
    """On Linux the frames' pages go to ffmpeg's pipe uncopied (vmsplice) from a ring of planes; the video is the
    same byte for byte as with every frame copied into the pipe from one set of planes."""
    import sys

    import mslice.io.render.video as video
    import mslice.projector.frames as frames
    from mslice.io.render.video import write_video
    from mslice.projector import pattern_params, robot_colours

    pattern = pattern_params(load_profile("prototype"))
    tracks = _circling_tracks(pattern, 60)
    args = (tracks, pattern.layout, pattern.homography, robot_colours(2), pattern.resolution, 30.0,
            pattern.dot_radius_px)
    with video._Encoder(str(tmp_path / "probe.mp4"), pattern.resolution, 30.0, True) as probe:
        held = probe.held
        probe.send(frames._black_planes(pattern.resolution[0] * pattern.resolution[1]))
    if sys.platform.startswith("linux"):
        assert held >= 2
    write_video(str(tmp_path / "spliced.mp4"), *args, block=25)
    monkeypatch.setattr(video, "_splicer", lambda pipe, frame_bytes: None)
    write_video(str(tmp_path / "copied.mp4"), *args, block=25)
    assert (tmp_path / "spliced.mp4").read_bytes() == (tmp_path / "copied.mp4").read_bytes()


def test_a_video_ffmpeg_cannot_write_is_refused_with_what_ffmpeg_said(tmp_path):
    """ffmpeg failing (here: no folder to write into) is an OSError naming what ffmpeg said, not a broken pipe."""
    from mslice.io.render.video import write_video
    from mslice.projector import pattern_params, robot_colours

    pattern = pattern_params(load_profile("prototype"))
    with pytest.raises(OSError) as refused:
        write_video(str(tmp_path / "missing" / "v.mp4"), _circling_tracks(pattern, 90), pattern.layout,
                    pattern.homography, robot_colours(2), pattern.resolution, 30.0, pattern.dot_radius_px)
    assert "ffmpeg could not encode the video" in str(refused.value)
    assert "No such file or directory" in str(refused.value)


def test_an_image_of_odd_size_is_padded_with_black_its_dots_where_they_are_drawn(tmp_path):
    """H.264 in YUV 4:2:0 needs even sides: an odd-sized image gets a black column and row, and the pixels keep
    their places (no rescaling)."""
    import imageio_ffmpeg

    from mslice.io.render.video import write_video
    from mslice.projector import Track, robot_colours
    from mslice.projector.homography import Homography

    count, resolution = 10, (161, 121)
    t = np.arange(count) / 30.0
    u, v = np.full(count, 80.3), np.full(count, 60.6)
    track = Track(np.arange(count), t, u, v, np.zeros(count), u, v, np.zeros(count))
    write_video(str(tmp_path / "odd.mp4"), [track], np.zeros((1, 2)), Homography(np.eye(3)), robot_colours(1),
                resolution, 30.0, 3.0)
    reader = imageio_ffmpeg.read_frames(str(tmp_path / "odd.mp4"))
    assert reader.__next__()["size"] == (162, 122)
    frame = np.frombuffer(list(reader)[5], dtype=np.uint8).reshape(122, 162, 3)
    assert np.hypot(*(_bright_centre(frame, 70, 50, 21) - (80.3, 60.6))) < 0.15
    assert frame[:, 161].sum(axis=1).max() < 60 and frame[121].sum(axis=1).max() < 60
