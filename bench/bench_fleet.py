"""The fleet planner on the parts a new user tries: planned or refused, makespan, speedup and bound, for N = 1 to 4.

    python bench/bench_fleet.py [--keep DIR] [--robots N] [--only NAME ...] [--profiles NAME ...] [--jobs J]
                                [--timeout S]

Parts: the bundled sword (0.4 mm layers), the sword at twice its size
(`--scale 2`, 1.6 m long; where the floor does not hold it with room for the patterns, one robot's split
refusing it for a pattern off the image, the largest scale in steps of 0.1 that one robot plans), and the
outlines of `examples/make_examples.py`
PARTS (a T, a plus sign, a U, a comb, a six-point star, an E, an L, a box and a 0.8 m ring,
2 mm walls 10 mm tall at 1 mm layers), each sliced with each profile named
(`prototype`, the differential drive, and `omni`, the same robot on a
mecanum base, unless `--profiles` says otherwise) and split by
`mslice split --robots N` in a child process (its wall time and peak memory
measured). The checker runs in every split, invariants 1 to 9;
a plan that fails it is refused. For each: planned or refused (the refusal's
last line), where the plan draws the pattern (its offset from the base),
makespan, speedup over one robot, the split's own lower bound (a proof: the
walls' least work over N) and the makespan's ratio to it, the base's half turns (its pivots' total turn
over pi), the split's time and peak memory.

Targets (issue 32, for the prototype): every part one robot can reach planned with one robot;
every refusal within 30 s; sword speedup >= 1.85 / 2.4 / 2.9 for N = 2 / 3 /
4; the single-robot sword <= 14.8 h; every makespan <= 1.15 of its bound;
the four-robot sword split <= 3 min and < 2 GB; the two-robot sword clean under `mslice check --lag 2`.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

from measure import finish, measure, scratch  # noqa: E402  (bench/, beside this script)

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "examples"))
from make_examples import PARTS  # noqa: E402

SWORD_SPEEDUP = {2: 1.85, 3: 2.4, 4: 2.9}
SINGLE_SWORD_H = 14.8
OVER_BOUND = 1.15
REFUSAL_S = 30.0
SPLIT4_S, SPLIT4_MB = 180.0, 2048.0
LAG = 2.0
SMALL = ["--layer-height", "1", "--first-layer-height", "1"]
UNREACHABLE = {"E"}
"""Parts no robot can print: the E's 100 mm notches take no base (its refusal says so, with the wall's length)."""


def jobs_to_run(work: Path, only: list[str] | None) -> list[tuple[str, Path, list[str]]]:
    """(name, mesh, slice options) of every part benched."""
    subprocess.run([sys.executable, str(ROOT / "examples" / "make_examples.py"), "--parts", str(work)], check=True)
    sword = ROOT / "examples" / "sword.stl"
    found = [("sword", sword, []), ("sword x2", sword, ["--scale", "2"])]  # x2: shrunk to fit (largest_fitting)
    found += [(name, work / f"{name}.stl", SMALL) for name in PARTS]
    return [j for j in found if only is None or j[0] in only]


SHRINK = 0.1
"""Step (of scale) by which a part the floor does not hold is made smaller, down to its own size."""


def largest_fitting(mslice: list[str], name: str, mesh: Path, options: list[str], profile: str, work: Path,
                    workers: list[str]) -> tuple[str, list[str]]:
    """The scale option of the largest copy of ``mesh`` (from ``options``' --scale down by SHRINK, to 1) that one
    robot's split does not refuse for a pattern off the projected image, and the part's name at that scale."""
    scale = float(options[options.index("--scale") + 1])
    while True:
        scaled = options[:options.index("--scale")] + ["--scale", f"{scale:g}"]
        probe = work / f"fit-{scale:g}.job"
        shutil.rmtree(probe, ignore_errors=True)
        subprocess.run(mslice + ["slice", str(mesh), "-o", str(probe), "-q", "--no-previews", "--profile", profile]
                       + scaled, check=True)
        split = subprocess.run(mslice + ["split", str(probe), "-q", "--no-previews"] + workers, capture_output=True,
                               text=True)
        shutil.rmtree(probe, ignore_errors=True)
        if split.returncode == 0 or "projected image" not in split.stderr or scale <= 1.0 + 1e-9:
            return f"{name.split(' x')[0]} x{scale:g}", scaled
        scale = round(scale - SHRINK, 6)


def half_turns(job: Path) -> float:
    """Every robot's pivots' total turn, in half turns (pi)."""
    total = 0.0
    for schedule in sorted(job.glob("robot*.schedule.csv")):
        with schedule.open() as f:
            rows = csv.reader(f)
            header = next(rows)
            theta, motion = header.index("theta"), header.index("motion")
            last = None
            for row in rows:
                if row[motion] == "pivot" and last is not None:
                    total += abs(float(row[theta]) - last)
                last = float(row[theta])
    return total / math.pi


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keep", type=Path, help="keep the jobs in this directory")
    parser.add_argument("--robots", type=int, default=4, help="largest fleet tried")
    parser.add_argument("--only", nargs="+", help="these parts only (sword, 'sword x2', T, plus, U, comb, star, E, L, box, ring)")
    parser.add_argument("--profiles", nargs="+", default=["prototype", "omni"],
                        help="profiles each part is sliced with [default: prototype omni]")
    parser.add_argument("--jobs", type=int, help="worker processes of each split [default: every core]")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds a split may take before it is stopped")
    args = parser.parse_args()
    work = scratch(args.keep, "fleet")
    mslice = [sys.executable, "-m", "mslice"]
    workers = ["--jobs", str(args.jobs)] if args.jobs else []
    rows, verdicts = [], []
    for (name, mesh, options), profile in ((part, profile) for part in jobs_to_run(work, args.only)
                                           for profile in args.profiles):
        if "--scale" in options:
            name, options = largest_fitting(mslice, name, mesh, options, profile, work, workers)
        slug = f"{name.replace(' ', '')}-{profile}"
        sliced = work / f"{slug}.sliced"
        shutil.rmtree(sliced, ignore_errors=True)
        subprocess.run(mslice + ["slice", str(mesh), "-o", str(sliced), "-q", "--no-previews", "--profile", profile]
                       + options, check=True)
        reference = profile == "prototype"
        single = None
        for robots in range(1, args.robots + 1):
            job = work / f"{slug}-{robots}.job"
            shutil.rmtree(job, ignore_errors=True)
            shutil.copytree(sliced, job)
            log = work / f"{slug}-{robots}.log"
            seconds, peak = measure(mslice + ["split", str(job), "-n", str(robots), "-q", "--no-previews"] + workers,
                                    log, refusals=(1, -9), timeout=args.timeout)
            plan = None
            if (job / "job.json").exists() and list(job.glob("robot*.schedule.csv")):
                plan = json.loads((job / "job.json").read_text())["plan"]
            if plan is None:
                reason = (log.read_text().strip().splitlines() or ["(no message)"])[-1]
                rows.append(f"| {name} | {profile} | {robots} | refused: {reason} | | | | | | | {seconds:.0f} | "
                            f"{peak:.0f} |")
                verdicts.append((f"{name}, {profile}, N = {robots}: refusal within {REFUSAL_S:.0f} s",
                                 seconds <= REFUSAL_S, f"{seconds:.0f} s"))
                if robots == 1 and name not in UNREACHABLE and reference:
                    verdicts.append((f"{name} planned with one robot", False, "refused"))
                continue
            makespan, bound = plan["makespan"], plan["lower_bound"]
            single = makespan if robots == 1 else single
            speedup = single / makespan if single else plan["speedup"]  # None: one robot alone cannot print it
            shown = "-" if speedup is None else f"{speedup:.2f}"
            turns = half_turns(job)
            x, y = plan["pattern_offset"]
            rows.append(f"| {name} | {profile} | {robots} | planned | ({x:g}, {y:g}) | {makespan / 3600:.2f} | "
                        f"{shown} | {bound / 3600:.2f} | {makespan / bound:.3f} | {turns:.0f} | {seconds:.0f} | "
                        f"{peak:.0f} |")
            verdicts.append((f"{name}, {profile}, N = {robots}: makespan over its lower bound <= {OVER_BOUND}",
                             makespan / bound <= OVER_BOUND, f"{makespan / bound:.3f}"))
            if reference and name == "sword" and robots in SWORD_SPEEDUP:
                verdicts.append((f"sword speedup, N = {robots} >= {SWORD_SPEEDUP[robots]}",
                                 speedup is not None and speedup >= SWORD_SPEEDUP[robots], shown))
            if reference and name == "sword" and robots == 1:
                verdicts.append((f"single-robot sword <= {SINGLE_SWORD_H} h", makespan / 3600 <= SINGLE_SWORD_H,
                                 f"{makespan / 3600:.2f} h"))
            if reference and name == "sword" and robots == 2:
                checked = work / f"{slug}-{robots}-lag.log"
                measure(mslice + ["check", str(job), "--lag", str(LAG)] + workers, checked, refusals=(1,))
                said = (checked.read_text().strip().splitlines() or ["(no message)"])[-1]
                verdicts.append((f"two-robot sword clean with any robot up to {LAG:g} s late (mslice check --lag)",
                                 "all invariants hold" in said, said))
            if reference and name == "sword" and robots == 4:
                verdicts.append((f"four-robot sword split <= {SPLIT4_S:.0f} s, < {SPLIT4_MB:.0f} MB",
                                 seconds <= SPLIT4_S and peak < SPLIT4_MB, f"{seconds:.0f} s, {peak:.0f} MB"))
            if not args.keep:
                shutil.rmtree(job)
    print("\n| part | profile | N | plan | pattern at (mm) | makespan (h) | speedup | lower bound (h) | ratio | "
          "half turns | split (s) | peak (MB) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    return finish(verdicts, work, args.keep)


if __name__ == "__main__":
    sys.exit(main())
