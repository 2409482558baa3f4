"""How fast `mslice simulate` runs against the print it simulates, and what it predicts for the bundled sword.

    python bench/bench_sim.py [JOBDIR] [--paper]

Without JOBDIR the bundled sword is sliced and split between two robots in a
temporary folder first (under a minute here). `mslice simulate` then runs in a
child process twice: on one worker (every robot in turn on one core: the
figure per robot per core) and on every core. Each run is timed with its
peak memory; the whole command counts (reading the plan, the closed loop,
measuring the walls, writing the files). With --paper the paper's controller
runs too, and its figures are printed beside the feed-forward ones.

Targets: at least 200 robot-seconds of print simulated per second on one core;
peak memory under 2 GB; for the two-robot sword in feed-forward mode, the
nozzle within 1.0 mm of the wall 95 % of the time and within 3 mm at worst,
no tracking loss, walls within 10 % of the design on average, and the two
robots, where they truly were, never closer than the safety distance less
5 mm.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

from measure import measure, print_verdicts  # noqa: E402

MSLICE = [sys.executable, "-m", "mslice"]


def simulate(job: Path, scratch: Path, jobs: int, mode: str) -> tuple[float, float, dict]:
    """One `mslice simulate` of ``job``: wall time, peak MB and sim.json."""
    seconds, peak = measure(MSLICE + ["simulate", str(job), "-q", "--jobs", str(jobs), "--mode", mode],
                            scratch / f"simulate-{mode}-{jobs}.log")
    return seconds, peak, json.loads((job / "sim.json").read_text())


def row(name: str, report: dict) -> str:
    walls, nozzle = report["walls"], report["nozzle_deviation"]
    ate = max(r["trajectory_error"]["unaligned"]["median"] for r in report["robots"])
    return (f"| {name} | {nozzle['median']:.3f} / {nozzle['p95']:.3f} / {nozzle['max']:.2f} | {ate:.2f} | "
            f"{walls['design']:.2f} | {walls['simulated']['mean']:.2f} | {walls['simulated']['max']:.2f} | "
            f"{walls['simulated']['min']:.2f} | {walls['simulated']['std']:.2f} | {report['tracking_losses']} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("jobdir", nargs="?", type=Path)
    parser.add_argument("--paper", action="store_true", help="Also run the paper's controller.")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        if args.jobdir is None:
            job = scratch / "sword.job"
            measure(MSLICE + ["slice", str(ROOT / "examples" / "sword.stl"), "-o", str(job), "-q"], scratch / "slice.log")
            measure(MSLICE + ["split", str(job), "--robots", "2", "-q", "--no-previews"], scratch / "split.log")
        else:
            job = scratch / args.jobdir.name
            shutil.copytree(args.jobdir, job)
        print_times = [r["print_time"] for r in json.loads((job / "job.json").read_text())["robots"]]
        one, peak_one, report = simulate(job, scratch, 1, "feedforward")
        every, peak_every, _ = simulate(job, scratch, 2, "feedforward")
        rate = sum(print_times) / one
        print(f"{job.name}: {len(print_times)} robot(s), {sum(print_times) / 3600:.2f} robot-hours of print")
        print()
        print("| run | wall time | print per second | peak |")
        print("|---|---|---|---|")
        print(f"| 1 worker | {one:.1f} s | {rate:.0f} s/s per core | {peak_one:.0f} MB |")
        print(f"| 2 workers | {every:.1f} s | {sum(print_times) / every:.0f} s/s | {peak_every:.0f} MB |")
        print()
        print("| controller | nozzle median / p95 / max (mm) | base error median (mm) | wall design | mean | max | "
              "min | std | tracking losses |")
        print("|---|---|---|---|---|---|---|---|---|")
        print(row("feedforward", report))
        if args.paper:
            print(row("paper", simulate(job, scratch, 2, "paper")[2]))
        walls, nozzle = report["walls"], report["nozzle_deviation"]
        apart = report["between_robots"]
        verdicts = []
        if apart["least"] is not None:
            least, safety = apart["least"]["least"], apart["safety_distance"]
            verdicts.append(("least simulated gap between robots", least >= safety - 5.0,
                             f"{least:.1f} mm at t = {apart['least']['t']:.0f} s (target >= safety distance {safety:g} "
                             "mm - 5 mm)"))
        print_verdicts(verdicts + [
            ("simulated print per second, one core", rate >= 200, f"{rate:.0f} (target >= 200)"),
            ("peak memory", max(peak_one, peak_every) < 2048, f"{max(peak_one, peak_every):.0f} MB (target < 2048)"),
            ("nozzle deviation, 95th percentile", nozzle["p95"] <= 1.0, f"{nozzle['p95']:.3f} mm (target <= 1.0)"),
            ("nozzle deviation, largest", nozzle["max"] <= 3.0, f"{nozzle['max']:.2f} mm (target <= 3)"),
            ("tracking losses", report["tracking_losses"] == 0, f"{report['tracking_losses']} (target 0)"),
            ("mean wall thickness over design", abs(walls["mean_over_design"] - 1) <= 0.1,
             f"{walls['mean_over_design']:.3f} (target within 10 %)"),
        ])


if __name__ == "__main__":
    main()
