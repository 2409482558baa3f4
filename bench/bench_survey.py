"""A projector's homography fitted from a floor survey: how well it puts the image's edges (where a neighbouring
tile takes over), and whether it names a misread point.

    python bench/bench_survey.py [--surveys N] [--noise MM] [--seed S]

Each survey: twelve pixels of the prototype's SVGA projector on a 4 x 3 grid reaching the image's edges, their
floor points off by Gaussian tape error (`--noise`, default 0.5 mm), fitted by `fit_points`
(`mslice projector fit --points`). For N surveys (default 200): the floor error along the image's four edges
(RMS over each survey, and the worst point), with all points good and with one point misread by 20 mm (a random
point and direction); how often the misread point alone is named, and how often a clean survey loses a point.

Targets (issue 33): a tile's fit from 12 points with 0.5 mm noise puts the seams within 0.7 mm (RMS along the
edges, 95 % of surveys), and names a planted 20 mm outlier (95 % of surveys).
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from measure import print_verdicts  # noqa: E402  (bench/, beside this script)

from mslice.projector.homography import fit_homography, fit_points

RESOLUTION = (800, 600)
SEAM_MM = 0.7
NAMED = 0.95


def edges() -> np.ndarray:
    along, down = np.linspace(0, 800, 81), np.linspace(0, 600, 61)
    return np.vstack([np.column_stack([along, np.zeros(81)]), np.column_stack([along, np.full(81, 600.0)]),
                      np.column_stack([np.zeros(61), down]), np.column_stack([np.full(61, 800.0), down])])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--surveys", type=int, default=200, help="surveys drawn")
    parser.add_argument("--noise", type=float, default=0.5, help="tape error (mm, standard deviation)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the draws")
    args = parser.parse_args()
    true = fit_homography([(-1220, 910), (1220, 910), (1220, -910), (-1220, -910)], RESOLUTION)
    u, v = np.meshgrid(np.linspace(8, 792, 4), np.linspace(8, 592, 3))
    pixels = np.column_stack([u.ravel(), v.ravel()])
    seam, truth = edges(), true.to_floor(edges())
    rng = np.random.default_rng(args.seed)
    clean_rms, clean_worst, bad_rms, named, lost = [], [], [], 0, 0
    start = time.perf_counter()
    for _ in range(args.surveys):
        floor = true.to_floor(pixels) + rng.normal(0.0, args.noise, pixels.shape)
        fit = fit_points(floor, pixels)
        off = np.linalg.norm(fit.homography.to_floor(seam) - truth, axis=1)
        clean_rms.append(math.sqrt((off ** 2).mean()))
        clean_worst.append(float(off.max()))
        lost += bool(fit.outliers)
        k, angle = int(rng.integers(len(pixels))), float(rng.uniform(0, 2 * math.pi))
        floor[k] += 20.0 * np.array([math.cos(angle), math.sin(angle)])
        fit = fit_points(floor, pixels)
        named += fit.outliers == (k,)
        off = np.linalg.norm(fit.homography.to_floor(seam) - truth, axis=1)
        bad_rms.append(math.sqrt((off ** 2).mean()))
    seconds = (time.perf_counter() - start) / (2 * args.surveys)
    p = lambda values: np.percentile(values, [50, 95, 100])  # noqa: E731
    print(f"\n{args.surveys} surveys of 12 points, {args.noise:g} mm tape error; {seconds * 1000:.0f} ms a fit\n")
    print("| survey | edges RMS p50 / p95 / max (mm) | worst edge point p50 / p95 (mm) |")
    print("|---|---|---|")
    print("| all points good | {:.3f} / {:.3f} / {:.3f} | {:.3f} / {:.3f} |".format(*p(clean_rms),
                                                                                  *p(clean_worst)[:2]))
    print("| one point misread by 20 mm | {:.3f} / {:.3f} / {:.3f} | |".format(*p(bad_rms)))
    print(f"\nmisread point named alone: {named} of {args.surveys}; clean surveys that lost a point: {lost}")
    print_verdicts([
        (f"seams within {SEAM_MM} mm RMS in 95 % of surveys", p(clean_rms)[1] <= SEAM_MM, f"{p(clean_rms)[1]:.3f} mm"),
        (f"a 20 mm misread point named in {NAMED:.0%} of surveys", named >= NAMED * args.surveys,
         f"{named / args.surveys:.1%}"),
    ])
    return 0


if __name__ == "__main__":
    sys.exit(main())
