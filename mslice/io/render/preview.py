"""Preview pictures of sliced walls, as PNG bytes.

- ``top_view``: all layers from above, coloured by height.
- ``angle_view``: all layers seen obliquely, so the stack of walls shows.
- ``layer_view``: one layer in detail: outline, loops coloured by wall, their
  directions and seams.
- ``robot_layer_view``, ``robot_timeline``: one robot's paths in a layer, and
  its speeds, arm angle and feed over that layer.
- ``fleet_layer_view``, ``fleet_timeline``, ``separation_view``: a layer
  coloured by robot with its junctions, what every robot does over the print,
  and the gap between every pair of robots against the safety distance.
"""

from __future__ import annotations

import io
from typing import Sequence

import numpy as np
import shapely
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import PathPatch
from matplotlib.path import Path as MplPath

from ...geometry import closed
from ...motion.move import MoveKind
from ...robot.identity import RobotId, fleet
from ...slicing.walls import LayerWalls

WALL_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")


def new_figure(width_in: float = 10.0, height_in: float = 7.5) -> Figure:
    """A figure of this size (inches) drawn by Agg, off any screen: every picture of mslice starts as one."""
    figure = Figure(figsize=(width_in, height_in), dpi=100)
    FigureCanvasAgg(figure)
    return figure


def png(figure: Figure) -> bytes:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", metadata={"Software": "mslice"})
    return buffer.getvalue()


def _by_height(figure, ax, segments, heights, width: float) -> None:
    """Draw ``segments`` coloured by the height of their layer's top, with the colour bar."""
    if segments:
        lines = LineCollection(segments, array=np.asarray(heights), cmap="viridis", linewidths=width)
        ax.add_collection(lines)
        figure.colorbar(lines, ax=ax, label="layer top z (mm)")
        ax.autoscale()


def top_view(walls: Sequence[LayerWalls], title: str) -> bytes:
    """All wall loops from above, coloured by layer height."""
    figure = new_figure()
    ax = figure.add_subplot()
    segments, heights = [], []
    for lw in walls:
        for loop in lw.loops:
            segments.append(closed(loop.points))
            heights.append(lw.layer.z)
    _by_height(figure, ax, segments, heights, 0.6)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(f"{title}: {len(walls)} layers from above")
    ax.grid(True, linewidth=0.3)
    return png(figure)


def angle_view(walls: Sequence[LayerWalls], title: str, azimuth: float = np.radians(-50), elevation: float = np.radians(30)) -> bytes:
    """All wall loops seen from ``azimuth`` and ``elevation`` (rad), orthographic, z stretched to show the layers."""
    figure = new_figure()
    ax = figure.add_subplot()
    segments, heights = [], []
    xy = [loop.points for lw in walls for loop in lw.loops]
    span = np.ptp(np.vstack(xy), axis=0).max() if xy else 1.0
    top = max((lw.layer.z for lw in walls), default=1.0)
    stretch = max(1.0, 0.25 * span / top)
    ca, sa, se, ce = np.cos(azimuth), np.sin(azimuth), np.sin(elevation), np.cos(elevation)
    for lw in walls:
        z = lw.layer.z * stretch
        for loop in lw.loops:
            p = closed(loop.points)
            u = p[:, 0] * ca - p[:, 1] * sa
            depth = p[:, 0] * sa + p[:, 1] * ca
            v = depth * se + z * ce
            segments.append(np.column_stack([u, v]))
            heights.append(lw.layer.z)
    _by_height(figure, ax, segments, heights, 0.5)
    ax.set_aspect("equal")
    ax.set_axis_off()
    note = f", z drawn x{stretch:.1f}" if stretch > 1.0 else ""
    ax.set_title(f"{title}: {len(walls)} layers at an angle{note}")
    return png(figure)


def layer_view(lw: LayerWalls, bead_width: float, title: str) -> bytes:
    """One layer: the whole layer, and a close-up of the first seam with the beads drawn to width."""
    figure = new_figure(10.0, 11.0)
    whole, close = figure.add_subplot(2, 1, 1), figure.add_subplot(2, 1, 2)
    for ax in (whole, close):
        draw_outline(ax, lw)
        ax.set_aspect("equal")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.grid(True, linewidth=0.3)
    seams = np.asarray([loop.seam for loop in lw.loops]) if lw.loops else np.empty((0, 2))
    for loop in lw.loops:
        colour = WALL_COLOURS[loop.wall % len(WALL_COLOURS)]
        p = closed(loop.points)
        whole.plot(p[:, 0], p[:, 1], color=colour, linewidth=1.0)
        bead = shapely.buffer(shapely.linearrings(loop.points), 0.5 * bead_width)
        _draw_polygons(close, bead, facecolor=colour, alpha=0.35, edgecolor="none")
        close.plot(p[:, 0], p[:, 1], color=colour, linewidth=1.0)
        step = np.diff(p, axis=0)
        longest = int(np.argmax(np.linalg.norm(step, axis=1)))
        mid = p[longest] + 0.5 * step[longest]
        for ax in (whole, close):
            ax.annotate("", xy=mid + 0.01 * step[longest], xytext=mid, arrowprops={"arrowstyle": "->", "color": colour})
    for wall in sorted({l.wall for l in lw.loops}):
        whole.plot([], [], color=WALL_COLOURS[wall % len(WALL_COLOURS)], label=f"wall {wall}")
    for ax in (whole, close):
        if len(seams):
            ax.plot(seams[:, 0], seams[:, 1], "o", color="black", markersize=4, label="seam" if ax is whole else None)
        ax.autoscale()
    if lw.loops:
        whole.legend(loc="upper right", fontsize="small")
    whole.set_title(f"{title}: layer {lw.layer.index} at z = {lw.layer.z:.2f} mm, {len(lw.loops)} loops")
    if len(seams):
        half = 12.0 * bead_width
        cx, cy = seams[0]
        close.set_xlim(cx - 1.5 * half, cx + 1.5 * half)
        close.set_ylim(cy - half, cy + half)
    close.set_title(f"close-up at the first seam: beads {bead_width:g} mm wide")
    return png(figure)


def floor_axes(ax) -> None:
    """Floor millimetres, equal scale, a light grid and the legend."""
    ax.set_aspect("equal")
    ax.autoscale()
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.grid(True, linewidth=0.3)
    ax.legend(loc="upper right", fontsize="small")


def draw_outline(ax, lw: LayerWalls) -> None:
    """A layer's outline as grey islands under what is drawn over it."""
    _draw_polygons(ax, lw.layer.outline, facecolor="#dddddd", edgecolor="#555555", linewidth=0.8)


def _draw_polygons(ax, shape, **style) -> None:
    for polygon in getattr(shape, "geoms", [shape]):
        if polygon.is_empty:
            continue
        rings = [np.asarray(polygon.exterior.coords)] + [np.asarray(h.coords) for h in polygon.interiors]
        codes = np.concatenate([[MplPath.MOVETO] + [MplPath.LINETO] * (len(r) - 2) + [MplPath.CLOSEPOLY] for r in rings])
        ax.add_patch(PathPatch(MplPath(np.vstack(rings), codes), **style))


def robot_layer_view(traj, lw: LayerWalls, robot: RobotId, title: str) -> bytes:
    """One layer of one robot: nozzle path, base path, and where it pivots and arcs around corners."""
    figure = new_figure(10.0, 8.0)
    ax = figure.add_subplot()
    draw_outline(ax, lw)
    rows = np.flatnonzero(traj.layer == lw.layer.index)
    motion = traj.motion[rows]
    x, y, nx, ny = traj.x[rows], traj.y[rows], traj.nozzle_x[rows], traj.nozzle_y[rows]
    # A layer printed in pieces (edge passes) is drawn in pieces, not joined across the time between.
    apart = np.flatnonzero(np.diff(rows) > 1) + 1
    ax.plot(np.insert(x, apart, np.nan), np.insert(y, apart, np.nan), color="#ff7f0e", linewidth=0.8, label="base centre")
    printing = motion == MoveKind.PRINT
    ax.plot(np.where(printing, nx, np.nan), np.where(printing, ny, np.nan), color="#1f77b4", linewidth=1.2, label="nozzle, printing")
    sweeping = motion == MoveKind.SWEEP
    if sweeping.any():
        ax.plot(np.where(sweeping, nx, np.nan), np.where(sweeping, ny, np.nan), color="#8c564b", linewidth=1.2,
                label="nozzle, fixed-arm sweep")
    for kind, colour, marker in ((MoveKind.ARC, "#2ca02c", "."), (MoveKind.PIVOT, "#d62728", "o"),
                                 (MoveKind.OVERPRINT, "#9467bd", "s"), (MoveKind.SWEEP, "#8c564b", "D")):
        where = motion == kind
        if where.any():
            ax.plot(x[where], y[where], marker, color=colour, markersize=2 if kind == MoveKind.ARC else 4,
                    linestyle="none", label=f"base during {kind.label}")
    floor_axes(ax)
    ax.set_title(f"{title}: {robot.name}, layer {lw.layer.index} at z = {lw.layer.z:.2f} mm")
    return png(figure)


def robot_timeline(traj, layer: int, robot: RobotId, title: str) -> bytes:
    """Speed, turn rate, arm angle and filament feed over time while one robot prints one layer."""
    figure = new_figure(10.0, 9.0)
    rows = np.flatnonzero(traj.layer == layer)
    t = traj.t[rows]
    series = [
        (traj.v[rows], "base speed v (mm/s)"),
        (traj.omega[rows], "turn rate omega (rad/s)"),
        (traj.phi[rows], "arm angle phi (rad)"),
        (traj.feed[rows], "filament feed (mm/s)"),
    ]
    axes = figure.subplots(len(series), 1, sharex=True)
    for ax, (values, label) in zip(axes, series):
        ax.plot(t, values, linewidth=0.8)
        ax.set_ylabel(label, fontsize="small")
        ax.grid(True, linewidth=0.3)
    axes[-1].set_xlabel("time on the shared clock (s)")
    axes[0].set_title(f"{title}: {robot.name}, layer {layer}")
    return png(figure)


def hex_colour(rgb: tuple[int, int, int]) -> str:
    """A pattern colour (r, g, b from 0 to 255) as matplotlib takes it."""
    return "#%02x%02x%02x" % rgb


def fleet_layer_view(trajectories, lw: LayerWalls, junctions, colours, title: str) -> bytes:
    """One layer as the robots print it: each robot's nozzle path in its colour, bases faint, junctions marked."""
    figure = new_figure(10.0, 8.0)
    ax = figure.add_subplot()
    draw_outline(ax, lw)
    for robot, traj, colour in zip(fleet(len(trajectories)), trajectories, colours):
        rows = traj.layer == lw.layer.index
        printing = rows & traj.extruding.astype(bool)
        ax.plot(traj.x[rows], traj.y[rows], color=hex_colour(colour), linewidth=0.5, alpha=0.35)
        ax.plot(np.where(printing, traj.nozzle_x, np.nan), np.where(printing, traj.nozzle_y, np.nan), color=hex_colour(colour),
                linewidth=1.6, label=robot.name)
    here = [j for j in junctions if j.layer == lw.layer.index]
    if here:
        ax.plot([j.x for j in here], [j.y for j in here], "kx", markersize=8, label="junctions")
    floor_axes(ax)
    ax.set_title(f"{title}: layer {lw.layer.index} by robot (bases faint)")
    return png(figure)


MOTION_COLOURS = {MoveKind.PRINT: "#1f77b4", MoveKind.TRAVEL: "#7f7f7f", MoveKind.ARC: "#2ca02c",
                  MoveKind.PIVOT: "#d62728", MoveKind.OVERPRINT: "#9467bd", MoveKind.WAIT: "#ffbf00",
                  MoveKind.LIFT: "#17becf", MoveKind.SWEEP: "#8c564b"}


def fleet_timeline(trajectories, title: str) -> bytes:
    """What each robot does over the whole print: printing, travel, corner moves, waits, lifts."""
    figure = new_figure(12.0, 1.2 + 0.8 * len(trajectories))
    ax = figure.add_subplot()
    labelled = set()
    robots = fleet(len(trajectories))
    for robot, traj in zip(robots, trajectories):
        if len(traj.t) < 2:
            continue
        change = np.flatnonzero(np.diff(traj.motion)) + 1
        starts = np.concatenate([[0], change])
        ends = np.concatenate([change, [len(traj.t) - 1]])
        for kind in MoveKind:
            runs = [(traj.t[a] / 3600, (traj.t[b] - traj.t[a]) / 3600) for a, b in zip(starts, ends) if traj.motion[a] == kind]
            if runs:
                ax.broken_barh(runs, (robot.number - 0.4, 0.8), facecolors=MOTION_COLOURS[kind], linewidth=0,
                               label=None if kind in labelled else kind.label)
                labelled.add(kind)
    ax.legend(loc="upper center", ncol=len(labelled), fontsize="small", bbox_to_anchor=(0.5, 1.25))
    ax.set_yticks([r.number for r in robots], [r.name for r in robots])
    ax.set_xlabel("time on the shared clock (h)")
    ax.set_title(f"{title}: what each robot does", pad=40)
    figure.tight_layout()
    return png(figure)


def separation_view(pairs, safety: float, title: str) -> bytes:
    """Gap between the shapes of each pair of robots over time, against the safety distance."""
    figure = new_figure(12.0, 5.0)
    ax = figure.add_subplot()
    for (first, second), (t, gap) in pairs.items():
        ax.plot(t / 3600, gap, linewidth=0.6, label=f"robots {first.number} and {second.number}")
    ax.axhline(safety, color="#d62728", linewidth=1.0, linestyle="--", label=f"safety distance {safety:g} mm")
    ax.set_ylim(0.0, None)
    ax.set_xlabel("time on the shared clock (h)")
    ax.set_ylabel("gap between shapes (mm)")
    ax.grid(True, linewidth=0.3)
    ax.legend(loc="upper right", fontsize="small")
    ax.set_title(f"{title}: separation between robots")
    return png(figure)
