"""Several robots on one print: makespan, speedup, separation and waits for N = 1 to 4.

    python bench/bench_fleet.py [--keep DIR] [--ring-layers N] [--robots N] [--only sword|ring]

Jobs: the bundled sword and a ring of 0.8 m diameter with 10 mm walls, both
sliced with the prototype profile, then `mslice split --robots N` for N = 1..4
(the checker runs in every one; a plan that fails it is refused). The lower
bound is the larger of one robot's print time over N and the longest island
no split can share. Targets: the makespan within 10 % of that bound for N = 2
on the sword and within 20 % for N = 4 on the ring, with no separation
violation.

The ring is printed from homes at the projected floor's inner corners, facing
it (RING_HOMES): the profile's homes stand 832 mm from the ring's centre,
inside the band its robots' bases sweep (out to 860 mm with the safety
distance), and a robot facing away from the part has its pattern, 310 mm
behind it, in that band.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_compile import make_ring  # noqa: E402  (bench/, beside this script)

ROOT = Path(__file__).resolve().parent.parent
TARGETS = {("sword", 2): 0.10, ("ring", 4): 0.20}
RING_HOMES = "-850,-540,32.4;850,540,212.4;850,-540,147.6;-850,540,-32.4"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keep", type=Path, help="keep the jobs in this directory")
    parser.add_argument("--ring-layers", type=int, default=20, help="layers of the ring")
    parser.add_argument("--robots", type=int, default=4, help="largest fleet tried")
    parser.add_argument("--only", choices=("sword", "ring"), help="one of the two jobs")
    args = parser.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="mslice-bench-fleet-"))
    work.mkdir(parents=True, exist_ok=True)
    ring = work / "ring.stl"
    make_ring(ring, args.ring_layers)
    mslice = [sys.executable, "-m", "mslice"]
    rows = []
    for name, mesh in (("sword", ROOT / "examples" / "sword.stl"), ("ring", ring)):
        if args.only not in (None, name):
            continue
        sliced = work / f"{name}.sliced"
        subprocess.run(mslice + ["slice", str(mesh), "-o", str(sliced), "-q", "--no-previews"], check=True)
        single = None
        for robots in range(1, args.robots + 1):
            job = work / f"{name}-{robots}.job"
            shutil.rmtree(job, ignore_errors=True)
            shutil.copytree(sliced, job)
            began = time.perf_counter()
            homes = ["--homes", RING_HOMES] if name == "ring" else []
            done = subprocess.run(mslice + ["split", str(job), "--robots", str(robots), "-q", "--no-previews"] + homes,
                                  capture_output=True, text=True)
            seconds = time.perf_counter() - began
            if done.returncode != 0:
                rows.append((name, robots, None, done.stderr.strip().splitlines()[-1], seconds))
                continue
            plan = json.loads((job / "job.json").read_text())["plan"]
            single = plan["makespan"] if robots == 1 else single
            rows.append((name, robots, plan, single, seconds))
    print(f"\nmeasured on {os.cpu_count()} cores; ring {args.ring_layers} layers\n")
    print("| job | N | makespan (h) | speedup | lower bound (h) | over bound | closest approach (mm) | waits | waited (h) | checker | compute (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    verdicts = []
    for name, robots, plan, single, seconds in rows:
        if plan is None:
            print(f"| {name} | {robots} | refused: {single} | | | | | | | | {seconds:.0f} |")
            verdicts.append(f"MISS  {name}, {robots} robots: refused")
            continue
        one = single or plan["single_robot_time"]
        bound = max(one / robots, plan["lower_bound"] if robots > 1 else 0.0)
        over = plan["makespan"] / bound - 1.0
        gap = plan.get("closest_approach") or {}
        closest = f"{gap['gap']:.1f} (robots {gap['robots'][0]}, {gap['robots'][1]} at t = {gap['t'] / 3600:.2f} h)" if gap else "-"
        ok = "clean" if plan["check"]["ok"] else "FAILS"
        print(f"| {name} | {robots} | {plan['makespan'] / 3600:.2f} | {one / plan['makespan']:.2f} | {bound / 3600:.2f} | "
              f"{100 * over:+.1f} % | {closest} | {plan['waits']['count']} | {plan['waits']['total'] / 3600:.2f} | {ok} | {seconds:.0f} |")
        target = TARGETS.get((name, robots))
        if target is not None:
            passed = over <= target and plan["check"]["invariants"]["6"]["violations"] == 0
            verdicts.append(f"{'PASS' if passed else 'MISS'}  {name}, {robots} robots: {100 * over:+.1f} % over the lower "
                            f"bound (target within {100 * target:.0f} %), separation violations "
                            f"{plan['check']['invariants']['6']['violations']}")
    print()
    print("\n".join(verdicts))
    if args.keep is None:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
