"""The files ``mslice simulate`` writes into a job: each robot's simulated run, ``sim.json`` and the pictures."""

from __future__ import annotations

import math
from pathlib import Path
from typing import BinaryIO, Callable, Sequence

import numpy as np
from matplotlib.collections import LineCollection

from .. import __version__
from ..motion.timing import Trajectory
from ..sim.metrics import planned_base
from ..sim.run import SimRun
from ..sim.simulate import Simulation
from ..slicing.walls import LayerWalls
from ..errors import MsliceError
from .csvtext import csv_writer, fixed, labelled
from .files import Content, dumps_json
from .readback import load_json
from .schedules import TICK_SLACK, csv_finite, csv_numbers, csv_rows, first_bad
from .preview import _draw_outline, _figure, _floor_axes, _hex, png

SIM_FORMAT = "mslice.sim"
"""``sim.json``'s format name."""

SIM_COLUMNS = (("t", 6), ("x", 4), ("y", 4), ("theta", 6), ("nozzle_x", 4), ("nozzle_y", 4), ("v", 4),
               ("omega", 6), ("error", 3), ("deviation", 4))
"""Numeric columns of ``robotN.sim.csv`` and the decimals each is written with."""

SIM_NAMES = tuple(name for name, _ in SIM_COLUMNS) + ("dots", "in_view", "state", "extruding", "layer")
"""The columns of ``robotN.sim.csv`` in order, as its header names them."""

STATES = ("tracking", "lost")
"""The ``state`` column's words, by the controller's state code."""


def sim_csv(run: SimRun, deviation: np.ndarray, jobs: int = 1) -> Callable[[BinaryIO], None]:
    """``robotN.sim.csv``: a header, then a row per motor update; ``deviation`` empty where the schedule does not
    extrude. Formatted in blocks on up to ``jobs`` processes, never whole in memory."""

    def cells(rows: slice) -> list[np.ndarray]:
        return [fixed(deviation[rows] if name == "deviation" else getattr(run, name)[rows], digits)
                for name, digits in SIM_COLUMNS] + \
            [fixed(run.dots[rows], 0), fixed(run.in_view[rows], 0), labelled(run.state[rows], STATES),
             fixed(run.extruding[rows], 0), fixed(run.layer[rows], 0)]

    return csv_writer(SIM_NAMES, len(run.t), cells, jobs)


def read_sim_run(path: Path, motor_rate: float) -> dict[str, np.ndarray]:
    """Read ``robotN.sim.csv`` back, refusing what ``mslice simulate`` would not have written: the documented
    header, every value a finite number (``deviation`` one or empty), whole non-negative dot counts, a known
    state, ``extruding`` 0 or 1, ``layer`` from -1 up, rows on the motor clock. The columns by name, ``state`` as
    its code; ``deviation`` NaN where empty."""
    rows = csv_rows(path, SIM_NAMES, "simulated run")
    numeric = [k for k, name in enumerate(SIM_NAMES) if name not in ("deviation", "state")]
    names = [SIM_NAMES[k] for k in numeric]
    try:
        numbers = np.loadtxt(rows, delimiter=",", usecols=numeric, comments=None, ndmin=2)
    except ValueError:
        csv_numbers(path, [",".join(r.split(",")[k] for k in numeric) for r in rows], names, len(numeric))
        raise
    csv_finite(path, numbers, names)
    columns = {name: numbers[:, k] for k, name in enumerate(names)}
    words = np.loadtxt(rows, delimiter=",", usecols=[SIM_NAMES.index("deviation"), SIM_NAMES.index("state")],
                       dtype=str, comments=None, ndmin=2)
    try:
        columns["deviation"] = np.where(words[:, 0] == "", "nan", words[:, 0]).astype(np.float64)
    except ValueError:
        columns["deviation"] = np.array([float(v) if _number(v) else np.inf for v in words[:, 0]])
    first_bad(path, np.isinf(columns["deviation"]) | (np.isnan(columns["deviation"]) & (words[:, 0] != "")),
              lambda i: f"deviation is '{words[i, 0]}', not a number")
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
    ticks = np.arange(len(rows)) / motor_rate
    first_bad(path, np.abs(columns["t"] - ticks) > TICK_SLACK,
              lambda i: f"t = {columns['t'][i]:.6f} s where the {motor_rate:g} Hz motor update is at {ticks[i]:.6f} s")
    for name in ("dots", "in_view", "layer"):
        columns[name] = columns[name].astype(np.int64)
    columns["extruding"] = columns["extruding"].astype(np.int8)
    return columns


def _number(text: str) -> bool:
    """Whether a deviation as written is a finite number."""
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def read_simulation(jobdir: Path, job: dict, motor_rate: float) -> tuple[list[dict[str, np.ndarray]], dict]:
    """The simulation of a job (job.json's ``simulation``, already checked): every robot's run as
    :func:`read_sim_run` gives it, and the summary the replay shows (mode, the nozzle's deviation)."""
    simulation = job["simulation"]
    runs = [read_sim_run(jobdir / name, motor_rate) for name in simulation["runs"]]
    path = jobdir / simulation["report"]
    document = load_json(path, "simulation report", f"{path}: no such file; run mslice simulate again")
    deviation = document.get("nozzle_deviation") if isinstance(document, dict) else None
    if not isinstance(deviation, dict) or not all(isinstance(deviation.get(k), (int, float)) and not
                                                  isinstance(deviation.get(k), bool) for k in ("median", "p95", "max")):
        raise MsliceError(f"{path}: nozzle_deviation must give median, p95 and max in mm; run mslice simulate again")
    return runs, {"mode": simulation["mode"], "nozzle_deviation": deviation}


def sim_job_files(job: dict, sim: Simulation, schedules: Sequence[Trajectory], walls: Sequence[LayerWalls],
                  settings: dict, model: str | None, colours, jobs: int = 1) -> dict[str, Content]:
    """The files ``mslice simulate`` writes into a planned job, and job.json updated (``job`` is changed to
    match). ``settings``: the profile sections the world ran with; ``model``: the interaction model's file;
    ``jobs``: processes that format the runs' CSV files."""
    files: dict[str, Content] = {}
    names = []
    for entry, run, deviation in zip(job["robots"], sim.runs, sim.deviations):
        name = f"robot{entry['robot']}.sim.csv"
        files[name] = sim_csv(run, deviation, jobs)
        names.append(name)
    title = job["source"]["file"]
    files["sim_error.png"] = error_picture(sim, schedules, title, colours)
    worst = _worst(sim)
    if worst is not None:
        files["sim_layer.png"] = layer_picture(sim, walls, worst["layer"], title)
        files["sim_worst.png"] = worst_picture(sim, schedules, worst, title, colours)
    pictures = sorted(n for n in ("sim_error.png", "sim_layer.png", "sim_worst.png") if n in files)
    document = {"format": SIM_FORMAT, "version": 1, "mslice_version": __version__, "job": title,
                "interaction": model or "camera", "settings": settings, **sim.report,
                "files": {"runs": names, "pictures": pictures}}
    files["sim.json"] = dumps_json(document)
    job["simulation"] = {"report": "sim.json", "mode": sim.report["mode"], "seed": sim.report["seed"],
                         "runs": names, "pictures": pictures}
    job["files"] = sorted(set(job.get("files", [])) | set(files) | {"job.json"})
    files["job.json"] = dumps_json(job)
    return files


def _worst(sim: Simulation) -> dict | None:
    """The largest deviation of any robot (its time, layer and place, and the robot)."""
    found = [dict(w, robot=r["robot"]) for r in sim.report["robots"] for w in r["nozzle_deviation"]["worst"][:1]]
    return max(found, key=lambda w: w["deviation"]) if found else None


def error_picture(sim: Simulation, schedules: Sequence[Trajectory], title: str, colours) -> bytes:
    """Per robot over the print: the nozzle's deviation from the wall while extruding, and the base's distance from
    where the plan puts it, with tracking losses marked."""
    figure = _figure(11.0, 6.5)
    top = figure.add_subplot(2, 1, 1)
    bottom = figure.add_subplot(2, 1, 2, sharex=top)
    hours = max((r.t[-1] for r in sim.runs if len(r.t)), default=0.0) > 2 * 3600
    scale, unit = (3600.0, "h") if hours else (1.0, "s")
    for run, schedule, deviation, colour, entry in zip(sim.runs, schedules, sim.deviations, colours,
                                                       sim.report["robots"]):
        step = max(len(run.t) // 20000, 1)
        base = np.linalg.norm(np.column_stack([run.x, run.y]) - planned_base(run, schedule), axis=1)
        top.plot(run.t[::step] / scale, deviation[::step], color=_hex(colour), lw=0.6, label=f"robot {run.robot}")
        bottom.plot(run.t[::step] / scale, base[::step], color=_hex(colour), lw=0.6)
        for loss in entry["tracking"]["list"]:
            top.axvline(loss["t"] / scale, color="red", lw=0.4, alpha=0.5)
    top.set_ylabel("nozzle deviation (mm)")
    top.legend(loc="upper right", fontsize=8)
    top.set_title(f"{title}: simulated ({sim.report['mode']}); red lines: pattern lost")
    bottom.set_ylabel("base error (mm)")
    bottom.set_xlabel(f"t ({unit})")
    for ax in (top, bottom):
        ax.grid(True, lw=0.3)
    figure.tight_layout()
    return png(figure)


def layer_picture(sim: Simulation, walls: Sequence[LayerWalls], layer: int, title: str) -> bytes:
    """One layer's simulated nozzle paths while extruding, coloured by their deviation from the wall."""
    figure = _figure()
    ax = figure.add_subplot()
    lw = next((w for w in walls if w.layer.index == layer), None)
    if lw is not None:
        _draw_outline(ax, lw)
    segments, values = [], []
    for run, deviation in zip(sim.runs, sim.deviations):
        rows = np.flatnonzero((run.layer[:-1] == layer) & np.isfinite(deviation[:-1]) & np.isfinite(deviation[1:]))
        points = np.column_stack([run.nozzle_x, run.nozzle_y])
        segments += list(np.stack([points[rows], points[rows + 1]], axis=1))
        values += list(deviation[rows])
    if segments:
        lines = LineCollection(segments, array=np.asarray(values), cmap="inferno_r", linewidths=1.2,
                               label="simulated nozzle, extruding")
        ax.add_collection(lines)
        figure.colorbar(lines, ax=ax, label="nozzle deviation from the wall (mm)")
        ax.autoscale()
    _floor_axes(ax)
    ax.set_title(f"{title}: layer {layer}, simulated nozzle paths coloured by deviation")
    return png(figure)


def worst_picture(sim: Simulation, schedules: Sequence[Trajectory], worst: dict, title: str, colours) -> bytes:
    """The simulated nozzle and base paths over the planned ones, around the worst deviation of the print."""
    figure = _figure(11.0, 5.5)
    near, wide = figure.add_subplot(1, 2, 1), figure.add_subplot(1, 2, 2)
    robot = worst["robot"]
    run, schedule = sim.runs[robot - 1], schedules[robot - 1]
    window = (worst["t"] - 30.0, worst["t"] + 30.0)
    rows = (run.t >= window[0]) & (run.t <= window[1])
    plan_rows = (schedule.t >= window[0]) & (schedule.t <= window[1])
    colour = _hex(colours[robot - 1])
    for ax, span in ((near, 5.0), (wide, 250.0)):
        ax.plot(schedule.nozzle_x[plan_rows], schedule.nozzle_y[plan_rows], color="black", lw=1.0, label="planned nozzle")
        ax.plot(run.nozzle_x[rows], run.nozzle_y[rows], color=colour, lw=1.0, ls="--", label="simulated nozzle")
        if span > 50:
            ax.plot(schedule.x[plan_rows], schedule.y[plan_rows], color="grey", lw=0.8, label="planned base")
            ax.plot(run.x[rows], run.y[rows], color=colour, lw=0.8, ls=":", label="simulated base")
        ax.plot([worst["x"]], [worst["y"]], "x", color="red")
        _floor_axes(ax)
        ax.set_xlim(worst["x"] - span, worst["x"] + span)
        ax.set_ylim(worst["y"] - span, worst["y"] + span)
    near.set_title(f"worst: {worst['deviation']:.2f} mm, robot {robot}, layer {worst['layer']}, t = {worst['t']:.0f} s",
                   fontsize=9)
    wide.set_title(f"{title}: 60 s around it", fontsize=9)
    figure.tight_layout()
    return png(figure)
