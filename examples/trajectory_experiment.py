"""The paper's trajectory and control accuracy experiment, simulated: a robot following a rectangle.

    python examples/trajectory_experiment.py [-o FOLDER]

The robot prints ``rectangle.stl`` (400 mm x 300 mm, one layer of a 2 mm
wall): its base drives the rectangle round both loops, turning in place at
the corners. ``mslice simulate`` then runs it three ways: the paper's LBVS law
without its control constraints, with them, and the feed-forward mode. The
paper's finding: without the constraints the robot loses dots at the
rotations and strays far; with them its error is a few millimetres. The
table gives the base's absolute trajectory error (RMS, median, max, as the
paper's table), the nozzle's deviation from the wall, the time some of the
pattern's dots were out of the camera's view, the tracking losses, and when the robot strayed so
far (``sim.give_up``) that the print failed.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

RUNS = (
    ("LBVS without constraints", ["--mode", "paper", "--set", "sim.constraints=0"]),
    ("LBVS with constraints", ["--mode", "paper", "--set", "sim.constraints=1"]),
    ("feed-forward", ["--mode", "feedforward"]),
)
"""The three controllers, as `mslice simulate` options."""


def mslice(*args) -> None:
    subprocess.run([sys.executable, "-m", "mslice", *map(str, args), "-q"], check=True)


def experiment(folder: Path) -> list[dict]:
    """Slice, split and simulate the rectangle in ``folder``; one row of figures per controller."""
    job = folder / "rectangle.job"
    mslice("slice", HERE / "rectangle.stl", "-o", job, "--no-previews")
    mslice("split", job, "--no-previews")
    rows = []
    for name, options in RUNS:
        mslice("simulate", job, "--jobs", "1", *options)
        report = json.loads((job / "sim.json").read_text())
        robot = report["robots"][0]
        tracking = robot["tracking"]
        rows.append({"controller": name, "ate": robot["trajectory_error"]["unaligned"],
                     "nozzle": report["nozzle_deviation"],
                     "out_of_view": tracking["out_of_view_time"],
                     "losses": tracking["losses"],
                     "stopped": robot["stopped"]["t"] if robot["stopped"] else None})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path, help="Folder to keep the job in [default: a temporary one].")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        folder = args.output or Path(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        rows = experiment(folder)
    print("| controller | ATE RMS (mm) | median | max | nozzle p95 / max (mm) | time with dots out of view (s) | losses | "
          "strayed off at |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        stopped = f"{r['stopped']:.0f} s" if r["stopped"] is not None else "-"
        print(f"| {r['controller']} | {r['ate']['rms']:.2f} | {r['ate']['median']:.2f} | {r['ate']['max']:.2f} | "
              f"{r['nozzle']['p95']:.2f} / {r['nozzle']['max']:.2f} | {r['out_of_view']:.1f} | {r['losses']} | "
              f"{stopped} |")
    print("| the paper, without constraints | 19.28 | 10.13 | 57.67 | | | | |")
    print("| the paper, with constraints | 1.67 | 3.12 | 7.30 | | | | |")


if __name__ == "__main__":
    main()
