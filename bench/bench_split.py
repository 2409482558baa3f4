"""How fast `mslice split` turns the bundled sword into checked plans, and how long those plans print.

    python bench/bench_split.py [--robots 1 2 3] [--jobs N] [--baseline CHECKOUT] [--keep DIR]

The sword is sliced with the prototype profile, then split for each robot
count in a child process whose wall time and peak memory are measured (the
checker and every file included, previews off). With ``--baseline`` (another
mslice checkout, say a worktree of an earlier commit), the same is run with
that checkout, alternately with this one, so that the ratios come from one
run on one machine.

Targets, on this 2-core machine: one robot in at most 15 s (at least 4,000 s
of print per second), two robots in at most 60 s, three in at most 120 s,
every run under 2 GB, and the single-robot sword printing in at most 95 % of
16.46 h (its print time before seams were chosen with the travel between
loops in mind). A split that mslice refuses is a MISS, with its time and the
refusal's first words.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

from measure import measure, print_verdicts, scratch  # noqa: E402  (bench/measure.py, beside this script)

ROOT = Path(__file__).resolve().parent.parent
TARGET_SECONDS = {1: 15.0, 2: 60.0, 3: 120.0}
TARGET_RATE = 4000.0
TARGET_MEMORY_MB = 2048.0
EARLIER_SINGLE_HOURS = 16.46
TARGET_SINGLE_SHARE = 0.95


def run(checkout: Path, work: Path, robots: int, jobs: int | None) -> dict:
    """Slice the sword with ``checkout``'s mslice and split it for ``robots``: the measured figures."""
    env = dict(os.environ, PYTHONPATH=str(checkout))
    mslice = [sys.executable, "-m", "mslice"]
    job = work / f"sword-{robots}.job"
    shutil.rmtree(job, ignore_errors=True)
    subprocess.run(mslice + ["slice", str(ROOT / "examples" / "sword.stl"), "-o", str(job), "-q", "--no-previews"],
                   check=True, env=env, cwd=work)
    split = mslice + ["split", str(job), "--robots", str(robots), "-q", "--no-previews"]
    if jobs is not None:
        split += ["--jobs", str(jobs)]
    # From the work folder: ``python -m`` puts the current folder first on the path, before PYTHONPATH.
    log = work / f"sword-{robots}.log"
    seconds, memory = measure(split, log, env, cwd=work, refusals=(1,))
    plan = json.loads((job / "job.json").read_text()).get("plan")
    if plan is None:
        # Refused (the job was sliced afresh, so it holds no plan): the log's last line says why.
        return {"seconds": seconds, "memory": memory, "makespan": math.nan, "single": math.nan,
                "refused": log.read_text().strip().splitlines()[-1]}
    single = plan.get("single_robot_time", plan["makespan"])  # None: one robot alone cannot print it
    return {"seconds": seconds, "memory": memory, "makespan": plan["makespan"],
            "single": math.nan if single is None else single}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, nargs="+", default=[1, 2, 3], help="robot counts to split for")
    parser.add_argument("--jobs", type=int, help="--jobs of every split [default: every core]")
    parser.add_argument("--baseline", type=Path, help="another mslice checkout to run beside this one")
    parser.add_argument("--keep", type=Path, help="keep the jobs in this directory")
    args = parser.parse_args()
    work = scratch(args.keep, "split")
    versions = [("this", ROOT)] + ([("baseline", args.baseline.resolve())] if args.baseline else [])
    results = {}
    for robots in args.robots:
        for name, checkout in versions:
            folder = work / name
            folder.mkdir(exist_ok=True)
            results[name, robots] = run(checkout, folder, robots, args.jobs)
            print(f"{name}, {robots} robot(s): {results[name, robots]['seconds']:.1f} s", file=sys.stderr, flush=True)
    print(f"\nmeasured on {os.cpu_count()} cores, --jobs {args.jobs or 'default (every core)'}\n")
    print("| version | robots | split (s) | print (h) | print s per split s | peak MB |")
    print("|---|---|---|---|---|---|")
    for (name, robots), r in results.items():
        printed = ("refused | - " if "refused" in r else
                   f"{r['makespan'] / 3600:.2f} | {r['makespan'] / r['seconds']:.0f} ")
        print(f"| {name} | {robots} | {r['seconds']:.1f} | {printed}| {r['memory']:.0f} |")
    if args.baseline:
        print("\n| robots | split time, this over baseline | print time, this over baseline |")
        print("|---|---|---|")
        for robots in args.robots:
            a, b = results["this", robots], results["baseline", robots]
            print(f"| {robots} | {a['seconds'] / b['seconds']:.2f} | {a['makespan'] / b['makespan']:.4f} |")
    verdicts = []
    for robots in args.robots:
        r = results["this", robots]
        target = TARGET_SECONDS.get(robots)
        if "refused" in r:
            verdicts.append((f"{robots} robot(s) get a plan", False, f"refused in {r['seconds']:.1f} s: "
                             f"{r['refused'][:300]}"))
        elif target is not None:
            verdicts.append((f"{robots} robot(s) split in at most {target:g} s", r["seconds"] <= target,
                             f"{r['seconds']:.1f} s"))
        verdicts.append((f"{robots} robot(s) peak memory under {TARGET_MEMORY_MB:.0f} MB", r["memory"] < TARGET_MEMORY_MB,
                         f"{r['memory']:.0f} MB"))
    if 1 in args.robots:
        r = results["this", 1]
        verdicts.append((f"one robot at least {TARGET_RATE:.0f} s of print per s", r["makespan"] / r["seconds"] >= TARGET_RATE,
                         f"{r['makespan'] / r['seconds']:.0f}"))
        share = r["makespan"] / 3600 / EARLIER_SINGLE_HOURS
        verdicts.append((f"single-robot sword at most {100 * TARGET_SINGLE_SHARE:.0f} % of {EARLIER_SINGLE_HOURS} h",
                         share <= TARGET_SINGLE_SHARE, f"{r['makespan'] / 3600:.2f} h ({100 * share:.1f} %)"))
    print_verdicts(verdicts)
    return 0


if __name__ == "__main__":
    sys.exit(main())
