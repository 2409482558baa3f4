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
@click.option("--points", type=click.Path(path_type=Path, dir_okay=False), multiple=True,
              help="A floor survey: CSV x,y,u,v, the measured floor point (mm) of each lit pixel (px), 4 or more; "
                   "fitted by least squares, each point's residual printed and outliers named. Once per projector "
                   "of a tiled floor, in the profile's order: each overlap is checked too.")
@reports_errors
def projector_fit(profile_name, corners, points):
    """Fit the homography from measured floor points; print it, the pixel size and (from a survey) each point's
    residual; with a survey per projector, how well they agree where their images overlap.

    \b
    $ mslice projector fit --corners "-1220,910;1220,910;1220,-910;-1220,-910"
    $ mslice projector fit --points survey.csv
    $ mslice projector fit -p room --points tile1.csv --points tile2.csv --points tile3.csv --points tile4.csv
    """
    from ..profile import load_profile
    from ..projector.homography import fit_homography

    profile = load_profile(profile_name)
    resolution = profile.projector.resolution
    if corners is not None and points:
        raise click.UsageError("give --corners or --points, not both")
    if len(points) > 1:
        _tiles_fit(points, resolution)
        return
    table = None
    if points:
        fit, surveyed = _survey_fit(points[0], resolution)
        homography, table = fit.homography, _residuals(fit, *surveyed)
    else:
        if corners is None:
            floor = profile.projector.floor_corners
        else:
            floor = [_numbers(part.strip(), (2,), "four X,Y corners in mm separated by ';'") for part in corners.split(";")]
            if len(floor) != 4:
                raise click.BadParameter(f"expected four corners, got {len(floor)}", param_hint="--corners")
        homography = fit_homography(floor, resolution)
    click.echo(f"homography = {_matrix(homography)}")
    _pixel_line(homography, resolution)
    if table is not None:
        click.echo(table)


def _matrix(homography) -> str:
    return "[" + ", ".join("[" + ", ".join(f"{v:.10g}" for v in row) + "]" for row in homography.matrix) + "]"


def _pixel_line(homography, resolution: tuple[int, int], prefix: str = "") -> None:
    smallest, mean, largest = homography.pixel_size(resolution)
    click.echo(f"# {prefix}one pixel covers {mean:.3f} mm of floor ({smallest:.3f} to {largest:.3f} mm over the image)")


def _tiles_fit(points: tuple[Path, ...], resolution: tuple[int, int]) -> None:
    """One fit per survey, printed as the profile's tile_homographies, then every overlap checked: a seam over the
    tolerance is warned of on stderr, naming the two projectors and by how much."""
    from ..projector.seams import SEAM_TOLERANCE, seams

    fits, surveys = [], []
    for path in points:
        fit, surveyed = _survey_fit(path, resolution)
        fits.append(fit)
        surveys.append(surveyed)
    click.echo("tile_homographies = [" + ", ".join(_matrix(f.homography) for f in fits) + "]")
    for k, (fit, path, surveyed) in enumerate(zip(fits, points, surveys)):
        click.echo(f"# projector {k + 1} ({path}):")
        _pixel_line(fit.homography, resolution, "  ")
        click.echo(_residuals(fit, *surveyed))
    found = seams(fits, surveys, resolution)
    click.echo(f"# overlaps, against a tolerance of {SEAM_TOLERANCE:g} px between two projectors:")
    if not found:
        click.echo("#   none: no two projectors' images overlap")
    for seam in found:
        a, b = (k + 1 for k in seam.tiles)
        click.echo(f"#   projectors {a} and {b}: {seam.area / 1e6:.3f} m^2; the fits' uncertainty there "
                   f"{seam.spread_mm[0]:.3f} mm median, {seam.spread_mm[1]:.3f} mm at most "
                   f"({seam.spread_px[1]:.3f} px); {len(seam.marks)} mark(s) measured under both")
        for x, y, mm, px in seam.marks:
            click.echo(f"#     mark ({x:.1f}, {y:.1f}) mm: drawn {mm:.3f} mm ({px:.3f} px) apart")
        if seam.worst_px > SEAM_TOLERANCE:
            worst = max(seam.marks, key=lambda m: m[3], default=None)
            where = (f"at the mark ({worst[0]:.1f}, {worst[1]:.1f}) mm they draw it {worst[2]:.2f} mm "
                     f"({worst[3]:.2f} px) apart" if worst is not None and worst[3] >= seam.spread_px[1] else
                     f"their fits may draw a point {seam.spread_mm[1]:.2f} mm ({seam.spread_px[1]:.2f} px) apart")
            click.echo(f"mslice: warning: projectors {a} and {b} disagree where their images overlap: {where}, over "
                       f"the {SEAM_TOLERANCE:g} px tolerance; survey more points there or fit again", err=True)


def _survey_fit(path: Path, resolution: tuple[int, int]):
    """A survey read and fitted, outliers warned of on stderr: the fit, and the survey's floor points and pixels."""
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
    return fit, (floor, pixels)


def _residuals(fit, floor, pixels) -> str:
    """The fit's residual table: a line per measured point."""
    import numpy as np

    kept = len(floor) - len(fit.outliers)
    lines = [f"# fitted to {kept} of {len(floor)} points: floor error {fit.scatter:.3f} mm RMS (the survey's scatter), "
             f"{float(np.delete(fit.floor_error, list(fit.outliers)).max()):.3f} mm at worst",
             "# line      x (mm)      y (mm)   u (px)   v (px)  off (mm)  off (px)  held out (mm)"]
    for i in range(len(floor)):
        held = "" if not np.isfinite(fit.held_out[i]) else f"{fit.held_out[i]:13.3f}"
        mark = "  outlier, left out" if i in fit.outliers else ""
        lines.append(f"# {i + 2:4d} {floor[i, 0]:11.3f} {floor[i, 1]:11.3f} {pixels[i, 0]:8.2f} {pixels[i, 1]:8.2f} "
                     f"{fit.floor_error[i]:9.3f} {fit.pixel_error[i]:9.3f}  {held}{mark}")
    return "\n".join(lines)
