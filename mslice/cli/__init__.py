"""The ``mslice`` command line: wires the stages together and writes files.

    $ mslice slice examples/sword.stl
    $ mslice slice part.3mf -p fine --walls 3 --seam rear -o out/part.job
    $ mslice profiles show prototype
"""

from __future__ import annotations

import functools
import math
import os
import signal
import sys
import time
import threading
import tomllib
import warnings
from pathlib import Path

# mslice spreads its work over processes itself (--jobs); BLAS threads in each of them would only contend for the
# same cores (the checker on two workers ran 1.7 times slower with them). Set before numpy is first imported.
for _threads in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_threads, "1")

import click

from .. import __version__
from ..errors import MsliceError


class Progress:
    """Stage progress on stderr: one line per stage, updated in place on a terminal."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.stage = None
        self.tty = sys.stderr.isatty()
        self.last = 0.0

    def __call__(self, stage: str, done: int, total: int) -> None:
        if self.quiet:
            return
        now = time.monotonic()
        if stage != self.stage:
            if self.stage is not None and self.tty:
                click.echo("", err=True)
            self.stage = stage
            self.last = 0.0
            if not self.tty:
                click.echo(f"mslice: {stage}" + (f" ({total})" if total > 1 else ""), err=True)
        if self.tty and (now - self.last > 0.1 or done == total):
            self.last = now
            counter = f" {done}/{total}" if total > 1 else ""
            click.echo(f"\rmslice: {stage}{counter}", err=True, nl=False)

    def message(self, text: str) -> None:
        if self.quiet:
            return
        if self.stage is not None and self.tty:
            click.echo("", err=True)
        self.stage = None
        click.echo(f"mslice: {text}", err=True)


EXIT_BAD_INPUT = 1
"""Exit status for bad input or an impossible request: one line on stderr, nothing written."""

EXIT_INTERNAL = 70
"""Exit status for a bug in mslice (EX_SOFTWARE): one line on stderr, nothing written; MSLICE_DEBUG=1 shows the
traceback. Usage errors keep click's status 2; a command stopped by SIGINT or SIGTERM exits 128 + the signal."""


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived: unwind (files being written are removed) and exit 128 + the signal's number."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _interrupt(signum, frame):
    raise Interrupted(signum)


def reports_errors(command):
    """Run a command the way a script can rely on: :class:`MsliceError` is one line on stderr and exit status 1, a
    bug one line and EXIT_INTERNAL, SIGINT and SIGTERM unwind cleanly."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        main_thread = threading.current_thread() is threading.main_thread()
        handlers = {s: signal.signal(s, _interrupt) for s in (signal.SIGINT, signal.SIGTERM)} if main_thread else {}
        try:
            return command(*args, **kwargs)
        except MsliceError as exc:
            click.echo(f"mslice: error: {exc}", err=True)
            sys.exit(EXIT_BAD_INPUT)
        except (Interrupted, KeyboardInterrupt) as exc:
            signum = exc.signum if isinstance(exc, Interrupted) else signal.SIGINT
            click.echo(f"\nmslice: stopped by {signal.Signals(signum).name}: nothing was written", err=True)
            sys.exit(128 + signum)
        except (click.exceptions.Exit, click.ClickException):
            raise
        except BrokenPipeError:  # what reads the output stopped reading (`| head`): stop quietly, as pipelines expect
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            sys.exit(128 + signal.SIGPIPE)
        except Exception as exc:  # a bug, not bad input: say so in one line, keep the traceback on request
            if os.environ.get("MSLICE_DEBUG"):
                raise
            click.echo(f"mslice: internal error: {type(exc).__name__}: {exc} (a bug in mslice; set MSLICE_DEBUG=1 "
                       "for the traceback and please report it)", err=True)
            sys.exit(EXIT_INTERNAL)
        finally:
            for signum, handler in handlers.items():
                signal.signal(signum, handler)

    return wrapper


def _numbers(text: str, count: tuple[int, ...], what: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise click.BadParameter(f"expected {what}, got '{text}'") from None
    if len(values) not in count or not all(math.isfinite(v) for v in values):
        raise click.BadParameter(f"expected {what}, got '{text}'")
    return values


def _parse_set(values: tuple[str, ...]) -> dict:
    overrides = {}
    for item in values:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise click.BadParameter(f"expected section.key=value, got '{item}'", param_hint="--set")
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        overrides[key.strip()] = value
    return overrides


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="mslice")
def main():
    """Slice models and compile them for projector-guided mobile 3D printing robots."""


@main.command("slice")
@click.argument("model", type=click.Path(path_type=Path, dir_okay=True))
@click.option("-p", "--profile", "profile_name", default="prototype", show_default=True, help="Bundled profile name or path to a .toml file.")
@click.option("-o", "--output", type=click.Path(path_type=Path), help="Job directory to write [default: MODEL's name + .job, next to it].")
@click.option("--layer-height", type=float, help="print.layer_height (mm).")
@click.option("--first-layer-height", type=float, help="print.first_layer_height (mm).")
@click.option("--walls", type=int, help="print.walls: wall loops per island.")
@click.option("--bead-width", type=float, help="print.bead_width (mm).")
@click.option("--seam", type=click.Choice(["aligned", "nearest", "rear", "random"]), help="print.seam.")
@click.option("--seam-seed", type=int, help="print.seam_seed, for --seam random.")
@click.option("--print-speed", type=float, help="print.print_speed (mm/s).")
@click.option("--set", "settings", multiple=True, metavar="SECTION.KEY=VALUE", help="Any profile key; repeatable.")
@click.option("--at", "at_text", default="0,0", show_default=True, metavar="X,Y", help="Floor position (mm) of the part's centre.")
@click.option("--scale", type=float, default=1.0, show_default=True, help="Scale factor applied to the model.")
@click.option("--rotate", "rotate_text", default="0", show_default=True, metavar="Z|X,Y,Z", help="Rotation in degrees: about z, or about x, y, z in turn.")
@click.option("--preview-layer", type=int, help="Layer drawn in preview_layer.png [default: the middle one].")
@click.option("--no-previews", is_flag=True, help="Skip the preview pictures.")
@click.option("-j", "--jobs", type=click.IntRange(min=1), help="Worker processes [default: every core].")
@click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
@reports_errors
def slice_command(model, profile_name, output, layer_height, first_layer_height, walls, bead_width, seam, seam_seed, print_speed,
                  settings, at_text, scale, rotate_text, preview_layer, no_previews, jobs, quiet):
    """Slice MODEL (STL, OBJ, PLY or 3MF) into wall loops and write a job directory.

    \b
    $ mslice slice examples/sword.stl
    $ mslice slice part.stl --walls 3 --seam rear --at 200,0 -o part.job
    """
    from ..io.files import write_job_dir
    from ..io.jobdir import job_files, previous_files
    from ..io.formats.mesh import read_mesh
    from ..pool import cores
    from ..profile import load_profile
    from ..slicing.job import slice_model

    at = _numbers(at_text, (2,), "X,Y in mm")
    angles = _numbers(rotate_text, (1, 3), "Z or X,Y,Z in degrees")
    rotation = tuple(math.radians(a) for a in ((0.0, 0.0) + angles if len(angles) == 1 else angles))
    overrides = _parse_set(settings)
    named = {
        "print.layer_height": layer_height,
        "print.first_layer_height": first_layer_height,
        "print.walls": walls,
        "print.bead_width": bead_width,
        "print.seam": seam,
        "print.seam_seed": seam_seed,
        "print.print_speed": print_speed,
    }
    overrides.update({k: v for k, v in named.items() if v is not None})
    progress = Progress(quiet)
    profile = load_profile(profile_name, overrides)
    output = output or model.with_name(model.stem + ".job")

    progress("reading", 0, 1)
    try:
        mesh = read_mesh(model)
    except MsliceError as exc:
        raise MsliceError(f"{model}: {exc}") from None
    try:
        job = slice_model(mesh, profile, source_name=model.name, scale=scale, rotation=rotation, at=at, progress=progress,
                          jobs=jobs or cores())
    except MsliceError as exc:
        raise MsliceError(f"{model}: {exc}") from None
    for repair in job.repairs:
        progress.message(f"repaired: {repair}")
    files = job_files(job, previews=not no_previews, preview_layer=preview_layer, progress=progress, jobs=jobs or cores())
    write_job_dir(output, files, replaced=previous_files(output))
    for warning in job.warnings[:10]:
        progress.message(f"warning: {warning}")
    if len(job.warnings) > 10:
        progress.message(f"warning: {len(job.warnings) - 10} more warnings in job.json")
    length = sum(lw.length for lw in job.walls)
    progress.message(f"wrote {output}: {len(job.walls)} layers, {length / 1000:.2f} m of wall, {len(job.warnings)} warnings")


def _parse_homes(text: str | None):
    if text is None:
        return None
    homes = []
    for part in text.split(";"):
        values = _numbers(part.strip(), (2, 3), "X,Y[,THETA] poses separated by ';' (mm, mm, degrees)")
        if len(values) == 3 and abs(values[2]) > 360.0:
            raise click.BadParameter(f"a heading of {values[2]:g} deg: give one from -360 to 360 deg", param_hint="--homes")
        homes.append((values[0], values[1], math.radians(values[2]) if len(values) == 3 else 0.0))
    return homes


@main.command("split")
@click.argument("jobdir", type=click.Path(path_type=Path, file_okay=False))
@click.option("-n", "--robots", type=int, default=1, show_default=True, help="Number of robots sharing the print.")
@click.option("--homes", metavar="X,Y[,DEG];...", help="Start and park poses, overriding [fleet] homes.")
@click.option("--set", "settings", multiple=True, metavar="SECTION.KEY=VALUE", help="Override a robot, fleet, projector or camera key.")
@click.option("--preview-layer", type=int, help="Layer drawn in the robot previews [default: the middle one].")
@click.option("--no-previews", is_flag=True, help="Skip the preview pictures.")
@click.option("--video", is_flag=True, help="Also render the projector video and contact sheet (as mslice pattern does).")
@click.option("-j", "--jobs", type=click.IntRange(min=1), help="Worker processes [default: every core].")
@click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
@reports_errors
def split_command(jobdir, robots, homes, settings, preview_layer, no_previews, video, jobs, quiet):
    """Compile the sliced walls of JOBDIR into robot motion: schedules, G-code, checked.

    \b
    $ mslice split examples/sword.job
    $ mslice split examples/cuboid.job --robots 2
    """
    from ..io.files import write_job_dir
    from ..io.jobdir import plan_job_files
    from ..io.readback import read_job
    from ..io.formats.schedules import SCHEDULE_RESOLUTION, quantize
    from ..plan.compile import compile_plan
    from ..pool import cores
    from ..profile import profile_from_dict
    from ..slicing.job import WALL_SHAPING

    progress = Progress(quiet)
    overrides = _parse_set(settings)
    for key in overrides:
        if key in WALL_SHAPING:
            raise MsliceError(f"command line: {key} shaped the walls; slice again to change it")
    job, walls, bead, slice_files = read_job(jobdir)
    profile = profile_from_dict(job["profile"], f"{jobdir / 'job.json'}", overrides)
    known = job.get("plan", {}).get("single_robot")
    plan = compile_plan(walls, bead, profile, robots=robots, homes=_parse_homes(homes), quantize=quantize,
                        resolution=SCHEDULE_RESOLUTION, progress=progress, jobs=jobs or cores(),
                        known_single=(known["key"], known["time"]) if known else None)
    for note in ((plan.chosen_homes,) if plan.chosen_homes else ()) + plan.notes:
        progress.message(f"warning: {note}")
    if plan.notes and plan.report.ok:
        moved = plan.pattern.offset != tuple(profile.projector.pattern_offset)
        placed = f"the pattern drawn at ({plan.pattern.offset[0]:g}, {plan.pattern.offset[1]:g}) mm from the base, " \
            if moved else ""
        progress.message(f"recovered: {placed}scheduled {plan.scheduled_as}")
    if not plan.report.ok:
        count = sum(plan.report.counts.values())
        tally = (f"the check stopped at the first failures, {count} failing samples by then"
                 if plan.report.partial else f"{count} failing samples in all")
        raise MsliceError(f"{jobdir}: refusing to write a plan that fails the checker: {plan.report.violations[0]} "
                          f"({tally})")
    progress("writing files", 0, 1)
    files = plan_job_files(job, walls, plan, profile, slice_files, previews=not no_previews, preview_layer=preview_layer,
                           jobs=jobs or cores())
    write_job_dir(jobdir, files, replaced=job["files"])
    bound = f"{plan.makespan / plan.lower_bound:.2f}x its lower bound {plan.lower_bound / 3600:.2f} h"
    fleet = f" ({bound})"
    if len(plan.robots) > 1 and plan.single_robot_time is None:
        fleet = f" (one robot alone cannot print it: {plan.single_robot_refused}; {bound}, {len(plan.waits)} waits)"
    elif len(plan.robots) > 1:
        fleet = (f" ({plan.single_robot_time / plan.makespan:.2f}x one robot's {plan.single_robot_time / 3600:.2f} h, "
                 f"{bound}, {len(plan.waits)} waits)")
    progress.message(f"wrote {jobdir}: {len(plan.robots)} robot(s), makespan {plan.makespan / 3600:.2f} h{fleet}, "
                     f"checker clean on {plan.report.samples} samples")
    if video:
        _make_patterns(jobdir, video=True, progress=progress, jobs=jobs or cores())


@main.command("pattern")
@click.argument("jobdir", type=click.Path(path_type=Path, file_okay=False))
@click.option("--no-video", is_flag=True, help="Write the pattern tracks and contact sheet only.")
@click.option("-j", "--jobs", type=click.IntRange(min=1), help="Worker processes [default: every core].")
@click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
@reports_errors
def pattern_command(jobdir, no_video, jobs, quiet):
    """Make the projector's pattern tracks, video and contact sheet for the plan in JOBDIR.

    Recomputes every robot's pattern track from its schedule, checks them
    (invariant 7), and writes robotN.pattern.csv, pattern.mp4 (all robots at
    the projector's resolution and frame rate, frame 0 lit white as the start
    marker) and pattern_contact.png.

    \b
    $ mslice pattern examples/sword.job
    """
    from ..pool import cores

    _make_patterns(jobdir, video=not no_video, progress=Progress(quiet), jobs=jobs or cores())


def _make_patterns(jobdir: Path, *, video: bool, progress: Progress, jobs: int) -> None:
    """Recompute, check and write the pattern tracks, the video and the contact sheet of the plan in ``jobdir``."""
    from ..io.files import write_job_dir
    from ..io.jobdir import pattern_job_files
    from ..io.readback import read_plan
    from ..plan.patterns import plan_patterns
    from ..robot.identity import RobotId

    progress("reading schedules", 0, 1)
    stored = read_plan(jobdir, tracks=False, jobs=jobs)
    progress("checking the patterns", 0, 1)
    robots = [RobotId.numbered(entry["robot"]) for entry in stored.job["robots"]]
    patterns = plan_patterns(stored.trajectories, robots, stored.walls, stored.profile, stored.params(), jobs,
                             stored.pattern.stretches)
    if not patterns.report.ok:
        raise MsliceError(f"{jobdir}: refusing to write patterns for a plan that fails the checker: "
                          f"{patterns.report.violations[0]}")
    write_job_dir(jobdir, pattern_job_files(stored.job, patterns, video=video, progress=progress, jobs=jobs))
    progress.message(f"wrote patterns for {len(patterns.tracks)} robot(s) to {jobdir}: {patterns.frames} frames at "
                     f"{patterns.frame_rate:g} Hz")


@main.command("calib-pattern")
@click.option("-p", "--profile", "profile_name", default="prototype", show_default=True, help="Profile with the projector.")
@click.option("-o", "--output", type=click.Path(path_type=Path), default=Path("calibration"), show_default=True,
              help="Path prefix: writes PREFIX.png and PREFIX.csv.")
@click.option("--dots", type=int, default=10000, show_default=True, help="Number of dots.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the dots' places and colours.")
@click.option("--radius", type=float, default=2.0, show_default=True, help="Dot radius in projector pixels.")
@reports_errors
def calib_pattern(profile_name, output, dots, seed, radius):
    """Write a calibration pattern: random coloured dots over the projected floor, and where each one is.

    \b
    $ mslice calib-pattern -o calibration --dots 10000 --seed 0
    """
    from ..io.files import write_files
    from ..io.jobdir import calibration_files
    from ..profile import load_profile
    from ..projector.calibration import calibration_pattern
    from ..projector.homography import tiles_for

    profile = load_profile(profile_name)
    resolution = profile.projector.resolution
    pattern = calibration_pattern(tiles_for(profile.projector)[0], resolution, dots=dots, seed=seed, radius=radius)
    table, image = calibration_files(pattern, resolution)
    write_files({output.with_name(output.name + ".csv"): table, output.with_name(output.name + ".png"): image})
    click.echo(f"mslice: wrote {output}.png and {output}.csv: {dots} dots", err=True)


@main.group("profiles", invoke_without_command=True)
@click.pass_context
def profiles_group(ctx):
    """List the bundled profiles; `show NAME` prints one resolved, `keys` documents every key."""
    if ctx.invoked_subcommand is None:
        from ..profile import bundled_profiles

        for name, description in bundled_profiles().items():
            click.echo(f"{name:16} {description}")


@profiles_group.command("show")
@click.argument("name")
@click.option("--set", "settings", multiple=True, metavar="SECTION.KEY=VALUE", help="Override a key before showing.")
@reports_errors
def profiles_show(name, settings):
    """Print profile NAME (bundled name or .toml path) with every key resolved, with units."""
    from ..profile import key_specs, load_profile

    profile = load_profile(name, _parse_set(settings))
    click.echo(f"# {profile.name}: {profile.description}")
    values = profile.as_dict()
    section = None
    for spec in key_specs():
        if spec.section != section:
            section = spec.section
            click.echo(f"\n[{section}]")
        value = values[spec.section][spec.name]
        unit = f"  # {spec.unit}" if spec.unit else ""
        click.echo(f"{spec.name} = {_toml_value(value)}{unit}")


@profiles_group.command("keys")
def profiles_keys():
    """Print every profile key with unit, default, range and meaning, as a Markdown table."""
    from ..profile import key_specs

    section = None
    for spec in key_specs():
        if spec.section != section:
            section = spec.section
            click.echo(f"\n## [{section}]\n\n| key | unit | default | range | meaning |\n|---|---|---|---|---|")
        click.echo(f"| `{spec.name}` | {spec.unit or '-'} | `{_toml_value(spec.default)}` | {spec.range_text()} | {spec.doc} |")


def _toml_value(value) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, float):
        return f"{value:.6g}" if abs(value) < 1e6 else repr(value)
    return str(value)


from .lbvs import lbvs_group  # noqa: E402  (the group's commands use the helpers above
from .check import check_command  # noqa: E402
from .projector import projector_group  # noqa: E402
from .simulate import simulate_command  # noqa: E402
from .view import view_command  # noqa: E402

main.add_command(lbvs_group)
main.add_command(projector_group)
main.add_command(check_command)
main.add_command(view_command)
main.add_command(simulate_command)


def run() -> None:
    """The ``mslice`` program: the command line with no Python warning shown (a warning the user cannot act on is
    noise; the tests turn the ones that matter into errors)."""
    warnings.simplefilter("ignore")
    main()


if __name__ == "__main__":
    run()
