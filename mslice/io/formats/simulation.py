"""The simulation's files: each robot's simulated run (``robotN.sim.csv``) and ``sim.json``, written and read back
as input (checked against the plan they claim to be of)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import BinaryIO, Callable, Sequence

import numpy as np

from ...errors import MsliceError
from ...motion.timing import Trajectory
from ...profile import profile_from_dict
from ...sim.run import SimRun, motor_updates
from ..files import load_json
from .csvtext import csv_writer, fixed, labelled
from .job import Field, planned_profile
from .schedules import TICK_SLACK, csv_finite, csv_numbers, csv_rows, first_bad, profile_twist

SIM_FORMAT = "mslice.sim"
"""``sim.json``'s format name."""

SIM_DIGITS = {"t": 6, "x": 4, "y": 4, "theta": 6, "nozzle_x": 4, "nozzle_y": 4, "v": 4, "v_side": 4, "omega": 6,
              "error": 3, "deviation": 4}
"""Every numeric column of ``robotN.sim.csv`` and the decimals it is written with."""


def sim_columns(twist: Sequence[str]) -> tuple[tuple[str, int], ...]:
    """The numeric columns of a simulated run of a robot kind commanded by the twist components ``twist``, with their
    decimals."""
    return tuple((name, SIM_DIGITS[name]) for name in ("t", "x", "y", "theta", "nozzle_x", "nozzle_y", *twist, "error",
                                                       "deviation"))


def sim_names(twist: Sequence[str]) -> tuple[str, ...]:
    """The columns of ``robotN.sim.csv`` in order, as its header names them."""
    return tuple(name for name, _ in sim_columns(twist)) + ("dots", "in_view", "state", "extruding", "layer")


STATES = ("tracking", "lost")
"""The ``state`` column's words, by the controller's state code."""


def sim_csv(run: SimRun, deviation: np.ndarray, twist: Sequence[str], jobs: int = 1) -> Callable[[BinaryIO], None]:
    """``robotN.sim.csv``: a header, then a row per motor update, the commanded twist as the components ``twist``;
    ``deviation`` empty where the schedule does not extrude. Formatted in blocks on up to ``jobs`` processes, never
    whole in memory."""
    columns = sim_columns(twist)

    def cells(rows: slice) -> list[np.ndarray]:
        return [fixed(deviation[rows] if name == "deviation" else getattr(run, name)[rows], digits)
                for name, digits in columns] + \
            [fixed(run.dots[rows], 0), fixed(run.in_view[rows], 0), labelled(run.state[rows], STATES),
             fixed(run.extruding[rows], 0), fixed(run.layer[rows], 0)]

    return csv_writer(sim_names(twist), len(run.t), cells, jobs)


def read_sim_run(path: Path, motor_rate: float, twist: Sequence[str]) -> dict[str, np.ndarray]:
    """Read ``robotN.sim.csv`` back, refusing what ``mslice simulate`` would not have written: the documented
    header, every value a finite number, ``deviation`` a distance where ``extruding`` is 1 and empty elsewhere,
    whole non-negative dot counts, a known state, ``extruding`` 0 or 1, ``layer`` from -1 up, rows on the motor
    clock, the commanded twist as the components ``twist``. The columns by name, ``state`` as its code;
    ``deviation`` NaN where empty."""
    header = sim_names(twist)
    rows = csv_rows(path, header, "simulated run")
    numeric = [k for k, name in enumerate(header) if name not in ("deviation", "state")]
    names = [header[k] for k in numeric]
    try:
        numbers = np.loadtxt(rows, delimiter=",", usecols=numeric, comments=None, ndmin=2)
    except ValueError:
        csv_numbers(path, [",".join(r.split(",")[k] for k in numeric) for r in rows], names, len(numeric))
        raise
    csv_finite(path, numbers, names)
    columns = {name: numbers[:, k] for k, name in enumerate(names)}
    words = np.loadtxt(rows, delimiter=",", usecols=[header.index("deviation"), header.index("state")],
                       dtype=str, comments=None, ndmin=2)
    columns["deviation"] = _deviations(path, words[:, 0])
    labels, codes = np.unique(words[:, 1], return_inverse=True)
    first_bad(path, ~np.isin(labels[codes.reshape(-1)], STATES),
              lambda i: f"state '{words[i, 1]}' is none of {', '.join(STATES)}")
    columns["state"] = np.array([STATES.index(label) for label in labels], dtype=np.int8)[codes.reshape(-1)]
    for name in ("dots", "in_view"):
        first_bad(path, (columns[name] != np.round(columns[name])) | (columns[name] < 0),
                  lambda i: f"{name} is {columns[name][i]:g}, not a whole number from 0 up")
    first_bad(path, (columns["extruding"] != 0) & (columns["extruding"] != 1),
              lambda i: f"extruding is {columns['extruding'][i]:g}, not 0 or 1")
    first_bad(path, (columns["layer"] != np.round(columns["layer"])) | (columns["layer"] < -1),
              lambda i: f"layer is {columns['layer'][i]:g}, not a whole number from -1 up")
    first_bad(path, (columns["extruding"] == 1) != np.isfinite(columns["deviation"]),
              lambda i: "deviation is given where the nozzle does not extrude, or missing where it does")
    ticks = np.arange(len(rows)) / motor_rate
    first_bad(path, np.abs(columns["t"] - ticks) > TICK_SLACK,
              lambda i: f"t = {columns['t'][i]:.6f} s where the {motor_rate:g} Hz motor update is at {ticks[i]:.6f} s")
    for name in ("dots", "in_view", "layer"):
        columns[name] = columns[name].astype(np.int64)
    columns["extruding"] = columns["extruding"].astype(np.int8)
    return columns


def _deviations(path: Path, cells: np.ndarray) -> np.ndarray:
    """The ``deviation`` column: NaN where empty, the first cell that is neither empty nor a finite number
    refused with its own line."""
    empty = cells == ""
    values = np.full(len(cells), np.nan)
    try:
        values[~empty] = cells[~empty].astype(np.float64)
        bad = ~empty & ~np.isfinite(values)
    except ValueError:
        bad = ~empty & ~np.array([_number(v) for v in cells])
    first_bad(path, bad, lambda i: f"deviation is '{cells[i]}', not a number")
    first_bad(path, values < 0, lambda i: f"deviation is {values[i]:g} mm, not a distance")
    return values


def _number(text: str) -> bool:
    """Whether a deviation as written is a finite number."""
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def read_simulation(jobdir: Path, job: dict, schedules: Sequence[Trajectory]) -> tuple[list[dict[str, np.ndarray]],
                                                                                         dict]:
    """The simulation of a job (job.json's ``simulation``, already checked): every robot's run as
    :func:`read_sim_run` gives it, and the summary the replay shows (mode, the nozzle's deviation). sim.json is
    checked against the plan (its robots, their print times, the world's settings) and each run against its
    robot's schedule: on the motor clock of the world it ran in, no longer than the schedule, the base never
    farther from the plan than ``sim.give_up``, the schedule's layers and extrusion at the run's clock, so that a
    run of another robot or another plan is refused."""
    simulation = job["simulation"]
    path = jobdir / simulation["report"]
    document = load_json(path, "simulation report", f"{path}: no such file; run mslice simulate again")
    report = Field(path, "", document)
    report.table()
    if document.get("format") != SIM_FORMAT or document.get("version") != 1:
        raise MsliceError(f"{path}: not an mslice simulation report of format version 1; run mslice simulate again")
    world = _world(report, job)
    deviation = report["nozzle_deviation"]
    for key in ("median", "p95", "max"):
        deviation[key].number(0.0)
    entries = report["robots"].items(len(schedules))
    runs = []
    for number, (entry, name, schedule) in enumerate(zip(entries, simulation["runs"], schedules), start=1):
        if entry["robot"].whole() != number:
            entry["robot"].refuse(f"is {entry['robot'].value}, where robot {number} comes")
        if abs(entry["print_time"].number(0.0) - schedule.duration) > PRINT_TIME_SLACK:
            entry["print_time"].refuse(f"is {entry['print_time'].value:g} s, but robot {number}'s schedule lasts "
                                       f"{schedule.duration:g} s: the simulation is of another plan")
        offset = entry["clock_offset"].number(-0.5 / world.camera.frame_rate - PRINT_TIME_SLACK,
                                              0.5 / world.camera.frame_rate + PRINT_TIME_SLACK)
        run = read_sim_run(jobdir / name, world.sim.motor_rate, profile_twist(world))
        _matches_schedule(jobdir / name, run, schedule, offset, world)
        _ends_as_reported(jobdir / name, run, entry["stopped"], schedule, world.sim.motor_rate)
        runs.append(run)
    return runs, {"mode": simulation["mode"], "nozzle_deviation": document["nozzle_deviation"]}


PRINT_TIME_SLACK = 2e-3
"""s. How far sim.json's times (written to 1e-3 s, or 1e-4 s for the clock offset) may be from the plan's."""

BASE_SLACK = 1e-3
"""mm. How far past ``sim.give_up`` a run's base may be from its plan: positions are written to 1e-4 mm."""


def _world(report: Field, job: dict):
    """The profile the simulation ran in: the plan's, with sim.json's [sim], [camera] and projector settings,
    validated as a profile is."""
    settings = report["settings"]
    sections = {name: settings[name].table() for name in ("sim", "camera", "projector")}
    planned = planned_profile(job)
    resolved = {**planned, "sim": sections["sim"], "camera": sections["camera"],
                "projector": {**planned["projector"], **sections["projector"]}}
    return profile_from_dict(resolved, f"{report.path} (settings)")


def _ends_as_reported(path: Path, run: dict[str, np.ndarray], stopped: Field, schedule: Trajectory,
                      motor_rate: float) -> None:
    """Refuse a run cut short of its schedule's end where sim.json says the robot did not stop, or that ends
    elsewhere than where it says the robot stopped."""
    ticks = motor_updates(schedule.duration, 1.0 / motor_rate)
    if stopped.value is None:
        if len(run["t"]) != ticks:
            raise MsliceError(f"{path}: {len(run['t'])} rows, but {stopped.path.name} says the robot ran its whole "
                              f"{schedule.duration:g} s schedule ({ticks} motor updates)")
        return
    end = (stopped["t"].number(), stopped["x"].number(), stopped["y"].number())
    last = (run["t"][-1], run["x"][-1], run["y"][-1])
    if max(abs(a - b) for a, b in zip(end, last)) > PRINT_TIME_SLACK:
        stopped.refuse(f"says the robot stopped at t = {end[0]:g} s, ({end[1]:g}, {end[2]:g}), but {path.name} ends "
                       f"at t = {last[0]:g} s, ({last[1]:g}, {last[2]:g})")


def _matches_schedule(path: Path, run: dict[str, np.ndarray], schedule: Trajectory, offset: float, world) -> None:
    """Refuse a run that is not of this schedule: longer than it, its base straying past ``sim.give_up`` from it,
    or its layers and extrusion not the schedule's at the run's clock (``t + offset``)."""
    plan = np.column_stack([np.interp(run["t"], schedule.t, schedule.x), np.interp(run["t"], schedule.t, schedule.y)])
    away = np.hypot(run["x"] - plan[:, 0], run["y"] - plan[:, 1])
    limit = world.sim.give_up + BASE_SLACK
    first_bad(path, away > limit, lambda i: f"the base is {away[i]:.1f} mm from where this robot's schedule puts it at "
              f"t = {run['t'][i]:g} s, past sim.give_up ({world.sim.give_up:g} mm): the run is of another robot "
              "or plan")
    ticks = motor_updates(schedule.duration, 1.0 / world.sim.motor_rate)
    if len(run["t"]) > ticks:
        raise MsliceError(f"{path}: line {ticks + 2}: t = {run['t'][ticks]:.6f} s is past the end of the robot's "
                          f"schedule ({schedule.duration:g} s): the run is of another plan")
    for name in ("layer", "extruding"):
        column = getattr(schedule, name)
        held = [column[np.clip(np.searchsorted(schedule.t, run["t"] + offset + side, side="right") - 1, 0,
                               len(schedule.t) - 1)] for side in (-PRINT_TIME_SLACK, PRINT_TIME_SLACK)]
        first_bad(path, (run[name] != held[0]) & (run[name] != held[1]),
                  lambda i: f"{name} is {run[name][i]}, but this robot's schedule has {held[0][i]} at t = "
                  f"{run['t'][i]:g} s: the run is of another robot or plan")
