"""A slicing job: the stages from mesh to walls wired together, and the files they make.

``slice_model`` runs repair, placement, slicing and walls on triangles already
read; ``job_files`` turns the result into the job directory's files (bytes),
which the CLI writes with :func:`mslice.jobdir.write_job_dir`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from shapely.geometry import Polygon

from .. import __version__
from ..errors import MsliceError
from .bead import bead_area, filament_length
from ..io.gcode import GcodeStats, walls_gcode
from ..io.jobdir import FORMAT_VERSION, JOB_FORMAT, dumps_json, walls_document
from .mesh import Solid, place, repair
from ..io.meshfile import MeshData
from ..profile import Profile
from .layers import slice_solid
from .walls import LayerWalls, SliceWarning, plan_walls

Progress = Callable[[str, int, int], None]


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


def _quiet(stage: str, done: int, total: int) -> None:
    """A progress callback that reports nothing."""


def slice_model(
    mesh: MeshData,
    profile: Profile,
    *,
    source_name: str,
    scale: float = 1.0,
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0),
    at: tuple[float, float] = (0.0, 0.0),
    progress: Progress = _quiet,
) -> SliceJob:
    """Repair, place, slice and wall a mesh with a resolved profile."""
    p = profile.print
    progress("repairing", 0, 1)
    repaired = repair(mesh.vertices, mesh.faces)
    progress("placing", 0, 1)
    solid = place(
        repaired,
        floor=Polygon(profile.projector.floor_corners),
        z_travel=profile.robot.z_travel,
        scale=scale,
        rotation=rotation,
        at=at,
    )
    layers = slice_solid(
        solid,
        layer_height=p.layer_height,
        first_layer_height=p.first_layer_height,
        simplify_tolerance=p.simplify_tolerance,
        progress=lambda done, total: progress("slicing", done, total),
    )
    walls, warnings = plan_walls(
        layers,
        bead_width=p.bead_width,
        walls=p.walls,
        seam=p.seam,
        seam_seed=p.seam_seed,
        seam_stagger=p.seam_stagger,
        progress=lambda done, total: progress("walls", done, total),
    )
    return SliceJob(
        source_name=source_name,
        source_sha256=mesh.sha256,
        profile=profile,
        solid=solid,
        repairs=repaired.repairs,
        walls=walls,
        warnings=warnings,
    )


def job_files(job: SliceJob, *, previews: bool = True, preview_layer: int | None = None, progress: Progress = _quiet) -> dict[str, bytes]:
    """The files of the job directory, by name."""
    p = job.profile.print
    progress("writing G-code", 0, 1)
    gcode, stats = walls_gcode(job.walls, job.profile, source_name=job.source_name, source_sha256=job.source_sha256)
    files = {"walls.json": walls_document(job.walls, p.bead_width), "walls.gcode": gcode.encode("ascii")}
    if previews and job.walls:
        from ..io import preview

        progress("drawing previews", 0, 3)
        title = job.source_name
        index = len(job.walls) // 2 if preview_layer is None else preview_layer
        if not 0 <= index < len(job.walls):
            raise MsliceError(f"preview layer {index} does not exist: the job has layers 0 to {len(job.walls) - 1}")
        files["preview_top.png"] = preview.top_view(job.walls, title)
        progress("drawing previews", 1, 3)
        files["preview_angle.png"] = preview.angle_view(job.walls, title)
        progress("drawing previews", 2, 3)
        files["preview_layer.png"] = preview.layer_view(job.walls[index], p.bead_width, title)
        progress("drawing previews", 3, 3)
    files["job.json"] = dumps_json(job_report(job, stats, sorted(files)))
    return files


WALL_SHAPING = ("print.bead_width", "print.layer_height", "print.first_layer_height", "print.walls", "print.seam",
                "print.seam_seed", "print.seam_stagger", "print.simplify_tolerance")
"""Keys that shaped the walls when slicing: changing them needs a new slice, not a new plan."""


def plan_job_files(job: dict, walls, plan, profile: Profile, slice_files: dict[str, bytes], *, previews: bool = True,
                   preview_layer: int | None = None) -> dict[str, bytes]:
    """The job directory after ``mslice split``: the slice's files, each robot's files, and job.json updated."""
    from ..io import preview
    from ..io.gcode import robot_gcode
    from ..io.jobdir import schedule_csv, track_csv
    from ..check.checker import pair_gaps
    from ..projector.pattern import robot_colour
    from ..plan.compile import fleet_summary, robot_summary

    files = {name: data for name, data in slice_files.items() if name != "job.json"}
    robots = []
    index = len(walls) // 2 if preview_layer is None else preview_layer
    if not 0 <= index < len(walls):
        raise MsliceError(f"preview layer {index} does not exist: the job has layers 0 to {len(walls) - 1}")
    title = job["source"]["file"]
    for robot in plan.robots:
        name = f"robot{robot.robot}"
        entry = {"robot": robot.robot, "schedule": f"{name}.schedule.csv", "gcode": f"{name}.gcode",
                 "pattern": f"{name}.pattern.csv", "pattern_colour": list(robot_colour(robot.robot, len(plan.robots))),
                 **robot_summary(robot, profile)}
        files[entry["schedule"]] = schedule_csv(robot.trajectory)
        files[entry["pattern"]] = track_csv(robot.track)
        files[entry["gcode"]] = robot_gcode(robot, profile, source_name=title).encode("ascii")
        if previews:
            entry["previews"] = [f"{name}_layer.png", f"{name}_timeline.png"]
            files[entry["previews"][0]] = preview.robot_layer_view(robot.trajectory, walls[index], robot.robot, title)
            files[entry["previews"][1]] = preview.robot_timeline(robot.trajectory, walls[index].layer.index, robot.robot, title)
        robots.append(entry)
    fleet = fleet_summary(plan)
    if previews:
        trajectories = [r.trajectory for r in plan.robots]
        colours = [robot_colour(r.robot, len(plan.robots)) for r in plan.robots]
        files["fleet_layer.png"] = preview.fleet_layer_view(trajectories, walls[index], plan.partition.junctions,
                                                            colours, title)
        files["fleet_timeline.png"] = preview.fleet_timeline(trajectories, title)
        if len(plan.robots) > 1:
            pairs = {(a.robot, b.robot): pair_gaps(a.trajectory, b.trajectory, plan.params.kinematics)
                     for i, a in enumerate(plan.robots) for b in plan.robots[i + 1:]}
            files["separation.png"] = preview.separation_view(pairs, plan.params.safety_distance, title)
    fleet["previews"] = sorted(name for name in ("fleet_layer.png", "fleet_timeline.png", "separation.png") if name in files)
    updated = dict(job)
    updated["slice_files"] = job.get("slice_files", job.get("files", []))
    updated["profile"] = {"name": profile.name, "description": profile.description, **profile.as_dict()}
    updated["robots"] = robots
    updated["plan"] = {
        "robot_count": len(plan.robots),
        "makespan": round(plan.makespan, 3),
        **fleet,
        "sample_rate": profile.robot.sample_rate,
        "frame_rate": profile.projector.frame_rate,
        "check": plan.report.summary(),
    }
    updated["files"] = sorted(set(files) | {"job.json"})
    files["job.json"] = dumps_json(updated)
    return files


def job_report(job: SliceJob, stats: GcodeStats, files: list[str]) -> dict:
    """The content of ``job.json``."""
    p = job.profile.print
    per_layer = []
    total_length = total_volume = 0.0
    for lw in job.walls:
        length = lw.length
        volume = length * bead_area(p.bead_width, lw.layer.height)
        total_length += length
        total_volume += volume
        per_layer.append(
            {
                "index": lw.layer.index,
                "z": round(lw.layer.z, 6),
                "height": round(lw.layer.height, 6),
                "islands": len(lw.layer.outline.geoms),
                "loops": len(lw.loops),
                "wall_length": round(length, 3),
                "volume": round(volume, 3),
            }
        )
    bounds = job.solid.bounds
    return {
        "format": JOB_FORMAT,
        "version": FORMAT_VERSION,
        "mslice_version": __version__,
        "source": {"file": job.source_name, "sha256": job.source_sha256, "repairs": list(job.repairs)},
        "placement": [[round(v, 12) + 0.0 for v in row] for row in job.solid.placement.tolist()],
        "profile": {"name": job.profile.name, "description": job.profile.description, **job.profile.as_dict()},
        "part": {"bounds": [[round(v, 6) for v in row] for row in bounds.tolist()], "volume": round(job.solid.volume, 3)},
        "layer_count": len(job.walls),
        "layers": per_layer,
        "totals": {
            "wall_length": round(total_length, 3),
            "volume": round(total_volume, 3),
            "filament_length": round(filament_length(total_volume, p.filament_diameter), 3),
            "mass": round(total_volume * p.filament_density / 1000.0, 3),
            "gantry_time_estimate": round(stats.time, 1),
            "travel_length": round(stats.travel_length, 3),
        },
        "units": {"length": "mm", "volume": "mm^3", "mass": "g", "time": "s", "angle": "rad"},
        "files": files,
        "warnings": [{"layer": w.layer, "x": round(w.x, 3), "y": round(w.y, 3), "message": w.message} for w in job.warnings],
    }
