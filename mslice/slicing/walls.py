"""Walls: the nozzle centre-lines of every layer, as closed, oriented, seamed loops.

For every island of a layer, wall 0 runs half a bead inside the outline and
each further wall one bead further in, as long as there is room. Loops along
an island's outside run counter-clockwise, loops along a hole clockwise, so
the solid is always on the nozzle's left. Each loop starts and ends at its
seam. Parts of the outline narrower than one bead get no wall and a warning.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon

from ..constants import AREA_FLOOR, DIVISOR_FLOOR, SAME_POINT
from ..geometry import closed, cumulative, point_at, ring_length, signed_area, vertex_turns
from ..pool import pieces, stream_in_order
from .layers import Layer, SliceWarning

MITRE_LIMIT = 4.0
"""Inset corners are kept sharp up to this ratio of mitre length to offset distance."""

CORNER_ANGLE = np.radians(30.0)
"""A vertex turning by more than this is a corner where an aligned seam may hide."""

MIDDLE_WEIGHT = 1e-6
"""Of equally rear-most corners the seam takes the one nearest the middle in x: mm of rear given up per mm nearer,
small enough never to outweigh a real difference in y."""


@dataclass(frozen=True, eq=False)
class Loop:
    """One closed wall loop: the nozzle centre-line, starting at its seam.

    points : (n, 2) float64, mm; the loop closes from the last point back to the first.
    wall : 0 for the outermost wall, counting inwards.
    hole : the loop runs along a hole of its island (clockwise) rather than its outside.
    """

    layer: int
    island: int
    wall: int
    hole: bool
    points: np.ndarray

    @property
    def length(self) -> float:
        return ring_length(self.points)

    @property
    def seam(self) -> np.ndarray:
        return self.points[0]


@dataclass(frozen=True, eq=False)
class LayerWalls:
    """A layer with its loops in print order."""

    layer: Layer
    loops: tuple[Loop, ...]

    @property
    def length(self) -> float:
        return sum(loop.length for loop in self.loops)


def plan_walls(
    layers: Sequence[Layer],
    *,
    bead_width: float,
    walls: int,
    seam: str = "aligned",
    seam_seed: int = 0,
    seam_stagger: float = 0.0,
    progress: Callable[[int, int], None] | None = None,
    jobs: int = 1,
) -> tuple[tuple[LayerWalls, ...], tuple[SliceWarning, ...]]:
    """Walls of every layer, seams placed, loops in print order; and the warnings. The layers' rings are made on up
    to ``jobs`` processes (each layer's alone); the seams then follow one another up the part."""
    planned, warnings = [], []
    previous_seams: list[tuple[int, bool, np.ndarray]] = []
    position = np.zeros(2)

    def inset(piece: range) -> list:
        return [wall_rings(layers[k], bead_width=bead_width, walls=walls) for k in piece]

    every = []
    for found in stream_in_order(inset, pieces(len(layers), jobs), jobs):
        every += found
        if progress is not None:
            progress(len(every), len(layers))
    for layer, (rings, layer_warnings) in zip(layers, every):
        warnings.extend(layer_warnings)
        if not rings and not layer.outline.is_empty:
            x, y = layer.outline.representative_point().coords[0]
            warnings.append(SliceWarning(layer.index, x, y, "no wall fits in this layer: nothing printed"))
        loops, seams = [], []
        for island, wall, hole, ring in _print_order(rings, position):
            base = _seam_base(seam, ring, wall, hole, layer.index, len(loops), seam_seed, previous_seams, position)
            points = start_at(ring, base, wall * seam_stagger)
            loops.append(Loop(layer=layer.index, island=island, wall=wall, hole=hole, points=points))
            seams.append((wall, hole, base))
            position = points[0]
        previous_seams = seams
        planned.append(LayerWalls(layer=layer, loops=tuple(loops)))
    return tuple(planned), tuple(warnings)


def wall_rings(layer: Layer, *, bead_width: float, walls: int) -> tuple[list[tuple[int, int, bool, np.ndarray]], list[SliceWarning]]:
    """Unseamed wall rings of one layer as (island, wall, hole, points), and thin-feature warnings."""
    rings, warnings = [], []
    for island, outline in enumerate(layer.outline.geoms):
        region = _inset(outline, 0.5 * bead_width)
        warnings.extend(_thin_features(layer.index, outline, region, bead_width))
        for wall in range(walls):
            if region.is_empty:
                break
            for polygon in _polygons(region):
                rings.append((island, wall, False, _ring(polygon.exterior, ccw=True)))
                rings.extend((island, wall, True, _ring(interior, ccw=False)) for interior in polygon.interiors)
            region = _inset(region, bead_width)
    return rings, warnings


def _inset(shape, distance: float):
    return shapely.buffer(shape, -distance, join_style="mitre", mitre_limit=MITRE_LIMIT)


def _polygons(region) -> Iterable[Polygon]:
    """The pieces of an inset region with real area, in a fixed order."""
    pieces = [g for g in getattr(region, "geoms", [region]) if isinstance(g, Polygon) and not g.is_empty]
    return sorted((p for p in pieces if p.area > AREA_FLOOR), key=lambda p: (round(p.bounds[1], 6), round(p.bounds[0], 6)))


def _ring(ring, *, ccw: bool) -> np.ndarray:
    points = np.asarray(ring.coords, dtype=np.float64)[:-1]
    if (signed_area(points) > 0) != ccw:
        points = points[::-1]
    return _drop_duplicates(points)


def _drop_duplicates(points: np.ndarray) -> np.ndarray:
    step = np.linalg.norm(points - np.roll(points, 1, axis=0), axis=1)
    return points[step > SAME_POINT] if (step <= SAME_POINT).any() else points


def _thin_features(layer: int, outline: Polygon, region, bead_width: float) -> list[SliceWarning]:
    """Parts of the outline that no bead of wall 0 covers: narrower than one bead."""
    covered = shapely.buffer(region, 0.5 * bead_width, join_style="mitre", mitre_limit=MITRE_LIMIT)
    threshold = 0.25 * bead_width**2
    if outline.area - covered.area < threshold:
        return []
    missed = shapely.difference(outline, covered)
    warnings = []
    for piece in getattr(missed, "geoms", [missed]):
        if piece.is_empty or piece.area < threshold:
            continue
        # Width of the rectangle with the same area and perimeter.
        width = 0.25 * (piece.length - np.sqrt(max(piece.length**2 - 16.0 * piece.area, 0.0)))
        x, y = piece.representative_point().coords[0]
        warnings.append(
            SliceWarning(layer, x, y, f"a feature about {width:.2f} mm wide, narrower than one bead ({bead_width:g} mm): not printed")
        )
    return warnings


def _print_order(rings, position: np.ndarray):
    """Islands nearest-first from ``position``; in each, inner walls before outer, nearest-first."""
    by_island: dict[int, list] = {}
    for island, wall, hole, points in rings:
        by_island.setdefault(island, []).append((island, wall, hole, points))
    remaining = dict(by_island)
    here = position
    while remaining:
        island = min(remaining, key=lambda i: (_distance_to(remaining[i], here), i))
        group = remaining.pop(island)
        for wall in sorted({w for _, w, _, _ in group}, reverse=True):
            todo = [r for r in group if r[1] == wall]
            while todo:
                best = min(range(len(todo)), key=lambda j: float(np.min(np.linalg.norm(todo[j][3] - here, axis=1))))
                ring = todo.pop(best)
                yield ring
                here = ring[3][0]


def _distance_to(group, point: np.ndarray) -> float:
    return min(float(np.min(np.linalg.norm(points - point, axis=1))) for _, _, _, points in group)


def _seam_base(mode, ring, wall, hole, layer, serial, seed, previous, position) -> np.ndarray:
    """The point a loop's seam is placed from, before staggering; on the ring."""
    if mode == "nearest":
        return _project(ring, position)[0]
    if mode == "random":
        rng = np.random.default_rng([seed, layer, serial])
        return point_at(ring, rng.uniform(0.0, cumulative(ring)[-1]))[0]
    if mode == "rear":
        return _rear(ring)
    if mode == "aligned":
        same = [p for w, h, p in previous if w == wall and h == hole]
        if same:
            target = min(same, key=lambda p: float(np.min(np.linalg.norm(ring - p, axis=1))))
            return _project(ring, target)[0]
        return best_corner(ring) if serial == 0 else _nearest_corner(ring, position)
    raise ValueError(f"unknown seam mode {mode!r}")


def _rear(ring: np.ndarray) -> np.ndarray:
    """The point of the ring nearest a point far behind it (large y), above the ring's middle in x."""
    span = float(np.ptp(ring, axis=0).max()) or 1.0
    behind = np.array([0.5 * (ring[:, 0].min() + ring[:, 0].max()), ring[:, 1].max() + 100.0 * span])
    return _project(ring, behind)[0]


def best_corner(ring: np.ndarray) -> np.ndarray:
    """Sharpest concave corner (solid on the left, so a right turn), else sharpest convex, else rear; of equally
    sharp corners the rear-most. A point fixed by the ring's shape alone."""
    turn = np.round(vertex_turns(ring), 6)
    for score in (-turn, turn):
        if score.max() > CORNER_ANGLE:
            corners = ring[score == score.max()]
            return corners[int(np.argmax(corners[:, 1] - MIDDLE_WEIGHT * np.abs(corners[:, 0] - corners[:, 0].mean())))]
    return _rear(ring)


def _nearest_corner(ring: np.ndarray, near: np.ndarray) -> np.ndarray:
    """The corner of the ring nearest ``near`` (where the nozzle is), else the best corner: a later loop of a layer
    starts where the last one ended, as near as a corner allows, so that the base travels little between them."""
    corners = ring[np.abs(np.round(vertex_turns(ring), 6)) > CORNER_ANGLE]
    if len(corners) == 0:
        return best_corner(ring)
    return corners[int(np.argmin(np.round(np.linalg.norm(corners - near, axis=1), 6)))]


def _project(ring: np.ndarray, point: np.ndarray, along: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Closest point of the closed ring to ``point``, and its arc length from the first vertex (``along``: the
    ring's :func:`cumulative` lengths, if known)."""
    a = ring
    ab = np.concatenate([ring[1:], ring[:1]]) - a
    denom = np.maximum(np.einsum("ij,ij->i", ab, ab), DIVISOR_FLOOR)
    t = np.clip(np.einsum("ij,ij->i", point - a, ab) / denom, 0.0, 1.0)
    closest = a + t[:, None] * ab
    i = int(np.argmin(np.linalg.norm(closest - point, axis=1)))
    along = cumulative(ring) if along is None else along
    return closest[i], float(along[i] + t[i] * np.sqrt(denom[i]))


def start_at(ring: np.ndarray, base: np.ndarray, advance: float) -> np.ndarray:
    """The ring re-started at the point ``advance`` mm along it from ``base`` (inserted if between vertices)."""
    along = cumulative(ring)
    s = (_project(ring, base, along)[1] + advance) % along[-1]
    i = int(np.searchsorted(along, s, side="right") - 1)
    i = min(i, len(ring) - 1)
    pts = closed(ring)
    seam = np.array([np.interp(s, along, pts[:, 0]), np.interp(s, along, pts[:, 1])])
    if np.linalg.norm(seam - ring[i]) <= SAME_POINT:
        return np.roll(ring, -i, axis=0)
    nxt = (i + 1) % len(ring)
    if np.linalg.norm(seam - ring[nxt]) <= SAME_POINT:
        return np.roll(ring, -nxt, axis=0)
    return np.vstack([seam, np.roll(ring, -(i + 1), axis=0)])

