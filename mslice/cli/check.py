"""`mslice check`: every invariant verified on a plan on disk, and with robots running late."""

from __future__ import annotations

from pathlib import Path

import click

from ..errors import MsliceError
from . import reports_errors


@click.command("check")
@click.argument("jobdir", type=click.Path(path_type=Path, file_okay=False))
@click.option("-j", "--jobs", type=click.IntRange(min=1), help="Worker processes [default: every core].")
@click.option("-q", "--quiet", is_flag=True, help="Print only violations.")
@click.option("--lag", type=click.FloatRange(min=0.0, max=3600.0),
              help="Also check separation and layer order with any robot up to this many seconds behind its schedule "
              "[default: the plan's fleet.lag_margin, which split planned for; 0: on time only].")
@reports_errors
def check_command(jobdir, jobs, quiet, lag):
    """Verify every invariant (docs/architecture.md) on the plan stored in JOBDIR; exit 1 if any fails.

    \b
    $ mslice check examples/sword.job --lag 2
    """
    from ..check.checker import check_plan
    from ..io.readback import read_plan
    from ..pool import cores

    stored = read_plan(jobdir, jobs=jobs or cores())
    if lag is None:
        lag = stored.profile.fleet.lag_margin if len(stored.trajectories) > 1 else 0.0
    report = check_plan(stored.trajectories, stored.walls, stored.params(), stored.tracks, stored.pattern,
                        jobs or cores(), lag=lag)
    for violation in report.violations:
        click.echo(str(violation))
    if not report.ok:
        raise MsliceError(f"{jobdir}: {sum(report.counts.values())} failing samples")
    if not quiet:
        late = f", with any robot up to {lag:g} s late" if lag else ""
        click.echo(f"{jobdir}: all invariants hold on {report.samples} samples of {len(stored.trajectories)} "
                   f"robot(s){late}")
