"""The fleet planner under change: random seams and homes, and whether each still gives two robots a good plan.

    python bench/bench_stability.py [--cases N] [--seed S] [--only NAME ...] [--keep DIR] [--timeout S]

Parts: the sword's outline and make_examples.py's T, L and box, 2 mm walls 2 mm
tall (two 1 mm layers), on the prototype. For each part, `--cases` cases (8 by
default), each a seam placed at random (`--seam random --seam-seed K`) and, in
every other case, two homes drawn at random too: anywhere on the projected
floor at least HOME_INSET inside its edges (a robot turning on the spot there
keeps its pattern on the image), HOME_CLEAR from the part and HOME_APART from
each other; the other cases keep the profile's homes. Each case is sliced and
split for two robots (`mslice split -n 2`) in a child process, and is good
when it is planned and two robots finish it at least GOOD_SPEEDUP times as
fast as one (a plan that leaves one robot idle is no plan for two).

Target (issue 32, "stable under change"): every case good.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import shutil
import subprocess
import sys
from pathlib import Path

import shapely

from measure import finish, measure, scratch  # noqa: E402  (bench/, beside this script)

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "examples"))
from make_examples import PARTS, shell, sword_outline  # noqa: E402

NAMES = ("sword", "T", "L", "box")
HEIGHT = 2.0
"""mm: two layers of each part, enough for robots to chase each other from one to the next."""
FLOOR = (-1220.0, -910.0, 1220.0, 910.0)
"""mm: the prototype's projected floor."""
HOME_INSET, HOME_CLEAR, HOME_APART = 400.0, 350.0, 450.0
GOOD_SPEEDUP = 1.5
FAST = ["--set", "robot.sample_rate=10", "--set", "projector.frame_rate=5"]
"""Fewer schedule rows and frames than the prototype's: the plan is the same, written sooner."""


def homes(outline, rng: random.Random) -> list[tuple[float, float, float]]:
    """Two homes (x, y mm, heading deg) drawn as the module says."""
    x0, y0, x1, y1 = FLOOR
    found: list[tuple[float, float, float]] = []
    while len(found) < 2:
        x, y = rng.uniform(x0 + HOME_INSET, x1 - HOME_INSET), rng.uniform(y0 + HOME_INSET, y1 - HOME_INSET)
        if outline.distance(shapely.Point(x, y)) > HOME_CLEAR and all(
                math.hypot(x - a, y - b) > HOME_APART for a, b, _ in found):
            found.append((round(x), round(y), rng.randrange(360)))
    return found


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=8, help="cases per part")
    parser.add_argument("--seed", type=int, default=0, help="seed of the seams and homes drawn")
    parser.add_argument("--only", nargs="+", choices=NAMES, help="these parts only")
    parser.add_argument("--keep", type=Path, help="keep the jobs in this directory")
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds a split may take before it is stopped")
    args = parser.parse_args()
    work = scratch(args.keep, "stability")
    mslice = [sys.executable, "-m", "mslice"]
    rng = random.Random(args.seed)
    rows, verdicts = [], []
    for name in args.only or NAMES:
        outline = sword_outline() if name == "sword" else PARTS[name]
        mesh = work / f"{name}.stl"
        shell(outline, HEIGHT).export(mesh)
        good = 0
        for case in range(args.cases):
            seam = rng.randrange(1000)
            drawn = homes(outline, rng) if case % 2 else None
            job = work / f"{name}-{case}.job"
            shutil.rmtree(job, ignore_errors=True)
            subprocess.run(mslice + ["slice", str(mesh), "-o", str(job), "-q", "--no-previews", "--layer-height", "1",
                                     "--first-layer-height", "1", "--seam", "random", "--seam-seed", str(seam)] + FAST,
                           check=True)
            where = ["--homes", ";".join(f"{x:g},{y:g},{d}" for x, y, d in drawn)] if drawn else []
            log = work / f"{name}-{case}.log"
            seconds, _ = measure(mslice + ["split", str(job), "-n", "2", "-q", "--no-previews"] + where, log,
                                 refusals=(1, -9), timeout=args.timeout)
            placed = "profile's" if drawn is None else "; ".join(f"({x:g}, {y:g}) {d} deg" for x, y, d in drawn)
            if list(job.glob("robot*.schedule.csv")):
                plan = json.loads((job / "job.json").read_text())["plan"]
                speedup = plan["speedup"]
                if speedup is None:  # one robot alone cannot print it: two robots can, which is better still
                    good += 1
                    said = f"{plan['makespan'] / 3600:.3f} h, one robot alone refused"
                else:
                    good += speedup >= GOOD_SPEEDUP
                    said = f"{plan['makespan'] / 3600:.3f} h, {speedup:.2f}x" + (
                        "" if speedup >= GOOD_SPEEDUP else f" (one robot does it all: {plan['notes'][0][:160]})")
            else:
                said = "refused: " + (log.read_text().strip().splitlines() or ["(no message)"])[-1][:200]
            rows.append(f"| {name} | {seam} | {placed} | {said} | {seconds:.0f} |")
            if not args.keep:
                shutil.rmtree(job)
        verdicts.append((f"{name}: every random seam and home gives two robots a plan at least {GOOD_SPEEDUP}x as "
                         "fast as one", good == args.cases, f"{good} of {args.cases}"))
    print("\n| part | seam seed | homes | plan | split (s) |")
    print("|---|---|---|---|---|")
    print("\n".join(rows))
    return finish(verdicts, work, args.keep)


if __name__ == "__main__":
    sys.exit(main())
