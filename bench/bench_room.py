"""The room example end to end: four robots print a 2.4 m pavilion under four projectors, and a tiled floor's fit.

    python bench/bench_room.py [--keep DIR] [--jobs J] [--seed S]

The part is `examples/pavilion.stl` (a 2.4 m x 1.2 m wall with corners rounded
at 300 mm, 2 mm thick and 10 mm tall, sliced at 1 mm layers) on the `room`
profile (four of the prototype's projectors in a 2 x 2 grid). Each command runs
in a child process, as a user types it (its wall time and peak memory
measured): `mslice slice`, `mslice split -n 1` (the reference on the same
floor) and `-n 4`, `mslice check`, `mslice pattern` (one video per
projector), `mslice simulate` (each projector misregistered by the profile's
`sim.tile_offset` and `tile_rotation`: at most 0.3 px) and `mslice view`. Then a
tile's calibration: 12 pixels of each projector (a 4 x 3 grid reaching its
image's edges) surveyed with 0.5 mm of tape error and one reading of projector 1 planted 20 mm off, fitted by
`mslice projector fit`; the floor error of each fit, against the true
homography, at the floor its image shares with another's (the seams).

Targets (issue 33): the part planned by four robots with invariants 1-9 clean;
speedup over one robot on the same floor >= 3.0; the four-robot split <= 5 min
and < 3 GB on two cores; simulated nozzle deviation p95 <= 1.0 mm over the
whole print and <= 1.5 mm within 100 mm of a seam; no hand-over while
extruding unless the plan justifies it (`job.json`'s `pattern.hand_overs`: no
frame of the span both projectors hold the pattern finds the robot idle); the videos >= 20x real time; the fit's
floor error at the seams <= 0.7 mm (RMS over the shared floor; the worst
point is printed beside it), and the planted outlier named.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import shapely

from measure import finish, measure, print_verdicts, scratch  # noqa: E402  (bench/, beside this script)

ROOT = Path(__file__).resolve().parent.parent
PART = ROOT / "examples" / "pavilion.stl"
PROFILE = "room"
ROBOTS = 4
SMALL = ["--layer-height", "1", "--first-layer-height", "1"]
SPEEDUP = 3.0
SPLIT_S, SPLIT_MB = 300.0, 3072.0
NOZZLE_P95, SEAM_P95 = 1.0, 1.5
REAL_TIME = 20.0
GRID = (4, 3)
"""Pixels surveyed across each image, reaching its edges, as docs/projector.md advises."""
SURVEY_POINTS, TAPE_ERROR, OUTLIER = GRID[0] * GRID[1], 0.5, 20.0
SEAM_ERROR = 0.7
EDGE_PX = 20.0
"""px. How far inside its image's edge a surveyed pixel lies."""


def survey(folder: Path, seed: int) -> tuple[list[Path], int]:
    """A survey per projector of the room (SURVEY_POINTS pixels, their floor points read with TAPE_ERROR of
    scatter), one reading of projector 1 OUTLIER mm off: the files and the planted reading's line."""
    from mslice.profile import load_profile
    from mslice.projector.homography import tiles_for

    projector = load_profile(PROFILE).projector
    width, height = projector.resolution
    rng = np.random.default_rng(seed)
    files, planted = [], 2 + SURVEY_POINTS // 2
    for k, tile in enumerate(tiles_for(projector)):
        u, v = np.meshgrid(np.linspace(EDGE_PX, width - EDGE_PX, GRID[0]), np.linspace(EDGE_PX, height - EDGE_PX, GRID[1]))
        pixels = np.column_stack([u.ravel(), v.ravel()])
        floor = tile.to_floor(pixels) + rng.normal(0.0, TAPE_ERROR, (SURVEY_POINTS, 2))
        if k == 0:
            floor[planted - 2] += [OUTLIER, 0.0]
        path = folder / f"tile{k + 1}.csv"
        with path.open("w", newline="") as f:
            out = csv.writer(f, lineterminator="\n")
            out.writerow(["x", "y", "u", "v"])
            out.writerows([f"{x:.3f}", f"{y:.3f}", f"{u:.3f}", f"{v:.3f}"] for (x, y), (u, v) in zip(floor, pixels))
        files.append(path)
    return files, planted


def seam_errors(printed: str) -> list[tuple[float, float]]:
    """Each projector's floor error (mm, RMS and worst) at its seams: how far from the truth the fitted homography
    ``printed`` (as `mslice projector fit` prints `tile_homographies`) puts the pixels the true one lights at the
    floor its image shares with another projector's."""
    from mslice.profile import load_profile
    from mslice.projector.homography import Homography, tiles_for

    projector = load_profile(PROFILE).projector
    true = tiles_for(projector)
    line = next(t for t in printed.splitlines() if t.startswith("tile_homographies = "))
    fitted = [Homography(np.array(m, dtype=float)) for m in json.loads(line.split("=", 1)[1])]
    width, height = projector.resolution
    corners = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
    images = [shapely.polygons(t.to_floor(corners)) for t in true]
    worst = []
    for k, (tile, fit) in enumerate(zip(true, fitted)):
        shared = shapely.union_all([images[k].intersection(images[j]) for j in range(len(true)) if j != k])
        x0, y0, x1, y1 = shared.bounds
        x, y = np.meshgrid(np.linspace(x0, x1, 80), np.linspace(y0, y1, 80))
        points = np.column_stack([x.ravel(), y.ravel()])
        points = points[shapely.contains_xy(shared, points[:, 0], points[:, 1])]
        error = np.linalg.norm(fit.to_floor(tile.to_pixels(points)) - points, axis=1)
        worst.append((float(np.sqrt(np.mean(error**2))), float(error.max())))
    return worst


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keep", type=Path, help="keep the jobs in this directory")
    parser.add_argument("--jobs", type=int, help="worker processes of each command [default: every core]")
    parser.add_argument("--seed", type=int, default=0, help="seed of the survey's tape error")
    args = parser.parse_args()
    work = scratch(args.keep, "room")
    mslice = [sys.executable, "-m", "mslice"]
    workers = ["--jobs", str(args.jobs)] if args.jobs else []
    sliced = work / "pavilion.sliced"
    shutil.rmtree(sliced, ignore_errors=True)
    subprocess.run(mslice + ["slice", str(PART), "-p", PROFILE, "-o", str(sliced), "-q", "--no-previews"] + SMALL,
                   check=True)
    rows, verdicts, plans = [], [], {}
    for robots in (1, ROBOTS):
        job = work / f"pavilion-{robots}.job"
        shutil.rmtree(job, ignore_errors=True)
        shutil.copytree(sliced, job)
        seconds, peak = measure(mslice + ["split", str(job), "-n", str(robots), "-q", "--no-previews"] + workers,
                                work / f"split-{robots}.log", refusals=(1,))
        if not list(job.glob("robot*.schedule.csv")):
            said = (work / f"split-{robots}.log").read_text().strip().splitlines()[-1]
            print(f"split -n {robots} refused: {said}")
            verdicts.append((f"the 2.4 m pavilion planned by {robots} robot(s)", False, said))
            print_verdicts(verdicts)
            return 1
        plans[robots] = json.loads((job / "job.json").read_text())["plan"]
        rows.append((f"split -n {robots}", seconds, peak))
    job = work / f"pavilion-{ROBOTS}.job"
    one, four = plans[1]["makespan"], plans[ROBOTS]["makespan"]
    seconds, peak = next((s, p) for what, s, p in rows if what == f"split -n {ROBOTS}")
    verdicts.append((f"speedup of {ROBOTS} robots over one on the same floor >= {SPEEDUP}", one / four >= SPEEDUP,
                     f"{one / 3600:.2f} h / {four / 3600:.2f} h = {one / four:.2f}"))
    verdicts.append((f"split -n {ROBOTS} <= {SPLIT_S:.0f} s, < {SPLIT_MB:.0f} MB", seconds <= SPLIT_S and peak < SPLIT_MB,
                     f"{seconds:.0f} s, {peak:.0f} MB"))

    seconds, peak = measure(mslice + ["check", str(job)] + workers, work / "check.log", refusals=(1,))
    said = (work / "check.log").read_text().strip().splitlines()[-1]
    rows.append(("check", seconds, peak))
    verdicts.append((f"the pavilion, N = {ROBOTS}, invariants 1-9 clean (mslice check)", "all invariants hold" in said,
                     said))

    seconds, peak = measure(mslice + ["pattern", str(job), "-q"] + workers, work / "pattern.log")
    rows.append(("pattern", seconds, peak))
    pattern = json.loads((job / "job.json").read_text())["pattern"]
    verdicts.append((f"the {len(pattern['videos'])} videos together >= {REAL_TIME:.0f}x real time",
                     four / seconds >= REAL_TIME, f"{four / seconds:.1f}x ({four:.0f} s of print in {seconds:.0f} s)"))
    handed = pattern["hand_overs"]
    extruding = [h for h in handed if h["extruding"]]
    faded = sum(1 for h in extruding if h["cross_fade"] > 0)
    justified = [h for h in extruding if h["idle_frames"] == 0]
    verdicts.append(("hand-overs while extruding: none, or each justified (job.json: the robot extrudes at every "
                     "frame both projectors hold its pattern)", len(justified) == len(extruding),
                     f"{len(extruding)} of {len(handed)}, {len(justified)} of them justified, {faded} cross-faded"))

    seconds, peak = measure(mslice + ["simulate", str(job), "-q"] + workers, work / "simulate.log")
    rows.append(("simulate", seconds, peak))
    sim = json.loads((job / "sim.json").read_text())
    whole, near = sim["nozzle_deviation"]["p95"], sim["seams"]["nozzle_near"]["p95"]
    wrong = sim["settings"]["sim"]
    verdicts.append((f"simulated nozzle deviation p95 <= {NOZZLE_P95} mm (each projector shifted "
                     f"{wrong['tile_offset']} mm and turned {wrong['tile_rotation']} rad: at most 0.3 px)",
                     whole <= NOZZLE_P95, f"{whole:.2f} mm"))
    verdicts.append((f"simulated nozzle deviation p95 within {sim['seams']['band']:.0f} mm of a seam <= {SEAM_P95} mm",
                     near <= SEAM_P95, f"{near:.2f} mm (elsewhere {sim['seams']['nozzle_elsewhere']['p95']:.2f} mm)"))

    seconds, peak = measure(mslice + ["view", str(job), "-o", str(work / "replay.html"), "-q"], work / "view.log")
    rows.append(("view", seconds, peak))

    files, planted = survey(work, args.seed)
    fitted = subprocess.run(mslice + ["projector", "fit", "-p", PROFILE] + [a for f in files for a in ("--points", str(f))],
                            capture_output=True, text=True, check=True)
    (work / "fit.log").write_text(fitted.stdout + fitted.stderr)
    errors = seam_errors(fitted.stdout)
    verdicts.append((f"each projector's fit from {SURVEY_POINTS} points ({TAPE_ERROR} mm scatter), floor error at "
                     f"its seams <= {SEAM_ERROR} mm RMS", max(rms for rms, _ in errors) <= SEAM_ERROR,
                     ", ".join(f"{rms:.2f}" for rms, _ in errors) + " mm RMS (at worst "
                     + ", ".join(f"{most:.2f}" for _, most in errors) + " mm)"))
    named = re.search(rf"^#\s+{planted}\s.*outlier", fitted.stdout, re.M) is not None
    verdicts.append((f"the fit names the reading planted {OUTLIER:.0f} mm off (tile1.csv line {planted})", named,
                     "named" if named else "not named"))

    print("\n| command | wall time (s) | peak (MB) |")
    print("|---|---|---|")
    print("\n".join(f"| {what} | {s:.1f} | {p:.0f} |" for what, s, p in rows))
    print(f"\nmakespan: one robot {one / 3600:.2f} h, {ROBOTS} robots {four / 3600:.2f} h "
          f"({plans[ROBOTS]['lower_bound'] / 3600:.2f} h lower bound); hand-overs {len(handed)}")
    return finish(verdicts, work, args.keep)


if __name__ == "__main__":
    sys.exit(main())
