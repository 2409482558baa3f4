"""A slicing job: the stages from mesh to walls wired together.

``slice_model`` runs repair, placement, slicing and walls on triangles already
read; :mod:`mslice.io.jobdir` turns the result into the job directory's files.
"""

from __future__ import annotations

from dataclasses import dataclass

import shapely
from shapely.geometry import Polygon

from ..profile import Profile
from ..progress import Progress, quiet
from .layers import slice_solid
from .mesh import MeshData, Solid, place, repair
from .walls import LayerWalls, SliceWarning, plan_walls


@dataclass(frozen=True, eq=False)
class SliceJob:
    """Everything ``mslice slice`` computed, before anything is written."""

    source_name: str
    source_sha256: str
    profile: Profile
    solid: Solid
    repairs: tuple[str, ...]
    walls: tuple[LayerWalls, ...]
    warnings: tuple[SliceWarning, ...]


def slice_model(
    mesh: MeshData,
    profile: Profile,
    *,
    source_name: str,
    scale: float = 1.0,
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0),
    at: tuple[float, float] = (0.0, 0.0),
    progress: Progress = quiet,
    jobs: int = 1,
) -> SliceJob:
    """Repair, place, slice and wall a mesh with a resolved profile (layers on up to ``jobs`` processes)."""
    p = profile.print
    progress("repairing", 0, 1)
    repaired = repair(mesh.vertices, mesh.faces)
    progress("placing", 0, 1)
    solid = place(
        repaired,
        floor=lit_floor(profile),
        z_travel=profile.robot.z_travel,
        scale=scale,
        rotation=rotation,
        at=at,
    )
    layers, cut_warnings = slice_solid(
        solid,
        layer_height=p.layer_height,
        first_layer_height=p.first_layer_height,
        simplify_tolerance=p.simplify_tolerance,
        gap_closing=p.gap_closing,
        progress=lambda done, total: progress("slicing", done, total),
        jobs=jobs,
    )
    walls, wall_warnings = plan_walls(
        layers,
        bead_width=p.bead_width,
        walls=p.walls,
        seam=p.seam,
        seam_seed=p.seam_seed,
        seam_stagger=p.seam_stagger,
        progress=lambda done, total: progress("walls", done, total),
        jobs=jobs,
    )
    return SliceJob(
        source_name=source_name,
        source_sha256=mesh.sha256,
        profile=profile,
        solid=solid,
        repairs=repaired.repairs,
        walls=walls,
        warnings=cut_warnings + wall_warnings,
    )


WALL_SHAPING = ("print.bead_width", "print.layer_height", "print.first_layer_height", "print.walls", "print.seam",
                "print.seam_seed", "print.seam_stagger", "print.simplify_tolerance", "print.gap_closing")
"""Keys that shaped the walls when slicing: changing them needs a new slice, not a new plan."""


def lit_floor(profile: Profile):
    """The floor the projectors light, as the profile gives it (mm): the union of the tiles' corners, or the one
    projector's floor corners."""
    tiles = profile.projector.tiles
    return shapely.union_all([Polygon(c) for c in tiles]) if tiles else Polygon(profile.projector.floor_corners)
