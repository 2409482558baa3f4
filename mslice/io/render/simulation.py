"""The simulation's pictures: the nozzle's deviation and the base's error over the print, the worst layer's
simulated walls, and the simulated paths over the planned ones around the worst deviation."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from matplotlib.collections import LineCollection

from ...motion.timing import Trajectory
from ...robot.identity import RobotId
from ...sim.metrics import planned_base
from ...sim.simulate import Simulation
from ...slicing.walls import LayerWalls
from .preview import draw_outline, floor_axes, hex_colour, new_figure, png


def worst_deviation(sim: Simulation) -> dict | None:
    """The largest deviation of any robot (its time, layer and place, and the robot)."""
    found = [dict(w, robot=r["robot"]) for r in sim.report["robots"] for w in r["nozzle_deviation"]["worst"][:1]]
    return max(found, key=lambda w: w["deviation"]) if found else None


def error_picture(sim: Simulation, schedules: Sequence[Trajectory], title: str, colours) -> bytes:
    """Per robot over the print: the nozzle's deviation from the wall while extruding, and the base's distance from
    where the plan puts it, with tracking losses marked."""
    figure = new_figure(11.0, 6.5)
    top = figure.add_subplot(2, 1, 1)
    bottom = figure.add_subplot(2, 1, 2, sharex=top)
    hours = max((r.t[-1] for r in sim.runs if len(r.t)), default=0.0) > 2 * 3600
    scale, unit = (3600.0, "h") if hours else (1.0, "s")
    for run, schedule, deviation, colour, entry in zip(sim.runs, schedules, sim.deviations, colours,
                                                       sim.report["robots"]):
        step = max(len(run.t) // 20000, 1)
        base = np.linalg.norm(np.column_stack([run.x, run.y]) - planned_base(run, schedule), axis=1)
        top.plot(run.t[::step] / scale, deviation[::step], color=hex_colour(colour), lw=0.6, label=run.robot.name)
        bottom.plot(run.t[::step] / scale, base[::step], color=hex_colour(colour), lw=0.6)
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
    figure = new_figure()
    ax = figure.add_subplot()
    lw = next((w for w in walls if w.layer.index == layer), None)
    if lw is not None:
        draw_outline(ax, lw)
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
    floor_axes(ax)
    ax.set_title(f"{title}: layer {layer}, simulated nozzle paths coloured by deviation")
    return png(figure)


def worst_picture(sim: Simulation, schedules: Sequence[Trajectory], worst: dict, title: str, colours) -> bytes:
    """The simulated nozzle and base paths over the planned ones, around the worst deviation of the print."""
    figure = new_figure(11.0, 5.5)
    near, wide = figure.add_subplot(1, 2, 1), figure.add_subplot(1, 2, 2)
    robot = RobotId.numbered(worst["robot"])
    run, schedule = sim.runs[robot], schedules[robot]
    window = (worst["t"] - 30.0, worst["t"] + 30.0)
    rows = (run.t >= window[0]) & (run.t <= window[1])
    plan_rows = (schedule.t >= window[0]) & (schedule.t <= window[1])
    colour = hex_colour(colours[robot])
    for ax, span in ((near, 5.0), (wide, 250.0)):
        ax.plot(schedule.nozzle_x[plan_rows], schedule.nozzle_y[plan_rows], color="black", lw=1.0, label="planned nozzle")
        ax.plot(run.nozzle_x[rows], run.nozzle_y[rows], color=colour, lw=1.0, ls="--", label="simulated nozzle")
        if span > 50:
            ax.plot(schedule.x[plan_rows], schedule.y[plan_rows], color="grey", lw=0.8, label="planned base")
            ax.plot(run.x[rows], run.y[rows], color=colour, lw=0.8, ls=":", label="simulated base")
        ax.plot([worst["x"]], [worst["y"]], "x", color="red")
        floor_axes(ax)
        ax.set_xlim(worst["x"] - span, worst["x"] + span)
        ax.set_ylim(worst["y"] - span, worst["y"] + span)
    near.set_title(f"worst: {worst['deviation']:.2f} mm, {robot.name}, layer {worst['layer']}, t = {worst['t']:.0f} s",
                   fontsize=9)
    wide.set_title(f"{title}: 60 s around it", fontsize=9)
    figure.tight_layout()
    return png(figure)
