"""`mslice view`: the replay of a plan as one self-contained HTML page."""

from __future__ import annotations

from pathlib import Path

import click

from . import Progress, reports_errors


@click.command("view")
@click.argument("jobdir", type=click.Path(path_type=Path, file_okay=False))
@click.option("-o", "--output", type=click.Path(path_type=Path, dir_okay=False),
              help="The page to write [default: JOBDIR/view.html].")
@click.option("--check", "run_check", is_flag=True, help="Run the checker and place its findings on the page.")
@click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
@reports_errors
def view_command(jobdir, output, run_check, quiet):
    """Write an interactive replay of the plan in JOBDIR: one HTML file that opens in any browser, no network.

    \b
    $ mslice view examples/sword.job
    """
    from ..check.checker import check_plan
    from ..io.files import write_file
    from ..io.readback import read_plan
    from ..io.formats.simulation import read_simulation
    from ..pool import cores
    import numpy as np

    from ..io.render.page import view_data, view_page
    from ..projector import robot_colours
    from ..view import replay, simulated_replay

    progress = Progress(quiet)
    progress("reading the plan", 0, 1)
    stored = read_plan(jobdir, tracks=run_check, jobs=cores())
    pattern = stored.pattern
    plan = stored.job["plan"]
    check = dict(plan["check"])
    if run_check:
        progress("checking invariants", 0, 1)
        report = check_plan(stored.trajectories, stored.walls, stored.params(), stored.tracks, pattern, cores())
        check = report.summary()
        check["findings"] = [{"invariant": v.invariant, "robot": v.robot.number, "t": v.t, "x": v.x, "y": v.y,
                              "text": str(v)} for v in report.violations]
    progress("thinning the schedules", 0, 1)
    shown = replay(stored.trajectories, stored.params().kinematics, stored.profile.fleet.safety_distance,
                   pattern.dots, pattern.dot_size, np.array(pattern.tiles.images_on_floor()))
    count = len(stored.trajectories)
    simulated, summary = (), None
    if "simulation" in stored.job:
        progress("reading the simulation", 0, 1)
        runs, summary = read_simulation(jobdir, stored.job, stored.trajectories)
        simulated = [simulated_replay(run) for run in runs]
    data = view_data(shown, f"{stored.job['source']['file']}: {count} robot(s), {shown.makespan / 3600:.2f} h",
                     robot_colours(count, stored.profile.projector.pattern_colours),
                     plan["waits"]["list"], plan["junctions"], check, simulated, summary,
                     stored.job.get("pattern", {}).get("hand_overs", []), pattern.offset, pattern.stretches)
    target = output or jobdir / "view.html"
    progress("writing the page", 0, 1)
    write_file(target, view_page(data))
    progress.message(f"wrote {target}")
