"""``mslice lbvs``: calibrating a robot's camera by learning its interaction matrix (docs/lbvs.md).

    $ mslice lbvs plan -o calibration.run
    $ mslice lbvs synth calibration.run
    $ mslice lbvs train calibration.run/recording.npz -o robot.lbvs.npz
    $ mslice lbvs show robot.lbvs.npz --at 320,240
"""

from __future__ import annotations

import math
from pathlib import Path

import click

from ..constants import SAME_TIME
from ..errors import MsliceError
from . import Progress, _numbers, _parse_set, reports_errors


@click.group("lbvs")
def lbvs_group():
    """Calibrate a robot's camera: the calibration run, recordings of the dots, learning L_e, its picture."""


@lbvs_group.command("plan")
@click.option("-p", "--profile", "profile_name", default="prototype", show_default=True, help="Profile of the robot, "
              "its camera and the projector.")
@click.option("-o", "--output", type=click.Path(path_type=Path), default=Path("calibration.run"), show_default=True,
              help="Folder to write.")
@click.option("--style", type=click.Choice(["mixed", "paper"]), default="mixed", show_default=True,
              help="mixed: v and omega together at several speeds; paper: straight runs, then spins.")
@click.option("--duration", type=float, default=100.0, show_default=True, help="Length of the run (s).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the commands' order and of the dots.")
@click.option("--dots", type=int, default=10000, show_default=True, help="Dots of the calibration pattern.")
@click.option("--at", "at_text", default="0,0,0", show_default=True, metavar="X,Y[,DEG]",
              help="Where the run starts on the floor (mm) and the heading (degrees).")
@click.option("--set", "settings", multiple=True, metavar="SECTION.KEY=VALUE", help="Any profile key; repeatable.")
@click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
@reports_errors
def plan_command(profile_name, output, style, duration, seed, dots, at_text, settings, quiet):
    """Write a calibration run: the schedule the robot drives and the dot pattern the projector shows.

    \b
    $ mslice lbvs plan -o calibration.run --style mixed --duration 100
    """
    import shapely

    from ..camera.model import camera_for
    from ..check.checker import check_calibration_run
    from ..check.report import check_params
    from ..io.files import write_job_dir
    from ..io.jobdir import calibration_files
    from ..io.formats.recordings import run_files
    from ..io.formats.schedules import SCHEDULE_RESOLUTION, quantize
    from ..lbvs.run import calibration_run
    from ..motion.move import Pose
    from ..motion.timing import Limits
    from ..profile import load_profile
    from ..projector.calibration import calibration_pattern
    from ..projector.homography import tiles_for
    from ..robot.kinematics import kinematics_for

    progress = Progress(quiet)
    at = _numbers(at_text, (2, 3), "X,Y or X,Y,DEG")
    if len(at) == 3 and abs(at[2]) > 360:
        raise click.BadParameter(f"the heading is in degrees, from -360 to 360, got {at[2]:g}", param_hint="--at")
    if seed < 0:
        raise MsliceError(f"--seed must be a whole number from 0 up, got {seed}")
    profile = load_profile(profile_name, _parse_set(settings))
    kin = kinematics_for(profile.robot)
    homography = tiles_for(profile.projector)[0]
    width, height = profile.projector.resolution
    floor = shapely.Polygon(homography.to_floor([[0, 0], [width, 0], [width, height], [0, height]]))
    phi = 0.5 * math.pi if kin.phi_min <= 0.5 * math.pi <= kin.phi_max else 0.5 * (kin.phi_min + kin.phi_max)
    start = Pose(at[0], at[1], math.radians(at[2]) if len(at) == 3 else 0.0, phi, profile.print.z_hop)
    progress("planning the calibration run", 0, 1)
    run = calibration_run(Limits.from_profile(profile, kin), kin, camera_for(profile.camera), floor, start, style=style,
                          duration=duration, seed=seed, sample_rate=profile.robot.sample_rate)
    quantize(run.trajectory)
    report = check_calibration_run(run.trajectory, check_params(profile, profile.print.bead_width, SCHEDULE_RESOLUTION))
    if not report.ok:
        raise MsliceError(f"refusing to write a calibration run that fails the checker: {report.violations[0]}")
    pattern = calibration_pattern(homography, (width, height), dots=dots, seed=seed)
    radius = pattern.radius * homography.pixel_size((width, height))[1]
    write_job_dir(output, run_files(run, profile, seed, dots, radius, calibration_files(pattern, (width, height))))
    progress.message(f"wrote {output}: a {run.duration:.1f} s {style} run of {len(run.commands)} commands, "
                     f"checker clean on {report.samples} samples, and {dots} calibration dots")


@lbvs_group.command("synth")
@click.argument("rundir", type=click.Path(path_type=Path, file_okay=False))
@click.option("-o", "--output", type=click.Path(path_type=Path), help="Recording to write [default: "
              "RUNDIR/recording.npz].")
@click.option("--max-dots", type=int, default=300, show_default=True, help="Most dots tracked in a frame.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the noise, dropouts and dot choice.")
@click.option("--set", "settings", multiple=True, metavar="SECTION.KEY=VALUE",
              help="Override a key of the run's profile (e.g. camera.model=fisheye); repeatable.")
@click.option("--frames", "frames_dir", type=click.Path(path_type=Path, file_okay=False),
              help="Also write the camera's frames as PNG images and the velocity log there, for mslice lbvs track.")
@click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
@reports_errors
def synth_command(rundir, output, max_dots, seed, settings, frames_dir, quiet):
    """Record the calibration run in RUNDIR from the camera model: what the camera would track of the dots.

    \b
    $ mslice lbvs synth calibration.run --set camera.pixel_noise=0.5
    """
    from ..camera.model import camera_for
    from ..io.files import write_files
    from ..io.formats.recordings import read_run, recording_bytes
    from ..io.formats.job import profile_entry
    from ..lbvs.recording import EDGE_MARGIN, Imperfections, synthesize
    from ..profile import profile_from_dict
    from ..robot.kinematics import kinematics_for

    progress = Progress(quiet)
    if max_dots < 1 or seed < 0:
        raise MsliceError(f"--max-dots must be at least 1 and --seed from 0 up, got {max_dots} and {seed}")
    profile, run, dots, doc = read_run(rundir)
    profile = profile_from_dict(doc["profile"], str(rundir / "run.json"), _parse_set(settings))
    c = profile.camera
    camera = camera_for(c)
    kin = kinematics_for(profile.robot)
    progress("recording from the camera model", 0, 1)
    rec = synthesize(camera, run, dots, imperfect=Imperfections(c.frame_rate, c.latency, c.pixel_noise, c.dropout),
                     max_dots=max_dots, seed=seed, body=(kin.base_radius, profile.robot.body_height),
                     margin=EDGE_MARGIN, name=_camera_name(profile), truth={"profile": profile_entry(profile)})
    target = output or rundir / "recording.npz"
    files = {target: recording_bytes(rec)}
    if frames_dir is not None:
        frames = _frames(camera, run, dots, float(doc["dot_radius"]), profile, kin, progress)
        files.update({frames_dir / name: content for name, content in frames.items()})
    write_files(files)
    progress.message(f"wrote {target}: {rec.frames} frames, {len(rec.u) / rec.frames:.0f} dots a frame on average")


def _camera_name(profile) -> str:
    c = profile.camera
    return f"{profile.name}: {c.model} {c.resolution[0]}x{c.resolution[1]}"


def _frames(camera, run, dots, radius: float, profile, kin, progress) -> dict[str, bytes]:
    """The frames the camera would take during the run, and the robot's velocity log, by file name."""
    import io

    import numpy as np
    from PIL import Image

    from ..camera.render import render_frame
    from ..io.formats.recordings import velocity_log_csv
    from ..lbvs.run import poses_at

    exposed = np.arange(0.0, run.duration + SAME_TIME, 1.0 / profile.camera.frame_rate)
    poses = poses_at(run, exposed)
    files = {}
    for k, pose in enumerate(poses):
        progress("drawing the camera's frames", k + 1, len(poses))
        image = render_frame(camera, tuple(pose), dots, radius, (kin.base_radius, profile.robot.body_height))
        buffer = io.BytesIO()
        Image.fromarray(image, mode="L").save(buffer, format="PNG")
        files[f"frame_{k:05d}.png"] = buffer.getvalue()
    files["velocities.csv"] = velocity_log_csv(run.t, run.v, run.omega)
    return files


@lbvs_group.command("track")
@click.argument("video", type=click.Path(path_type=Path))
@click.option("--velocities", "log_path", type=click.Path(path_type=Path), required=True,
              help="The robot's velocity log: CSV t,v,omega (s, mm/s, rad/s) on the frames' clock.")
@click.option("-p", "--profile", "profile_name", default="prototype", show_default=True,
              help="Profile whose camera took the video (its frame rate, and the recording's name).")
@click.option("-o", "--output", type=click.Path(path_type=Path), help="Recording to write [default: VIDEO's name + "
              ".recording.npz].")
@click.option("--frame-rate", type=float, help="Frames per second [default: what the video states, else the "
              "profile's camera.frame_rate].")
@click.option("--start", type=float, default=0.0, show_default=True, help="Stamp (s) of the first frame on the log's "
              "clock.")
@click.option("--max-dots", type=int, default=300, show_default=True, help="Most dots tracked in a frame.")
@click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
@reports_errors
def track_command(video, log_path, profile_name, output, frame_rate, start, max_dots, quiet):
    """Track the calibration dots through VIDEO (a video file or a folder of PNG frames) with pyramidal KLT.

    \b
    $ mslice lbvs track camera.mp4 --velocities velocities.csv -o recording.npz
    """
    import numpy as np

    from ..io.files import write_file
    from ..io.formats.recordings import read_frames, read_velocity_log, recording_bytes, video_rate
    from ..lbvs.recording import tracked
    from ..lbvs.track import SMALLEST_BLOB, track_frames
    from ..profile import load_profile

    progress = Progress(quiet)
    if max_dots < 1:
        raise MsliceError(f"--max-dots must be at least 1, got {max_dots}")
    if frame_rate is not None and not (math.isfinite(frame_rate) and 0 < frame_rate <= 1000):
        raise MsliceError(f"--frame-rate must be more than 0 and at most 1000 Hz, got {frame_rate:g}")
    if not math.isfinite(start):
        raise MsliceError(f"--start must be a finite time, got {start}")
    profile = load_profile(profile_name)
    log = read_velocity_log(log_path)
    rate = frame_rate or video_rate(video) or profile.camera.frame_rate
    first = {}

    def frames():
        for k, image in enumerate(read_frames(video)):
            first.setdefault("shape", image.shape)
            yield image

    frame, dot, u, count = track_frames(frames(), max_dots, progress)
    if count < 2:
        raise MsliceError(f"{video}: holds {count} frame(s); tracking needs at least two")
    height, width = first["shape"][:2]
    stamps = start + np.arange(count) / rate
    if stamps[0] < log[0][0] or stamps[-1] > log[0][-1]:
        raise MsliceError(f"{log_path}: the log runs from {log[0][0]:g} to {log[0][-1]:g} s, but the frames from "
                          f"{stamps[0]:g} to {stamps[-1]:g} s (see --start and --frame-rate)")
    if not len(u):
        raise MsliceError(f"{video}: no dot was found in any of its {count} frames (a blob of at least "
                          f"{SMALLEST_BLOB} px above the frame's threshold, clear of the image's edge)")
    rec = tracked(frame, dot, u, stamps, log, (width, height), _camera_name(profile))
    target = output or video.with_name(video.name + ".recording.npz")
    write_file(target, recording_bytes(rec))
    progress.message(f"wrote {target}: {count} frames, {len(u) / count:.0f} dots a frame on average")


@lbvs_group.command("train")
@click.argument("recording", type=click.Path(path_type=Path, dir_okay=False))
@click.option("-o", "--output", type=click.Path(path_type=Path), help="Model to write [default: RECORDING's name "
              "with .lbvs.npz].")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the split, the weights and the batches.")
@click.option("--epochs", type=int, default=10, show_default=True, help="Most epochs of the MLP.")
@click.option("--fit", type=click.Choice(["auto", "mlp", "planar", "camera"]), default="auto", show_default=True,
              help="The model's default fit; auto: the one with the least held-out flow error.")
@click.option("--delay", type=float, help="Latency (s) from exposure to stamp [default: found from the recording].")
@click.option("-p", "--profile", "profile_name", default="prototype", show_default=True,
              help="The robot's profile: its [camera] is where the lens fit starts (the lens family, its figures).")
@click.option("--set", "settings", multiple=True, metavar="SECTION.KEY=VALUE", help="Override a key of that profile "
              "(e.g. camera.model=fisheye); repeatable.")
@click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
@reports_errors
def train_command(recording, output, seed, epochs, fit, delay, profile_name, settings, quiet):
    """Learn the interaction matrix L_e(u) from RECORDING: the paper's MLP, the structured planar fit and the lens
    fit (the camera's intrinsics, distortion and mount found from the flow), all reported.

    \b
    $ mslice lbvs train calibration.run/recording.npz -o robot.lbvs.npz
    $ mslice lbvs train fisheye.npz --set camera.model=fisheye --set camera.fov=[2.79,2.09]
    """
    import dataclasses

    from ..camera.model import camera_for
    from ..io.files import write_file
    from ..io.formats.recordings import model_bytes, read_recording, truth_profile
    from ..lbvs.learn import TrainSettings, column_errors, train, truth_errors
    from ..lbvs.lens import profile_figures
    from ..profile import load_profile

    progress = Progress(quiet)
    if seed < 0 or not 1 <= epochs <= 10000:
        raise MsliceError(f"--seed must be from 0 up and --epochs from 1 to 10000, got {seed} and {epochs}")
    if delay is not None and not (math.isfinite(delay) and abs(delay) <= 10):
        raise MsliceError(f"--delay must be a time from -10 to 10 s, got {delay}")
    nominal = load_profile(profile_name, _parse_set(settings))
    rec = read_recording(recording)
    progress("finding the latency" if delay is None else "training", 0, 1)
    model = train(rec, TrainSettings(seed=seed, epochs=epochs, delay=delay), nominal.camera, progress)
    truth = truth_profile(model.truth, str(recording))
    if truth is not None:
        camera = camera_for(truth.camera)
        for name in FIT_NAMES:
            model.metrics[name]["truth"] = truth_errors(model, camera, name)
            model.metrics[name]["truth"]["columns"] = column_errors(model, camera, name,
                                                                    truth.robot.base_radius + NEAR_FLOOR)
        model.metrics["camera"]["truth_settings"] = profile_figures(truth.camera)
        model.metrics["noise_floor"] = 2.0 * truth.camera.pixel_noise
    if fit != "auto":
        model = dataclasses.replace(model, default=fit)
    target = output or recording.with_name(recording.name.removesuffix(".npz") + ".lbvs.npz")
    write_file(target, model_bytes(model))
    for line in _metrics_table(model):
        click.echo(line)
    progress.message(f"wrote {target}: default fit {model.default}")


FIT_NAMES = ("mlp", "planar", "camera")
"""The fits a model holds, in the order they are reported."""

NEAR_FLOOR = 1200.0
"""mm. How far past the robot's body the floor is counted in each column's error against a synthetic recording's
camera."""


def _metrics_table(model) -> list[str]:
    m = model.metrics
    lines = [f"{'fit':8} {'held-out flow':>14} {'train flow':>11} {'L_e error median':>17} {'p90':>7}"]
    for name in FIT_NAMES:
        truth = m[name].get("truth")
        error = (f"{100 * truth['median']:16.2f}% {100 * truth['p90']:6.2f}%" if truth else f"{'-':>17} {'-':>7}")
        mark = " (default)" if name == model.default else ""
        lines.append(f"{name:8} {m[name]['held_out_rms']:11.4f} px {m[name]['train_rms']:8.4f} px {error}{mark}")
    floor = f", noise floor {m['noise_floor']:.4f} px" if "noise_floor" in m else ""
    lines.append(f"latency {m['delay']:.4f} s, {m['samples']} training and {m['held_out_samples']} held-out flow "
                 f"samples, {m['epochs']} epochs (best {m['best_epoch']}){floor}")
    lens = m["camera"]
    lines.append(f"lens fit ({lens['model']}), found against the profile's"
                 + (" and the recording's truth:" if "truth_settings" in lens else ":"))
    for key, found in lens["found"].items():
        if not found:
            continue
        given = lens["profile"][key]
        truth = lens.get("truth_settings", {}).get(key)
        said = f"  {key:13} {_figures(found)}  profile {_figures(given)}"
        lines.append(said + (f"  truth {_figures(truth)}" if truth else ""))
    return lines


def _figures(values) -> str:
    return "[" + ", ".join(f"{v:.4g}" for v in values) + "]"


@lbvs_group.command("show")
@click.argument("model_path", metavar="MODEL", type=click.Path(path_type=Path, dir_okay=False))
@click.option("-o", "--output", type=click.Path(path_type=Path), help="Picture to write [default: MODEL's name with "
              ".png; none with --at].")
@click.option("--at", "at_text", metavar="U,V", help="Print L_e at this pixel.")
@click.option("--fit", type=click.Choice(["default", "mlp", "planar", "camera"]), default="default",
              show_default=True, help="Which fit to show.")
@click.option("-p", "--profile", "profile_name", help="Compare with this profile's camera [default: the camera the "
              "recording was made from, where it was synthetic].")
@reports_errors
def show_command(model_path, output, at_text, fit, profile_name):
    """Show a learned interaction matrix: its two columns as arrows over the image, and the error against the
    camera model where one is known.

    \b
    $ mslice lbvs show robot.lbvs.npz
    $ mslice lbvs show robot.lbvs.npz --at 320,240
    """
    import numpy as np

    from ..camera.model import camera_for
    from ..io.files import write_file
    from ..io.formats.recordings import read_model, truth_profile
    from ..io.render.field import field_picture
    from ..profile import load_profile

    model = read_model(model_path)
    chosen = None if fit == "default" else fit
    truth = load_profile(profile_name) if profile_name else truth_profile(model.truth, str(model_path))
    camera = camera_for(truth.camera) if truth is not None else None
    if camera is not None and tuple(camera.resolution) != tuple(model.resolution):
        raise MsliceError(f"{model_path}: the model is of a {model.resolution[0]}x{model.resolution[1]} image, the "
                          f"camera compared with takes {camera.resolution[0]}x{camera.resolution[1]}")
    if at_text is not None:
        u, v = _numbers(at_text, (2,), "U,V")
        width, height = model.resolution
        if not (0 <= u <= width and 0 <= v <= height):
            raise click.BadParameter(f"pixel ({u:g}, {v:g}) is outside the {width} x {height} image", param_hint="--at")
        pixel = np.array([[u, v]])
        rows = [("learned (" + (chosen or model.default) + ")", model.matrices(pixel, chosen)[0])]
        if camera is not None:
            rows.append(("camera model", camera.interaction(pixel)[0]))
        click.echo(f"L_e at ({u:g}, {v:g}) px: columns v (px per mm) and omega (px per rad)")
        for name, matrix in rows:
            click.echo(f"  {name:22} [[{matrix[0, 0]: .6f}, {matrix[0, 1]: .4f}], [{matrix[1, 0]: .6f}, {matrix[1, 1]: .4f}]]")
        if output is None:
            return
    target = output or model_path.with_name(model_path.name.removesuffix(".npz") + ".png")
    write_file(target, field_picture(model, chosen, camera))
    click.echo(f"mslice: wrote {target}", err=True)
