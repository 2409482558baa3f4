"""`mslice projector`: the ceiling projector's floor-to-pixel mapping, fitted from measured floor points."""

from __future__ import annotations

from pathlib import Path

import click

from . import _numbers, reports_errors


@click.group("projector")
def projector_group():
    """The ceiling projector: the floor-to-pixel mapping."""


@projector_group.command("fit")
@click.option("-p", "--profile", "profile_name", default="prototype", show_default=True, help="Profile with the projector.")
@click.option("--corners", metavar="X,Y;X,Y;X,Y;X,Y", help="Measured floor positions (mm) of the image corners: "
              "top-left, top-right, bottom-right, bottom-left [default: the profile's floor_corners].")
@click.option("--points", type=click.Path(path_type=Path, dir_okay=False),
              help="A floor survey: CSV x,y,u,v, the measured floor point (mm) of each lit pixel (px), 4 or more; "
                   "fitted by least squares, each point's residual printed and outliers named.")
@reports_errors
def projector_fit(profile_name, corners, points):
    """Fit the homography from measured floor points; print it, the pixel size and (from a survey) each point's
    residual.

    \b
    $ mslice projector fit --corners "-1220,910;1220,910;1220,-910;-1220,-910"
    $ mslice projector fit --points survey.csv
    """
    from ..profile import load_profile
    from ..projector.homography import fit_homography

    profile = load_profile(profile_name)
    resolution = profile.projector.resolution
    if corners is not None and points is not None:
        raise click.UsageError("give --corners or --points, not both")
    table = None
    if points is not None:
        homography, table = _survey_fit(points, resolution)
    else:
        if corners is None:
            floor = profile.projector.floor_corners
        else:
            floor = [_numbers(part.strip(), (2,), "four X,Y corners in mm separated by ';'") for part in corners.split(";")]
            if len(floor) != 4:
                raise click.BadParameter(f"expected four corners, got {len(floor)}", param_hint="--corners")
        homography = fit_homography(floor, resolution)
    smallest, mean, largest = homography.pixel_size(resolution)
    rows = ", ".join("[" + ", ".join(f"{v:.10g}" for v in row) + "]" for row in homography.matrix)
    click.echo(f"homography = [{rows}]")
    click.echo(f"# one pixel covers {mean:.3f} mm of floor ({smallest:.3f} to {largest:.3f} mm over the image)")
    if table is not None:
        click.echo(table)


def _survey_fit(path: Path, resolution: tuple[int, int]):
    """A survey read and fitted, outliers warned of on stderr: the homography and the residual table to print."""
    import numpy as np

    from ..io.formats.survey import read_survey
    from ..projector.homography import SCATTER_FLOOR, fit_points

    floor, pixels = read_survey(path, resolution)
    fit = fit_points(floor, pixels)
    kept = len(floor) - len(fit.outliers)
    for i in fit.outliers:
        click.echo(f"mslice: warning: {path} line {i + 2}: the floor point ({floor[i, 0]:g}, {floor[i, 1]:g}) mm lies "
                   f"{fit.held_out[i]:.1f} mm from where the other points put pixel ({pixels[i, 0]:g}, "
                   f"{pixels[i, 1]:g}), {fit.held_out[i] / max(fit.scatter, SCATTER_FLOOR):.0f} times their scatter: a "
                   "misreading; left out", err=True)
    if fit.outliers:
        click.echo(f"mslice: recovered: fitted to the other {kept} points", err=True)
    lines = [f"# fitted to {kept} of {len(floor)} points: floor error {fit.scatter:.3f} mm RMS (the survey's scatter), "
             f"{float(np.delete(fit.floor_error, list(fit.outliers)).max()):.3f} mm at worst",
             "# line      x (mm)      y (mm)   u (px)   v (px)  off (mm)  off (px)  held out (mm)"]
    for i in range(len(floor)):
        held = "" if not np.isfinite(fit.held_out[i]) else f"{fit.held_out[i]:13.3f}"
        mark = "  outlier, left out" if i in fit.outliers else ""
        lines.append(f"# {i + 2:4d} {floor[i, 0]:11.3f} {floor[i, 1]:11.3f} {pixels[i, 0]:8.2f} {pixels[i, 1]:8.2f} "
                     f"{fit.floor_error[i]:9.3f} {fit.pixel_error[i]:9.3f}  {held}{mark}")
    return fit.homography, "\n".join(lines)
