"""Slicing: a mesh repaired and placed on the floor, cut into layers, and each layer's wall loops laid out.

mesh (repair, place) -> layers (outlines at mid-layer heights) -> walls
(loops, seams, print order); bead turns wall length into material; job wires
the stages together for ``mslice slice``.
"""

from .bead import bead_area, filament_area, filament_length, filament_per_mm
from .job import WALL_SHAPING, SliceJob, slice_model
from .layers import Layer, layer_tops, slice_solid
from .mesh import MeshData, RepairedMesh, Solid, place, placement_matrix, repair
from .walls import LayerWalls, Loop, SliceWarning, plan_walls, wall_rings

__all__ = ["bead_area", "filament_area", "filament_length", "filament_per_mm", "WALL_SHAPING", "SliceJob",
           "slice_model", "Layer", "layer_tops", "slice_solid", "MeshData", "RepairedMesh", "Solid", "place",
           "placement_matrix", "repair", "LayerWalls", "Loop", "SliceWarning", "plan_walls", "wall_rings"]
