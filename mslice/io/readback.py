"""Reading a job directory back, as input: files mslice wrote earlier may have been copied, edited or cut short.

job.json is checked field by field (:mod:`mslice.io.formats.job`), walls.json
value by value and against the digest the slice recorded of it, and every
robot's schedule and pattern track row by row as a controller would read
them (:mod:`mslice.io.formats.schedules`), then against what job.json says of them.
Every refusal is one line naming the file and what is wrong.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from shapely.geometry import MultiPolygon, Polygon

from ..check.report import CheckParams, check_params
from ..constants import LARGEST_VALUE
from ..errors import MsliceError
from ..motion.timing import Trajectory
from ..pool import map_in_order
from ..profile import Profile, profile_from_dict
from ..projector.pattern import PatternParams, Track, pattern_params
from ..slicing.layers import Layer
from ..slicing.walls import LayerWalls, Loop
from .files import load_json
from .formats.job import (FORMAT_VERSION, JOB_FORMAT, WALLS_FORMAT, declared_overlap_of, planned_profile,
                          stretches_of, validate_job)
from .formats.schedules import SCHEDULE_RESOLUTION, profile_twist, read_schedule, read_track

TIME_SLACK = 1e-3
"""s. How far a schedule's end may be from the print time job.json gives it (written to 1e-3 s)."""


def _document(path: Path, fmt: str, what: str, missing: str) -> dict:
    """One of our JSON documents, its format and version checked."""
    data = load_json(path, what, missing)
    if not isinstance(data, dict) or data.get("format") != fmt:
        raise MsliceError(f"{path}: not an mslice {what} file")
    if data.get("version") != FORMAT_VERSION:
        raise MsliceError(f"{path}: {what} format version {data.get('version')!r}, this mslice reads {FORMAT_VERSION}; "
                          "slice the model again")
    return data


def read_walls(path: Path) -> tuple[tuple[LayerWalls, ...], float]:
    """Read ``walls.json`` back: the layers with their loops, and the bead width; every value checked."""
    data = _document(Path(path), WALLS_FORMAT, "walls", f"{path}: no such file")
    bead = _positive(str(path), data, "bead_width")
    layers = data.get("layers")
    if not isinstance(layers, list):
        raise MsliceError(f"{path}: layers must be a list")
    walls = []
    for position, entry in enumerate(layers):
        walls.append(_layer_walls(path, position, entry, walls[-1].layer.z if walls else -math.inf))
    return tuple(walls), bead


def _layer_walls(path: Path, position: int, entry: Any, below: float) -> LayerWalls:
    where = f"{path}: layer {position}"
    if not isinstance(entry, dict):
        raise MsliceError(f"{where} must be a table")
    if entry.get("index") != position or isinstance(entry.get("index"), bool):
        raise MsliceError(f"{where}: index is {entry.get('index')!r}, where {position} comes")
    z, height = (_positive(where, entry, key) for key in ("z", "height"))
    if z <= below:
        raise MsliceError(f"{where}: z = {z:g} mm is not above the layer below ({below:g} mm)")
    outline = entry.get("outline")
    if not isinstance(outline, list):
        raise MsliceError(f"{where}: outline must be a list of islands")
    islands = []
    for k, rings in enumerate(outline):
        if not isinstance(rings, list) or not rings:
            raise MsliceError(f"{where}, island {k}: must be a list of rings, the first its outside")
        shell, *holes = (_points(f"{where}, island {k}, ring {j}", ring) for j, ring in enumerate(rings))
        islands.append(Polygon(shell, holes))
    loops = entry.get("loops")
    if not isinstance(loops, list):
        raise MsliceError(f"{where}: loops must be a list")
    found = []
    for k, loop in enumerate(loops):
        at = f"{where}, loop {k}"
        if not isinstance(loop, dict):
            raise MsliceError(f"{at} must be a table")
        island, wall = (_whole(at, loop, key, 0) for key in ("island", "wall"))
        if island >= len(islands):
            raise MsliceError(f"{at}: island {island} is none of the layer's {len(islands)} islands")
        if not isinstance(loop.get("hole"), bool):
            raise MsliceError(f"{at}: hole must be true or false, got {loop.get('hole')!r}")
        found.append(Loop(layer=position, island=island, wall=wall, hole=loop["hole"], points=_points(at, loop.get("points"))))
    return LayerWalls(layer=Layer(index=position, z=z, height=height, outline=MultiPolygon(islands)), loops=tuple(found))


def _positive(where: str, entry: dict, key: str) -> float:
    value = entry.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= LARGEST_VALUE:
        raise MsliceError(f"{where}: {key} must be a positive number, got {value!r}")
    return float(value)


def _whole(where: str, entry: dict, key: str, low: int) -> int:
    value = entry.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise MsliceError(f"{where}: {key} must be a whole number from {low} up, got {value!r}")
    return value


def _points(where: str, raw: Any) -> np.ndarray:
    """A ring of at least three finite (x, y) points, none repeating the one before."""
    try:
        points = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError):
        points = None
    if points is None or points.ndim != 2 or points.shape[1] != 2:
        raise MsliceError(f"{where}: points must be a list of [x, y] pairs")
    if len(points) < 3:
        raise MsliceError(f"{where}: {len(points)} points do not make a closed loop (at least 3)")
    bad = np.flatnonzero(~(np.isfinite(points) & (np.abs(points) <= LARGEST_VALUE)).all(axis=1))
    if len(bad):
        raise MsliceError(f"{where}: point {bad[0]} is {points[bad[0]].tolist()}, not a finite position on the floor")
    return points


def read_job(jobdir: Path) -> tuple[dict, tuple[LayerWalls, ...], float, dict[str, bytes]]:
    """A job directory's ``job.json`` (checked), its walls (unchanged since the slice), bead width, and the bytes of
    the files slicing wrote."""
    jobdir = Path(jobdir)
    path = jobdir / "job.json"
    job = _document(path, JOB_FORMAT, "job", f"{jobdir}: not a job directory (no job.json); make one with mslice slice")
    validate_job(job, path)
    walls_path = jobdir / "walls.json"
    try:
        digest = hashlib.sha256(walls_path.read_bytes()).hexdigest()
    except FileNotFoundError:
        raise MsliceError(f"{walls_path}: no such file; slice the model again (mslice slice MODEL -o {jobdir})") from None
    except OSError as exc:
        raise MsliceError(f"{walls_path}: cannot read: {exc.strerror}") from None
    if digest != job["walls_sha256"]:
        raise MsliceError(f"{walls_path}: changed since the model was sliced (job.json records another digest); the "
                          f"walls come from slicing: run mslice slice MODEL -o {jobdir} again")
    walls, bead = read_walls(walls_path)
    sliced = profile_from_dict(job["profile"], str(path)).print.bead_width
    if bead != sliced:
        raise MsliceError(f"{walls_path}: bead_width is {bead:g} mm, but the job's profile sliced {sliced:g} mm beads")
    if len(walls) != job["layer_count"]:
        raise MsliceError(f"{path}: layer_count is {job['layer_count']}, but walls.json holds {len(walls)} layers")
    kept = {}
    for name in job.get("slice_files", job["files"]):
        try:
            kept[name] = (jobdir / name).read_bytes()
        except OSError as exc:
            raise MsliceError(f"{jobdir / name}: cannot read: {exc.strerror}") from None
    return job, walls, bead, kept


@dataclass(frozen=True, eq=False)
class StoredPlan:
    """A plan as a job directory holds it, every file checked: what ``mslice check`` and ``mslice pattern`` read."""

    jobdir: Path
    job: dict
    walls: tuple[LayerWalls, ...]
    bead_width: float
    profile: Profile
    trajectories: tuple[Trajectory, ...]
    tracks: tuple[Track, ...] | None

    @property
    def pattern(self) -> PatternParams:
        """The projectors and the servo pattern as the plan draws it: where job.json places it, with each robot's
        stretches."""
        return dataclasses.replace(pattern_params(self.profile),
                                   stretches=stretches_of(self.job["plan"], len(self.trajectories)))

    def params(self) -> CheckParams:
        """The checker's parameters for this plan: its profile, the precision its schedules are written with, and
        the junctions and edge-pass gaps job.json declares."""
        return check_params(self.profile, self.bead_width, SCHEDULE_RESOLUTION, declared_overlap_of(self.job["plan"]))


PARALLEL_ROWS = 200_000
"""Schedule rows (all robots) from which the files are read on workers: below, starting them costs more than
it saves (a schedule reads at about 400,000 rows a second)."""


def read_plan(jobdir: Path, tracks: bool = True, jobs: int = 1) -> StoredPlan:
    """The plan in ``jobdir``: job.json, walls, resolved profile, every robot's schedule and (``tracks``) pattern
    track, each checked on its own and against what job.json says of it; the files read on up to ``jobs``
    processes, the first refused in that order reported."""
    jobdir = Path(jobdir)
    job, walls, bead, _ = read_job(jobdir)
    if not job.get("robots"):
        raise MsliceError(f"{jobdir}: holds no plan yet; make one with mslice split")
    profile = profile_from_dict(planned_profile(job), f"{jobdir / 'job.json'}")
    plan = job["plan"]
    for key, value in (("sample_rate", profile.robot.sample_rate), ("frame_rate", profile.projector.frame_rate)):
        if plan[key] != value:
            raise MsliceError(f"{jobdir / 'job.json'}: plan.{key} is {plan[key]:g}, but the profile's is {value:g}")
    robots = job["robots"]

    def read(item: tuple[str, dict]):
        kind, entry = item
        if kind == "pattern":
            return read_track(jobdir / entry["pattern"], profile.projector.frame_rate,
                              len(profile.projector.tiles) or 1)
        path = jobdir / entry["schedule"]
        traj = read_schedule(path, profile.robot.sample_rate, profile_twist(profile))
        if len(traj.t) != entry["samples"] or abs(traj.duration - entry["print_time"]) > TIME_SLACK:
            raise MsliceError(f"{path}: holds {len(traj.t)} rows ending at {traj.duration:.3f} s, but job.json gives robot "
                              f"{entry['robot']} {entry['samples']} rows and {entry['print_time']:.3f} s: the file was "
                              "changed or cut short")
        return traj

    files = [("schedule", entry) for entry in robots] + [("pattern", entry) for entry in robots if tracks]
    many = sum(entry["samples"] for entry in robots) >= PARALLEL_ROWS
    read_all = map_in_order(read, files, jobs if many else 1)
    schedules, patterns = read_all[:len(robots)], read_all[len(robots):]
    return StoredPlan(jobdir, job, walls, bead, profile, tuple(schedules), tuple(patterns) if tracks else None)
