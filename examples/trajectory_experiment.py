"""The paper's trajectory and control accuracy experiment, simulated: a robot following its pattern round a rectangle.

    python examples/trajectory_experiment.py [--seeds N] [-p PROFILE] [--set SECTION.KEY=VALUE ...]

As in the paper (section IV-B), the robot prints nothing: its pattern moves
round a rectangle (the bundled ``rectangle.stl``'s, 400 mm x 300 mm), driven
forwards at the profile's print speed and turned in place at its corners at
the plan's turning rate (the paper gives neither), and the robot follows it with the
paper's LBVS law, without its control constraints and with them, and with
mslice's feed-forward law beside them. Each runs under ``--seeds`` draws of
the camera's noise, dropouts and phase. The table gives the base's absolute
trajectory error (ATE) as the paper's table does, after the SE(2) alignment
of the tutorial it cites, and unaligned; for each figure the median over the
seeds and, in brackets, their range; then the time some of the pattern's
dots were out of the camera's view, and the time the law was short of the
dots it steers on (the whole pattern, in both frames, without the
constraints; any three with them) and held its command or stopped. The paper's own
rows follow. Its constrained RMS (1.67 mm) cannot go with its median (3.12
mm): errors half of which reach 3.12 mm have an RMS of at least
3.12 / sqrt(2) = 2.21 mm, so the median and the largest error are the figures
to compare.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import tomllib

import numpy as np

from mslice.motion.moves import Drive, Pivot
from mslice.motion.timing import Limits, Trajectory, sample, time_moves
from mslice.profile import Profile, load_profile
from mslice.projector.pattern import pattern_params, pattern_track
from mslice.robot.identity import fleet
from mslice.robot.kinematics import kinematics_for
from mslice.sim.control import LOST
from mslice.sim.metrics import trajectory_error
from mslice.sim.run import simulate_robot

RECTANGLE = (400.0, 300.0)
"""mm. The rectangle the pattern drives round (the bundled rectangle.stl's)."""

CONTROLLERS = (
    ("LBVS without constraints", "paper", {"sim.constraints": 0}),
    ("LBVS with constraints", "paper", {"sim.constraints": 1}),
    ("feed-forward", "feedforward", {}),
)
"""The controllers: name, ``mslice simulate`` mode, and profile keys."""

PAPER = (("the paper, without constraints", 19.28, 10.13, 57.67), ("the paper, with constraints", 1.67, 3.12, 7.30))
"""The paper's table: ATE RMS, median and max (mm)."""

AGREEMENT = 0.35
"""How near the paper's figure a run's counts as agreeing with it (a share of the figure)."""


def rectangle(profile: Profile) -> Trajectory:
    """The robot's schedule round the rectangle, its centre at the floor's origin: forwards along each side at the
    print speed, a quarter turn in place at each corner, the arm held."""
    robot = profile.robot
    kin = kinematics_for(robot)
    limits = dataclasses.replace(Limits.from_profile(profile, kin), travel_speed=profile.print.print_speed)
    width, height = RECTANGLE
    base, theta, moves = np.array([-width / 2, -height / 2]), 0.0, []
    for side in (width, height, width, height):
        moves.append(Drive(0, base, theta, side, math.pi / 2, robot.arm_reach, 0.0))
        base = base + side * np.array([math.cos(theta), math.sin(theta)])
        moves.append(Pivot(0, base, theta, math.pi / 2, math.pi / 2, robot.arm_reach, 0.0, False))
        theta += math.pi / 2
    return sample(time_moves(moves, limits), 1.0 / robot.sample_rate)


def follow(profile: Profile, schedule: Trajectory, mode: str, seed: int) -> dict:
    """One run of the robot following its pattern along ``schedule``: its ATE, aligned and not (mm), and the time
    (s, once the first frames have come) with some of its dots out of view and with its law short of the dots it
    steers on."""
    pattern = pattern_params(profile)
    track = pattern_track(schedule, pattern.homography, pattern.offset, pattern.frame_rate, schedule.duration)
    run = simulate_robot(fleet(1)[0], [schedule], [track], profile, mode=mode, seed=seed)
    error = trajectory_error(run, schedule)
    settled = run.t >= profile.camera.latency + 2.0 / profile.camera.frame_rate
    return {"aligned": error["aligned"], "unaligned": error["unaligned"],
            "out_of_view": float((settled & (run.in_view < len(pattern.dots))).sum()) / profile.sim.motor_rate,
            "lost": float((settled & (run.state == LOST)).sum()) / profile.sim.motor_rate, "stopped": bool(run.stopped)}


def experiment(seeds: int = 16, profile_name: str = "prototype", overrides: dict | None = None) -> list[dict]:
    """Every controller's runs round the rectangle, one per seed: a row each of the runs' figures."""
    rows = []
    for name, mode, keys in CONTROLLERS:
        profile = load_profile(profile_name, {**(overrides or {}), **keys})
        schedule = rectangle(profile)
        rows.append({"controller": name, "runs": [follow(profile, schedule, mode, seed) for seed in range(seeds)]})
    return rows


def figure(runs: list[dict], *path: str) -> str:
    """The median over the runs of one figure, and their range."""
    values = []
    for run in runs:
        value = run
        for key in path:
            value = value[key]
        values.append(value)
    return f"{statistics.median(values):.2f} ({min(values):.2f}-{max(values):.2f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=16, help="Runs per controller, each its own noise [default: 16].")
    parser.add_argument("-p", "--profile", default="prototype", help="Profile [default: prototype].")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="Override a profile key (repeatable).")
    args = parser.parse_args()
    overrides = {key: tomllib.loads(f"v = {value}")["v"] for key, value in (item.split("=", 1) for item in args.overrides)}
    rows = experiment(args.seeds, args.profile, overrides)
    print(f"The pattern round a {RECTANGLE[0]:.0f} mm x {RECTANGLE[1]:.0f} mm rectangle; ATE in mm, the median over "
          f"{args.seeds} seeds (their range).\n")
    print("| controller | ATE RMS | median | max | unaligned median | unaligned max | time with dots out of view (s) "
          "| time short of the dots it steers on (s) | strayed off |")
    print("|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        runs = row["runs"]
        stopped = sum(run["stopped"] for run in runs)
        print(f"| {row['controller']} | {figure(runs, 'aligned', 'rms')} | {figure(runs, 'aligned', 'median')} | "
              f"{figure(runs, 'aligned', 'max')} | {figure(runs, 'unaligned', 'median')} | "
              f"{figure(runs, 'unaligned', 'max')} | {figure(runs, 'out_of_view')} | {figure(runs, 'lost')} | "
              f"{stopped} of {len(runs)} |")
    for name, rms, median, largest in PAPER:
        print(f"| {name} | {rms:.2f} | {median:.2f} | {largest:.2f} | | | | | |")
    for (name, _, median, largest), row in zip(PAPER, rows):
        near = [sum(abs(run["aligned"][key] - value) <= AGREEMENT * value for run in row["runs"])
                for key, value in (("median", median), ("max", largest))]
        print(f"\n{row['controller']}: the median within {AGREEMENT:.0%} of {name}'s in {near[0]} of "
              f"{len(row['runs'])} runs, the max in {near[1]}.")


if __name__ == "__main__":
    main()
