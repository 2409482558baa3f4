"""The wall as deposited: beads laid along a nozzle path, and the wall's thickness measured across it.

A bead's cross-section holds the material fed per mm of path: where the
nozzle runs slower than planned while the extruder keeps to the schedule the
bead widens, where it runs faster it thins (the profile's bead shape, a
rectangle with round sides, of the layer's height). Thickness is measured
as a caliper would: across the wall, from the outermost to the innermost
edge of the beads crossing a line normal to the designed outer wall, at
stations every few millimetres along it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import shapely

from ..constants import SAME_POINT, SINGULAR, SPAN_FLOOR
from ..geometry import cumulative, point_at
from ..slicing.bead import filament_area
from ..slicing.walls import LayerWalls

STATION_SPACING = 5.0
"""mm. Distance along the outer wall between two thickness stations."""

JUNCTION_SPACING = 0.5
"""mm. Distance along the wall between the stations that measure a junction's overlap or gap."""

JUNCTION_SPAN = 25.0
"""mm. How far either side of a junction its stations reach."""

WIDEST_BEAD = 4.0
"""Widest bead, in bead widths: where the nozzle all but stops while feeding, the material piles up in a blob
rather than spreading without end."""

STEEPEST = 0.5
"""The sine of the shallowest angle at which a bead is taken to cross a station's line (a bead running along the
line would otherwise count as infinitely wide across it)."""

GAP = 0.1
"""mm. The narrowest gap between beads reported as one: narrower, the beads bond across it as they are squashed."""

STRAIGHT_WALL = 0.05
"""Share of the design thickness within which the plan's own beads must make the wall at a station for it to be
measured: corners, tips and joins, where the line crosses other walls, are left out, as a caliper could not be put
there either."""


@dataclass(frozen=True, eq=False)
class Beads:
    """Straight pieces of bead: start and end (n, 2), width (n,) mm, layer (n,), robot (n,: its number, as job.json's
    junctions name it)."""

    start: np.ndarray
    end: np.ndarray
    width: np.ndarray
    layer: np.ndarray
    robot: np.ndarray

    def where(self, keep: np.ndarray) -> "Beads":
        return Beads(self.start[keep], self.end[keep], self.width[keep], self.layer[keep], self.robot[keep])


def join(parts: Sequence[Beads]) -> Beads:
    """All the pieces of several runs together."""
    return Beads(*(np.concatenate([getattr(p, name) for p in parts]) for name in ("start", "end", "width", "layer",
                                                                                  "robot")))


def bead_width_for(area: np.ndarray, height: np.ndarray) -> np.ndarray:
    """The width (mm) of beads of cross-section ``area`` (mm^2) and ``height`` (mm): the inverse of
    :func:`mslice.slicing.bead.bead_area`, down to a round bead of that area where it is too thin for its height."""
    flat = (area - math.pi * height * height / 4.0) / height + height
    return np.where(flat >= height, flat, np.sqrt(np.maximum(area, 0.0) * 4.0 / math.pi))


def lay_beads(number: int, t: np.ndarray, x: np.ndarray, y: np.ndarray, feed: np.ndarray, extruding: np.ndarray,
              layer: np.ndarray, heights: dict[int, float], filament_diameter: float, bead_width: float,
              nozzle_diameter: float) -> Beads:
    """The beads a nozzle lays moving through (x, y) at times t while the extruder feeds ``feed`` (mm/s of
    filament): one piece between every two rows that both extrude on the same layer. Each piece holds the material
    fed over the ``nozzle_diameter`` of path around it (the nozzle's face spreads it that far)."""
    keep = (extruding[:-1] == 1) & (extruding[1:] == 1) & (layer[:-1] == layer[1:]) & (layer[:-1] >= 0)
    index = np.flatnonzero(keep)
    start = np.column_stack([x[index], y[index]])
    end = np.column_stack([x[index + 1], y[index + 1]])
    length = np.linalg.norm(end - start, axis=1)
    volume = 0.5 * (feed[index] + feed[index + 1]) * (t[index + 1] - t[index]) * filament_area(filament_diameter)
    # Distance and material along the path, run by run (a run: pieces that follow on without a break).
    run = np.cumsum(np.concatenate([[1], (index[1:] != index[:-1] + 1).astype(np.int64)])) if len(index) else index
    along = np.concatenate([[0.0], np.cumsum(length)])
    fed = np.concatenate([[0.0], np.cumsum(volume)])
    first = np.concatenate([[0], np.flatnonzero(np.diff(run)) + 1]) if len(index) else index
    last = np.concatenate([first[1:], [len(index)]]) if len(index) else index
    which = np.repeat(np.arange(len(first)), last - first)
    low = np.maximum(along[:-1] + 0.5 * length - 0.5 * nozzle_diameter, along[first][which])
    high = np.minimum(along[:-1] + 0.5 * length + 0.5 * nozzle_diameter, along[last][which])
    span = high - low
    with np.errstate(divide="ignore", invalid="ignore"):
        area = np.where(span > 0, (np.interp(high, along, fed) - np.interp(low, along, fed)) / span, np.inf)
    # Each layer's height by index; a layer the walls do not hold takes the table's last entry, 0.
    table = np.zeros(max(heights, default=-1) + 2)
    table[list(heights)] = list(heights.values())
    known = layer[index]
    height = table[np.where(known < len(table) - 1, known, len(table) - 1)]
    width = np.minimum(np.nan_to_num(bead_width_for(area, np.maximum(height, SAME_POINT)), nan=0.0, posinf=np.inf),
                       WIDEST_BEAD * bead_width)
    return Beads(start, end, width, layer[index].astype(np.int64), np.full(len(index), number, dtype=np.int64))


@dataclass(frozen=True, eq=False)
class Stations:
    """Lines across the wall: each from ``start`` along the unit ``normal`` (into the material) for ``length`` mm,
    the designed outer edge at ``edge`` mm from its start; with its layer, the design thickness, and its distance
    along its loop."""

    start: np.ndarray
    normal: np.ndarray
    length: np.ndarray
    edge: np.ndarray
    layer: np.ndarray
    design: np.ndarray
    along: np.ndarray


def stations(lw: LayerWalls, bead_width: float, spacing: float, walls: int, span: tuple[float, float] | None = None,
             near: np.ndarray | None = None) -> Stations:
    """Stations every ``spacing`` mm along the outermost loop of every wall of a layer (an island's outside and
    each of its holes), across the whole wall: its design thickness is the part's material across the line, up to
    ``walls`` beads. Given ``near`` (x, y): on the loop nearest it, across its bead alone, within ``span``
    (before, after) mm along the loop of its nearest point."""
    if near is None:
        chosen = [loop for loop in lw.loops if loop.wall == 0]
    else:
        chosen = [min(lw.loops, key=lambda lp: shapely.distance(shapely.LinearRing(lp.points), shapely.Point(near)))]
    parts = []
    back = 1.5 * bead_width
    for loop in chosen:
        along = cumulative(loop.points)
        total = along[-1]
        if near is None:
            s = np.arange(0.0, total, spacing)
        else:
            centre = shapely.LinearRing(loop.points).project(shapely.Point(near))
            s = centre + np.arange(-span[0], span[1] + SAME_POINT, spacing)
        here = point_at(loop.points, s)
        tangent = point_at(loop.points, s + 0.5) - point_at(loop.points, s - 0.5)
        tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), SPAN_FLOOR)
        normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
        edge = here - 0.5 * bead_width * normal
        if near is None:
            probe = shapely.linestrings(np.stack([edge, edge + walls * bead_width * normal], axis=1))
            design = shapely.length(shapely.intersection(probe, lw.layer.outline))
        else:
            design = np.full(len(s), bead_width)
        parts.append((here - back * normal, normal, np.full(len(s), back + walls * bead_width + bead_width),
                      np.full(len(s), back - 0.5 * bead_width), np.full(len(s), lw.layer.index), design,
                      np.mod(s, total)))
    if not parts:
        return Stations(*(np.zeros((0, 2)) if k < 2 else np.zeros(0) for k in range(7)))
    return Stations(*(np.concatenate([p[k] for p in parts]) for k in range(7)))


def crossings(st: Stations, beads: Beads) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where beads of the same layer cross the stations' lines: station index, robot, and the near and far edge
    (mm along the line) of the bead there."""
    if len(st.start) == 0 or len(beads.start) == 0:
        empty = np.zeros(0)
        return empty.astype(np.int64), empty.astype(np.int64), empty, empty
    lines = shapely.linestrings(np.stack([st.start, st.start + st.normal * st.length[:, None]], axis=1))
    tree = shapely.STRtree(shapely.linestrings(np.stack([beads.start, beads.end], axis=1)))
    station, bead = tree.query(lines, predicate="intersects")
    same = beads.layer[bead] == st.layer[station]
    station, bead = station[same], bead[same]
    p, r = st.start[station], st.normal[station]
    a, b = beads.start[bead], beads.end[bead]
    d = b - a
    cross = r[:, 0] * d[:, 1] - r[:, 1] * d[:, 0]
    safe = np.where(np.abs(cross) > SINGULAR, cross, SINGULAR)
    offset = a - p
    along = (offset[:, 0] * d[:, 1] - offset[:, 1] * d[:, 0]) / safe
    length = np.maximum(np.linalg.norm(d, axis=1), SPAN_FLOOR)
    sine = np.maximum(np.abs(cross) / length, STEEPEST)
    half = 0.5 * beads.width[bead] / sine
    return station, beads.robot[bead], along - half, along + half


def thickness(st: Stations, beads: Beads) -> tuple[np.ndarray, np.ndarray]:
    """The wall's thickness (mm) at every station, outermost to innermost bead edge (0 where no bead crosses), and
    whether the beads leave a gap wider than GAP inside it there."""
    station, _, low, high = crossings(st, beads)
    out = np.zeros(len(st.start))
    gaps = np.zeros(len(st.start), dtype=bool)
    if len(station) == 0:
        return out, gaps
    order = np.lexsort((low, station))
    station, low, high = station[order], low[order], high[order]
    first = np.flatnonzero(np.concatenate([[True], station[1:] != station[:-1]]))
    least = np.minimum.reduceat(low, first)
    most = np.maximum.reduceat(high, first)
    out[station[first]] = most - least
    # Within a station (sorted by near edge) a bead starting beyond every earlier bead's far edge leaves a gap.
    lifted = high + station * 1e6
    reach = np.maximum.accumulate(lifted) - station * 1e6
    opens = np.concatenate([[False], (low[1:] > reach[:-1] + GAP) & (station[1:] == station[:-1])])
    gaps[station[opens]] = True
    return out, gaps


def layer_heights(walls: Sequence[LayerWalls]) -> dict[int, float]:
    """Each layer's height (mm), by index."""
    return {lw.layer.index: lw.layer.height for lw in walls}


def wall_report(walls: Sequence[LayerWalls], planned: Beads, laid: Beads, bead_width: float, wall_count: int,
                near=None) -> dict:
    """The wall thickness table: design, and the plan's and the simulation's mean, max, min and standard deviation
    over the stations where the plan lays the designed wall; with the stations measured and left out, and those
    where the simulated beads leave a gap or no wall. Given ``near`` (a shapely geometry: the band round the seams
    between projectors), the simulation's table also for the stations in it and for those elsewhere."""
    parts = [stations(lw, bead_width, STATION_SPACING, wall_count) for lw in walls]
    parts = [p for p in parts if len(p.start)]
    if not parts:
        return {"stations": 0}
    st = Stations(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("start", "normal", "length", "edge",
                                                                             "layer", "design", "along")))
    plan, _ = thickness(st, planned)
    sim, gaps = thickness(st, laid)
    measured = (st.design > 0) & (np.abs(plan - st.design) <= STRAIGHT_WALL * st.design)
    design = float(np.median(st.design[measured])) if measured.any() else 0.0

    def table(values: np.ndarray, rows: np.ndarray = measured) -> dict:
        values = values[rows]
        if len(values) == 0:
            return {"mean": 0.0, "max": 0.0, "min": 0.0, "std": 0.0}
        return {"mean": round(float(values.mean()), 4), "max": round(float(values.max()), 4),
                "min": round(float(values.min()), 4), "std": round(float(values.std()), 4)}

    ratio = sim[measured] / st.design[measured]
    report = {"design": design, "plan": table(plan), "simulated": table(sim), "stations": int(measured.sum()),
              "left_out": int((~measured).sum()),
              "mean_over_design": round(float(ratio.mean()), 4) if len(ratio) else 0.0,
              "gaps": int((gaps & measured).sum()), "no_wall": int(((sim == 0) & measured).sum())}
    if near is not None:
        inside = shapely.contains_xy(near, st.start[:, 0], st.start[:, 1])
        for name, rows in (("near_seams", inside), ("elsewhere", ~inside)):
            report[name] = {**table(sim, measured & rows), "stations": int((measured & rows).sum())}
    return report


def junction_report(junctions: Sequence[dict], walls: Sequence[LayerWalls], planned: Beads, laid: Beads,
                    bead_width: float) -> list[dict]:
    """For each junction (job.json's ``plan.junctions``): wall printed by both robots (overlap) and by neither (gap),
    in mm along the wall, as planned and as simulated."""
    by_layer = {lw.layer.index: lw for lw in walls}
    reach = JUNCTION_SPAN + 4 * bead_width
    near = {}
    for name, beads in (("plan", planned), ("simulated", laid)):
        order = np.argsort(beads.layer, kind="stable")
        bounds = np.searchsorted(beads.layer[order], [j["layer"] for j in junctions] + [j["layer"] + 1 for j in junctions])
        for k, j in enumerate(junctions):
            rows = order[bounds[k]:bounds[k + len(junctions)]]
            at = np.asarray(j["at"], dtype=np.float64)
            close = (np.linalg.norm(beads.start[rows] - at, axis=1) < reach) | (
                np.linalg.norm(beads.end[rows] - at, axis=1) < reach)
            near[name, k] = beads.where(rows[close])
    out = []
    for k, j in enumerate(junctions):
        lw = by_layer.get(j["layer"])
        if lw is None:
            continue
        st = stations(lw, bead_width, JUNCTION_SPACING, 1, (JUNCTION_SPAN, JUNCTION_SPAN), np.array(j["at"], float))
        entry = {"layer": j["layer"], "at": j["at"], "robots": j["robots"], "design_overlap": j["overlap"]}
        for name in ("plan", "simulated"):
            station, robot, low, high = crossings(st, near[name, k])
            # The bead that lays most of the junction's bead there: a neighbouring wall's brushes its edge.
            edge, design = st.edge[station], st.design[station]
            inside = np.minimum(high, edge + design) - np.maximum(low, edge) > 0.5 * design
            covered = np.zeros((len(st.start), 2), dtype=bool)
            for column, r in enumerate(j["robots"]):
                covered[station[inside & (robot == r)], column] = True
            entry[name] = {"overlap": round(float(covered.all(axis=1).sum() * JUNCTION_SPACING), 3),
                           "gap": round(float((~covered.any(axis=1)).sum() * JUNCTION_SPACING), 3)}
        out.append(entry)
    return out
