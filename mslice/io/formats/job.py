"""job.json: what it says (the slice's report, and after ``mslice split`` every robot's numbers and the fleet's;
docs/job-format.md, docs/plan-format.md), and what it must hold when read back.

A job directory is something people copy, edit and re-run, so its files are
input like any other: a refusal names the file and the field (``robots[1].
schedule``, say) and what is wrong with it, in one line.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ... import __version__
from ...check.feed import total_filament
from ...check.report import declared_overlap
from ...constants import SAME_TIME
from ...errors import MsliceError
from ...motion.corners import sweep_left_out
from ...motion.move import MoveKind
from ...plan.compile import Plan, RobotPlan
from ...profile import Profile
from ...projector.pattern import GLIDE, Stretch
from ...slicing.bead import bead_area, filament_area, filament_length
from ...slicing.job import SliceJob
from ..files import plain_name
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
    alone = {"single_robot_refused": plan.single_robot_refused} if single is None else {}
    return {
        "single_robot_time": None if single is None else round(single, 3),
        **alone,
        **({"single_robot": {"key": plan.single_robot_key, "time": single}} if plan.single_robot_key else {}),
        "speedup": None if single is None else (round(single / plan.makespan, 4) if plan.makespan > 0 else 0.0),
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
        "travel_length": round(float(sum(m.length for m in plan.timed.moves if m.kind == MoveKind.TRAVEL and m.unit == "mm")), 3),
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


SLICE_KEYS = {"format", "version", "mslice_version", "source", "placement", "profile", "part", "layer_count", "layers",
              "totals", "units", "files", "warnings", "walls_sha256"}
"""The fields ``mslice slice`` writes."""

PLAN_KEYS = {"slice_files", "robots", "plan"}
"""The fields ``mslice split`` adds."""

PATTERN_KEYS = {"pattern"}
"""The field ``mslice pattern`` adds."""

SIM_KEYS = {"simulation"}
"""The field ``mslice simulate`` adds."""


class Field:
    """One field of job.json, by its path (``plan.junctions[2].layer``): its value, checked."""

    def __init__(self, path: Path, name: str, value: Any):
        self.path, self.name, self.value = path, name, value

    def refuse(self, what: str) -> None:
        raise MsliceError(f"{self.path}: {self.name} {what}")

    def __getitem__(self, key) -> "Field":
        if isinstance(key, int):
            return Field(self.path, f"{self.name}[{key}]", self.value[key])
        if not isinstance(self.value, dict):
            self.refuse(f"must be a table (an object), got {_kind(self.value)}")
        if key not in self.value:
            raise MsliceError(f"{self.path}: {self.name}.{key} is missing" if self.name else f"{self.path}: {key} is missing")
        return Field(self.path, f"{self.name}.{key}" if self.name else key, self.value[key])

    def table(self) -> dict:
        if not isinstance(self.value, dict):
            self.refuse(f"must be a table (an object), got {_kind(self.value)}")
        return self.value

    def items(self, count: int | None = None) -> list["Field"]:
        """The entries of a list (of ``count`` of them, if given)."""
        if not isinstance(self.value, list):
            self.refuse(f"must be a list, got {_kind(self.value)}")
        if count is not None and len(self.value) != count:
            self.refuse(f"must hold {count} entries, got {len(self.value)}")
        return [self[k] for k in range(len(self.value))]

    def number(self, low: float = -math.inf, high: float = math.inf) -> float:
        value = self.value
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.refuse(f"must be a finite number, got {value!r}")
        if not low <= value <= high:
            self.refuse(f"is {value:g}, outside {low:g} .. {high:g}")
        return float(value)

    def whole(self, low: int = -2**63, high: int = 2**63) -> int:
        value = self.value
        if isinstance(value, bool) or not isinstance(value, int):
            self.refuse(f"must be a whole number, got {value!r}")
        if not low <= value <= high:
            self.refuse(f"is {value}, outside {low} .. {high}")
        return value

    def flag(self) -> bool:
        if not isinstance(self.value, bool):
            self.refuse(f"must be true or false, got {self.value!r}")
        return self.value

    def text(self) -> str:
        if not isinstance(self.value, str):
            self.refuse(f"must be a string, got {self.value!r}")
        return self.value

    def file(self, files: set[str]) -> str:
        """A file of the job: a plain name the job's ``files`` list."""
        name = self.text()
        if not plain_name(name):
            self.refuse(f"'{name}' is not a plain file name")
        if name not in files:
            self.refuse(f"names '{name}', which the job's files list does not hold")
        return name


def _kind(value: Any) -> str:
    return {dict: "a table", list: "a list", str: "a string", bool: "true or false", type(None): "null"}.get(
        type(value), type(value).__name__)


def validate_job(data: Any, path: Path) -> None:
    """Refuse a job.json that does not hold what mslice wrote (see docs/job-format.md and docs/plan-format.md)."""
    job = Field(path, "", data)
    job.table()
    allowed = SLICE_KEYS | PLAN_KEYS | PATTERN_KEYS | SIM_KEYS
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise MsliceError(f"{path}: unknown field '{unknown[0]}' (a job holds {', '.join(sorted(allowed))})")
    files = {entry.text() for entry in job["files"].items()}
    for entry in job["files"].items():
        if not plain_name(entry.value):
            entry.refuse(f"'{entry.value}' is not a plain file name")
    job["mslice_version"].text()
    if "profile" not in data:
        raise MsliceError(f"{path}: profile is missing")
    source = job["source"]
    source["file"].text()
    source["sha256"].text()
    for entry in source["repairs"].items():
        entry.text()
    for row in job["placement"].items(4):
        for value in row.items(4):
            value.number()
    sha = job["walls_sha256"].text()
    if len(sha) != 64 or any(c not in "0123456789abcdef" for c in sha):
        job["walls_sha256"].refuse("must be 64 hexadecimal digits")
    layer_count = job["layer_count"].whole(0)
    job["layers"].items(layer_count)
    _each(job["warnings"], lambda w: (w["layer"].whole(0), w["x"].number(), w["y"].number(), w["message"].text()))
    if set(PLAN_KEYS) & set(data):
        _validate_plan(job, files, layer_count)
    if "pattern" in data:
        pattern = job["pattern"]
        frames = pattern["frames"].whole(1)
        pattern["frame_rate"].number(0.0)
        if "hand_overs" in data["pattern"]:
            robots = len(data.get("robots", [])) or 2**31
            _each(pattern["hand_overs"], lambda h: (h["robot"].whole(1, robots), h["frame"].whole(1, frames),
                                                   h["t"].number(0.0), h["from"].whole(1), h["to"].whole(1),
                                                   h["extruding"].flag()))
    if "simulation" in data:
        simulation = job["simulation"]
        simulation["report"].file(files)
        simulation["mode"].text()
        simulation["seed"].whole()
        for name in ("runs", "pictures"):
            for entry in simulation[name].items():
                entry.file(files)
        if "robots" in data and len(simulation["runs"].value) != len(data["robots"]):
            simulation["runs"].refuse(f"lists {len(simulation['runs'].value)} runs for {len(data['robots'])} robots")


def _validate_plan(job: Field, files: set[str], layer_count: int) -> None:
    """The fields ``mslice split`` adds: the slice's files, every robot's entry and the plan's summary."""
    for entry in job["slice_files"].items():
        entry.file(files)
    robots = job["robots"].items()
    if not robots:
        job["robots"].refuse("is empty: a plan has at least one robot")
    for number, robot in enumerate(robots, start=1):
        if robot["robot"].whole() != number:
            robot["robot"].refuse(f"is {robot['robot'].value}, where robot {number} comes")
        for name in ("schedule", "pattern", "gcode"):
            robot[name].file(files)
        robot["samples"].whole(1)
        robot["print_time"].number(0.0)
        colour = robot["pattern_colour"].items(3)
        for value in colour:
            value.whole(0, 255)
    plan = job["plan"]
    if plan["robot_count"].whole() != len(robots):
        plan["robot_count"].refuse(f"is {plan['robot_count'].value}, but robots lists {len(robots)}")
    plan["makespan"].number(0.0)
    plan["sample_rate"].number(0.0)
    plan["frame_rate"].number(0.0)
    for value in plan["pattern_offset"].items(2):
        value.number()
    if "pattern_stretches" in plan.table():
        _check_stretches(plan["pattern_stretches"], len(robots), plan["makespan"].number(0.0))
    _each(plan["junctions"], lambda j: (j["layer"].whole(0, layer_count - 1), [v.number() for v in j["at"].items(2)],
                                        j["overlap"].number(0.0),
                                        [r.whole(1, len(robots)) for r in j["robots"].items(2)]))
    _each(plan["edge_pass_gaps"], lambda g: (g["layer"].whole(0, layer_count - 1), g["left_out"].number(0.0)))
    if "single_robot" in plan.table():
        key = plan["single_robot"]["key"].text()
        if len(key) != 64 or any(c not in "0123456789abcdef" for c in key):
            plan["single_robot"]["key"].refuse("must be 64 hexadecimal digits")
        plan["single_robot"]["time"].number(0.0)


def _check_stretches(field: Field, robots: int, makespan: float) -> None:
    """``plan.pattern_stretches``: per robot, the stretches drawing its pattern elsewhere, each starting within the
    plan and longer than a glide, in order, each touching the one before or two glides after it."""
    per_robot = field.items(robots)
    for stretches in per_robot:
        end = -math.inf
        for stretch in stretches.items():
            start = stretch["from"].number(0.0, makespan)
            if start < end - SAME_TIME or (start - end > SAME_TIME and start - end < 2 * GLIDE - SAME_TIME):
                stretch["from"].refuse(f"is {start:g} s: a stretch starts where the one before ends ({end:g} s) or "
                                       f"at least {2 * GLIDE:g} s after it")
            end = stretch["to"].number(start + GLIDE)
            for value in stretch["offset"].items(2):
                value.number()


def stretches_of(plan: dict, robots: int) -> tuple[tuple[Stretch, ...], ...]:
    """The stretches ``plan.pattern_stretches`` lists (validated), none for each robot where it lists none (a plan
    written before stretches existed)."""
    listed = plan.get("pattern_stretches") or [[] for _ in range(robots)]
    return tuple(tuple(Stretch(float(s["from"]), float(s["to"]), (float(s["offset"][0]), float(s["offset"][1])))
                       for s in stretches) for stretches in listed)


def _each(field: Field, check: Callable[[Field], Any]) -> None:
    for entry in field.items():
        check(entry)


def planned_profile(job: dict) -> dict:
    """The resolved profile a plan was made with, as job.json keeps it: the job's, with the pattern drawn where the
    plan placed it (``plan.pattern_offset``)."""
    data = dict(job["profile"])
    data["projector"] = {**data["projector"], "pattern_offset": job["plan"]["pattern_offset"]}
    return data
