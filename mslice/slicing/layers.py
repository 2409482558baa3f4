"""Slice a solid into layers: the outline of every layer as shapely polygons with holes.

Each layer is cut at its mid-height, with manifold3d in float64; a surface
that is not closed is cut section by section (:mod:`mslice.slicing.sections`).
A face lying exactly in a cutting plane goes to the side above (PrusaSlicer
gives it to the side below); cutting at mid-heights makes that rare. The
outline is then simplified within a stated tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

from ..constants import FLOOR_GUARD
from ..errors import MsliceError
from ..geometry import signed_area
from ..pool import pieces, stream_in_order
from .mesh import Solid
from .sections import section


@dataclass(frozen=True)
class SliceWarning:
    """Something printed differently from the model, with where it happens."""

    layer: int
    x: float
    y: float
    message: str

    def __str__(self) -> str:
        return f"layer {self.layer} at ({self.x:.1f}, {self.y:.1f}) mm: {self.message}"


@dataclass(frozen=True, eq=False)
class Layer:
    """One layer: its top (the nozzle height when printing it), its height and its outline.

    ``outline`` holds the islands, each a polygon with its holes, in a fixed order.
    """

    index: int
    z: float
    height: float
    outline: MultiPolygon

    @property
    def cut(self) -> float:
        """Height at which the solid was cut for this layer."""
        return self.z - 0.5 * self.height


def layer_tops(part_height: float, layer_height: float, first_layer_height: float) -> np.ndarray:
    """Tops of the layers of a part ``part_height`` tall: (n,) float64.

    A layer is printed while its mid-height is inside the part, so the last
    layer may reach up to half a layer above the part's top.
    """
    if part_height <= 0.5 * first_layer_height:
        return np.array([first_layer_height]) if part_height > 0 else np.empty(0)
    count = 1 + int(np.floor((part_height - first_layer_height) / layer_height + 0.5 - FLOOR_GUARD))
    return first_layer_height + layer_height * np.arange(count, dtype=np.float64)


def slice_solid(
    solid: Solid,
    *,
    layer_height: float,
    first_layer_height: float,
    simplify_tolerance: float,
    gap_closing: float = 2.0,
    progress: Callable[[int, int], None] | None = None,
    jobs: int = 1,
) -> tuple[tuple[Layer, ...], tuple[SliceWarning, ...]]:
    """Cut ``solid`` into layers from the floor up (on up to ``jobs`` processes, the same layers on any number);
    and what could not be sliced as modelled, where.

    A surface that is not closed (``solid.manifold`` is None) is cut section
    by section, gaps up to ``gap_closing`` closed; layers at its top or bottom
    that hold no closed outline are left out, and a layer between with none
    refuses the part (:class:`MsliceError` naming the layer and place).
    """
    tops = layer_tops(float(solid.bounds[1, 2]), layer_height, first_layer_height)
    heights = [first_layer_height if index == 0 else layer_height for index in range(len(tops))]

    def cut(piece: range) -> list[tuple[MultiPolygon, list[SliceWarning]]]:
        found = []
        for index in piece:
            z = float(tops[index]) - 0.5 * heights[index]
            if solid.manifold is not None:
                found.append((_outline(solid.manifold.slice(z), simplify_tolerance), []))
                continue
            cross = section(solid.vertices, solid.faces, z, gap_closing)
            found.append((_outline(cross.outline, simplify_tolerance),
                          [SliceWarning(index, x, y, f"an open piece of the section, {length:.1f} mm long, left out: "
                                        f"the mesh is open there by more than print.gap_closing ({gap_closing:g} mm)")
                           for length, (x, y) in cross.open_pieces]
                          + [SliceWarning(index, x, y, f"a {width:.1f} mm gap in the section (the mesh has a hole "
                                          f"there, wider than print.gap_closing, {gap_closing:g} mm) closed straight "
                                          "across")
                             for width, (x, y) in cross.bridged]))
        return found

    layers, warnings = [], []
    cuts = pieces(len(tops), jobs)
    for piece, found in zip(cuts, stream_in_order(cut, cuts, jobs)):
        for index, (outline, piece_warnings) in zip(piece, found):
            layers.append(Layer(index=index, z=float(tops[index]), height=heights[index], outline=outline))
            warnings += piece_warnings
        if progress is not None:
            progress(piece.stop, len(tops))
    if solid.manifold is None:
        layers, warnings = _trim_open(layers, warnings)
    return tuple(layers), tuple(warnings)


def _trim_open(layers: list[Layer], warnings: list[SliceWarning]) -> tuple[list[Layer], list[SliceWarning]]:
    """Layers of an open surface without the ones at its top that hold no outline (said once); refused where a layer
    below one that has an outline holds only open pieces (what stands on it would stand on nothing)."""
    filled = [k for k, layer in enumerate(layers) if not layer.outline.is_empty]
    if not filled:
        where = next(iter(warnings), None)
        place = f" (near {where.x:.1f}, {where.y:.1f} mm)" if where else ""
        raise MsliceError(f"no layer of the mesh holds a closed outline{place}: it is a surface open too wide to print")
    top = filled[-1]
    for layer in layers[:top]:
        where = next((w for w in warnings if w.layer == layer.index), None)
        if layer.outline.is_empty and where is not None:
            raise MsliceError(f"layer {layer.index} at ({where.x:.1f}, {where.y:.1f}) mm: no closed outline can be "
                              "formed (the mesh is open there by more than print.gap_closing), and layers above stand "
                              "on it")
    kept = [w for w in warnings if w.layer <= top]
    if top < len(layers) - 1:
        kept.append(SliceWarning(top + 1, 0.0, 0.0, f"{len(layers) - 1 - top} layers from here up hold no closed outline "
                                 "(only an open surface): not printed"))
    return layers[:top + 1], kept


def _outline(section, tolerance: float) -> MultiPolygon:
    """Islands of a manifold3d CrossSection as valid shapely polygons, simplified."""
    islands = []
    for part in section.decompose():
        rings = [np.asarray(r, dtype=np.float64) for r in part.to_polygons() if len(r) >= 3]
        if not rings:
            continue
        areas = [signed_area(r) for r in rings]
        outer = int(np.argmax(areas))
        holes = [r for i, r in enumerate(rings) if i != outer]
        raw = Polygon(rings[outer], holes)
        # Plain Douglas-Peucker is ten times faster; the topology-keeping kind only where it broke a ring.
        polygon = shapely.simplify(raw, tolerance, preserve_topology=False) if tolerance > 0 else raw
        if not polygon.is_valid:
            polygon = shapely.simplify(raw, tolerance, preserve_topology=True)
        if not polygon.is_valid:
            polygon = shapely.make_valid(polygon)
        for piece in getattr(polygon, "geoms", [polygon]):
            if isinstance(piece, Polygon) and piece.area > 0:
                islands.append(shapely.geometry.polygon.orient(piece, 1.0))
    islands.sort(key=lambda p: (round(p.bounds[1], 6), round(p.bounds[0], 6), -p.area))
    return MultiPolygon(islands)
