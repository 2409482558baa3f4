"""`mslice simulate`: the plan's print in closed loop, robot by robot, and the walls it predicts."""

from __future__ import annotations

from pathlib import Path

import click

from . import Progress, _parse_set, reports_errors
from ..errors import MsliceError

WORLD_KEYS = ("projector.dot_rendering", "projector.pattern_colours")
"""Keys outside [sim] and [camera] that the simulation may change: how the projector draws, not what the plan is."""


@click.command("simulate")
@click.argument("jobdir", type=click.Path(path_type=Path, file_okay=False))
@click.option("--mode", type=click.Choice(["feedforward", "paper"]), help="Controller [default: sim.control_mode].")
@click.option("--set", "settings", multiple=True, metavar="SECTION.KEY=VALUE",
              help="A [sim] or [camera] key, or projector.dot_rendering or pattern_colours, for this run; repeatable.")
@click.option("--model", type=click.Path(path_type=Path, dir_okay=False),
              help="Interaction model from mslice lbvs train [default: the camera's true L_e].")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the noise, slip and dropouts.")
@click.option("-j", "--jobs", type=click.IntRange(min=1), help="Worker processes [default: every core].")
@click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
@reports_errors
def simulate_command(jobdir, mode, settings, model, seed, jobs, quiet):
    """Simulate the plan in JOBDIR in closed loop: each robot's camera watching its pattern, its controller driving
    its wheels; write what it predicts (sim.json, robotN.sim.csv, pictures).

    \b
    $ mslice simulate examples/sword.job
    $ mslice simulate examples/sword.job --mode paper --set camera.latency=0.5
    """
    from ..io.files import write_job_dir
    from ..io.formats.recordings import read_model
    from ..io.formats.job import planned_profile
    from ..io.readback import read_plan
    from ..io.formats.schedules import profile_twist
    from ..io.jobdir import sim_job_files
    from ..pool import cores
    from ..profile import profile_from_dict
    from ..projector import robot_colours
    from ..sim import simulate_plan

    progress = Progress(quiet)
    if seed < 0:
        raise MsliceError(f"--seed must be a whole number from 0 up, got {seed}")
    overrides = _parse_set(settings)
    for key in overrides:
        if key.partition(".")[0] not in ("sim", "camera") and key not in WORLD_KEYS:
            raise MsliceError(f"command line: {key} is part of the plan, not of the world it runs in; split again with "
                              "it changed")
    progress("reading the plan", 0, 1)
    stored = read_plan(jobdir, jobs=jobs or cores())
    profile = profile_from_dict(planned_profile(stored.job), f"{jobdir / 'job.json'}", overrides)
    interaction = None
    if model is not None:
        learned = read_model(model)
        if tuple(learned.resolution) != tuple(profile.camera.resolution):
            raise MsliceError(f"{model}: learned at {list(learned.resolution)} px, but the camera sees "
                              f"{list(profile.camera.resolution)} px")
        interaction = learned.matrices
    count = len(stored.trajectories)
    colours = robot_colours(count, profile.projector.pattern_colours)
    sim = simulate_plan(stored.trajectories, stored.tracks, stored.walls, stored.job["plan"].get("junctions", []),
                        profile, mode=mode, seed=seed, interaction=interaction, jobs=jobs or cores(), progress=progress)
    progress("writing files", 0, 1)
    resolved = profile.as_dict()
    world = {name: resolved[name] for name in ("sim", "camera")}
    world["projector"] = {key.partition(".")[2]: resolved["projector"][key.partition(".")[2]] for key in WORLD_KEYS}
    earlier = stored.job.get("simulation", {})
    files = sim_job_files(stored.job, sim, stored.trajectories, stored.walls, world,
                          model.name if model else None, colours, profile_twist(profile), jobs or cores())
    write_job_dir(jobdir, files, replaced=earlier.get("runs", []) + earlier.get("pictures", []))
    r = sim.report
    for robot in r["robots"]:
        if robot["stopped"]:
            stop = robot["stopped"]
            progress.message(f"robot {robot['robot']} strayed {profile.sim.give_up:g} mm from its plan at "
                             f"t = {stop['t']:.1f} s, ({stop['x']:.0f}, {stop['y']:.0f}): the print fails there, and "
                             "its simulation stopped")
    between = r["between_robots"]["least"]
    if between is not None and between["least"] < profile.fleet.safety_distance:
        progress.message(f"robots {between['robots'][0]} and {between['robots'][1]} came within {between['least']:.0f} mm "
                         f"of each other at t = {between['t']:.1f} s, near ({between['x']:.0f}, {between['y']:.0f}): "
                         f"closer than fleet.safety_distance ({profile.fleet.safety_distance:g} mm) in closed loop")
    apart = f"; robots at least {between['least']:.0f} mm apart" if between is not None else ""
    walls = r["walls"]
    thickness = (f", walls {walls['simulated']['mean']:.2f} mm thick on average (design {walls['design']:.2f})"
                 if walls.get("stations") else "")
    progress.message(f"wrote {jobdir / 'sim.json'}: nozzle within {r['nozzle_deviation']['p95']:.2f} mm of the wall "
                     f"95 % of the time, {r['nozzle_deviation']['max']:.2f} mm at worst{thickness}; "
                     f"{r['tracking_losses']} tracking loss(es){apart}")
