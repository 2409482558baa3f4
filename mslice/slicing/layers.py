"""Slice a solid into layers: the outline of every layer as shapely polygons with holes.

Each layer is cut at its mid-height (exactly at a face height the libraries
disagree on which side a horizontal face belongs to), with manifold3d in
float64. The outline is then simplified within a stated tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

from ..constants import FLOOR_GUARD
from ..geometry import signed_area
from .mesh import Solid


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
    progress: Callable[[int, int], None] | None = None,
) -> tuple[Layer, ...]:
    """Cut ``solid`` into layers from the floor up."""
    tops = layer_tops(float(solid.bounds[1, 2]), layer_height, first_layer_height)
    layers = []
    for index, z in enumerate(tops.tolist()):
        height = first_layer_height if index == 0 else layer_height
        section = solid.manifold.slice(z - 0.5 * height)
        layers.append(Layer(index=index, z=z, height=height, outline=_outline(section, simplify_tolerance)))
        if progress is not None:
            progress(index + 1, len(tops))
    return tuple(layers)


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
