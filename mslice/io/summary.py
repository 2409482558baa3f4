"""What job.json says: the slice's report, and after ``mslice split`` every robot's numbers and the fleet's
(docs/job-format.md, docs/plan-format.md)."""

from __future__ import annotations

import math

import numpy as np

from .. import __version__
from ..check.feed import total_filament
from ..check.report import declared_overlap
from ..motion.corners import sweep_left_out
from ..motion.move import MoveKind
from ..motion.moves import Drive
from ..plan.compile import Plan, RobotPlan
from ..profile import Profile
from ..slicing.bead import bead_area, filament_area, filament_length
from ..slicing.job import SliceJob
from .gcode import GcodeStats

JOB_FORMAT = "mslice.job"
"""job.json's ``format``."""

WALLS_FORMAT = "mslice.walls"
"""walls.json's ``format``."""

FORMAT_VERSION = 2
"""The version of the job directory's formats (job.json, walls.json); a reader refuses any other. Version 2 added
job.json's ``walls_sha256``."""


def profile_entry(profile: Profile) -> dict:
    """The resolved profile as job.json keeps it."""
    return {"name": profile.name, "description": profile.description, **profile.as_dict()}


def job_report(job: SliceJob, stats: GcodeStats, files: list[str], walls_sha256: str) -> dict:
    """The content of ``job.json`` after ``mslice slice``; ``walls_sha256``: the digest of the walls.json written
    beside it, by which later commands know the walls were not changed since."""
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
        "profile": profile_entry(job.profile),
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
        "walls_sha256": walls_sha256,
        "warnings": [{"layer": w.layer, "x": round(w.x, 3), "y": round(w.y, 3), "message": w.message} for w in job.warnings],
    }


def fleet_summary(plan: Plan, closest: dict | None) -> dict:
    """The several-robot numbers for job.json: speedup, bound, closest approach (``closest``, from
    :func:`~mslice.check.separation.closest_approach`), waits, junctions."""
    single = plan.single_robot_time
    bound = plan.lower_bound
    waited = [sum(w.duration for w in plan.waits if w.robot == r.robot) for r in plan.robots]
    junctions = plan.partition.junctions if plan.partition else ()
    return {
        "single_robot_time": round(single, 3),
        **({"single_robot": {"key": plan.single_robot_key, "time": single}} if plan.single_robot_key else {}),
        "speedup": round(single / plan.makespan, 4) if plan.makespan > 0 else 0.0,
        "lower_bound": round(bound, 3),
        "over_lower_bound": round(plan.makespan / bound - 1.0, 4) if bound > 0 else 0.0,
        "closest_approach": closest,
        "waits": {"count": len(plan.waits), "total": round(sum(waited), 3),
                  "by_robot": {str(r.robot.number): round(w, 3) for r, w in zip(plan.robots, waited)},
                  "list": [{"robot": w.robot.number, "t": round(w.t, 3), "duration": round(w.duration, 3),
                            "at": [round(w.x, 3), round(w.y, 3)], "reason": w.reason} for w in plan.waits]},
        "notes": list(plan.notes),
        "junctions": [{"layer": j.layer, "at": [round(j.x, 3), round(j.y, 3)], "overlap": round(j.overlap, 4),
                       "robots": list(j.robots)} for j in junctions],
        "edge_pass_gaps": [{"layer": index, "left_out": round(length, 4)} for index, length in sorted(plan.left_out.items())],
    }


def declared_overlap_of(plan: dict) -> dict[int, float]:
    """Wall length printed twice (negative: left out) per layer, from the junctions and edge-pass gaps that the
    ``plan`` section of job.json declares."""
    overlap: dict[int, float] = {}
    for j in plan.get("junctions", []):
        overlap[int(j["layer"])] = overlap.get(int(j["layer"]), 0.0) + float(j["overlap"])
    return declared_overlap(overlap, {int(g["layer"]): float(g["left_out"]) for g in plan.get("edge_pass_gaps", [])})


def robot_summary(plan: RobotPlan, profile: Profile) -> dict:
    """Per-robot numbers for job.json."""
    traj = plan.trajectory
    filament = total_filament([traj])
    overprint = total_filament([traj], motion=MoveKind.OVERPRINT)
    swept = total_filament([traj], motion=MoveKind.SWEEP)
    area = filament_area(profile.print.filament_diameter)
    counts = plan.counts()
    sweeps = [m for m in plan.timed.moves if m.kind == MoveKind.SWEEP]
    left_out = sum(sweep_left_out(m) * m.feed_per_mm for m in sweeps)
    deviation = max((m.reach / math.cos(0.5 * abs(m.turn)) - m.reach for m in sweeps), default=0.0)
    return {
        "print_time": round(traj.duration, 3),
        "print_length": round(plan.print_length, 3),
        "travel_length": round(float(sum(m.length for m in plan.timed.moves if isinstance(m, Drive))), 3),
        "filament_length": round(filament, 3),
        "volume": round(filament * area, 3),
        "mass": round(filament * area * profile.print.filament_density / 1000.0, 3),
        "overprint_filament": round(overprint, 3),
        "overprint_volume": round(overprint * area, 3),
        "samples": int(len(traj.t)),
        "moves": len(plan.timed.moves),
        "pivots": counts["pivot"],
        "arcs": counts["arc"],
        "overprints": counts["overprint"],
        "sweeps": counts["sweep"],
        "sweep_volume": round(swept * area, 3),
        "left_out_volume": round(left_out * area, 3),
        "sweep_deviation": round(deviation, 3),
        "layers": int(len(np.unique(traj.layer[traj.layer >= 0]))),
        "time_by_motion": _time_by_motion(plan),
    }


def _time_by_motion(plan: RobotPlan) -> dict[str, float]:
    totals = {kind: 0.0 for kind in MoveKind}
    for move, profile in zip(plan.timed.moves, plan.timed.profiles):
        totals[move.kind] += profile.duration
    return {kind.label: round(v, 3) for kind, v in totals.items()}

