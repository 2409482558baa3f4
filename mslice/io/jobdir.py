"""The job directory: writing it whole or not at all, and reading its walls back.

Formats (docs/job-format.md):

- ``job.json``: what was made, from what, with which resolved profile.
- ``walls.json``: every layer's outline and wall loops, so that later stages
  (``mslice split``) work from the sliced walls without slicing again.

Only this module and the G-code and preview writers know what the files look
like. Everything is written into a hidden temporary directory next to the
target, which is renamed into place at the end, so an error never leaves a
partial job behind.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, BinaryIO, Callable, Mapping, Sequence

import numpy as np
from shapely.geometry import MultiPolygon, Polygon

from ..errors import MsliceError
from ..slicing.layers import Layer
from ..projector.pattern import Track
from ..motion.timing import MOTIONS, Trajectory
from ..slicing.walls import LayerWalls, Loop

JOB_FORMAT = "mslice.job"
WALLS_FORMAT = "mslice.walls"
FORMAT_VERSION = 1


def dumps_json(data: Any) -> bytes:
    """Stable, readable JSON: sorted keys, fixed indentation, trailing newline."""
    return (json.dumps(data, indent=1, sort_keys=True, ensure_ascii=False, allow_nan=False) + "\n").encode("utf-8")


def write_job_dir(target: Path, files: Mapping[str, "bytes | Callable[[BinaryIO], None]"]) -> None:
    """Replace ``target`` with a directory holding exactly ``files``, atomically.

    A file's content is bytes, or a function that writes it to a binary file
    (for schedules too large to hold as one string).

    An existing ``target`` is replaced only if it is an mslice job directory
    (it holds a ``job.json``); anything else is refused, never deleted.
    """
    target = Path(target)
    if target.exists() and not (target / "job.json").is_file():
        raise MsliceError(f"{target}: exists and is not an mslice job directory; refusing to replace it")
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=parent))
    except OSError as exc:
        raise MsliceError(f"{target}: cannot create the job directory: {exc.strerror}") from None
    retired = None
    try:
        for name, data in files.items():
            with open(staging / name, "wb") as out:
                if callable(data):
                    data(out)
                else:
                    out.write(data)
        os.chmod(staging, 0o755)
        if target.exists():
            retired = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=parent))
            os.rmdir(retired)
            target.rename(retired)
        staging.rename(target)
    except BaseException as exc:
        shutil.rmtree(staging, ignore_errors=True)
        if retired is not None and retired.exists() and not target.exists():
            retired.rename(target)
        if isinstance(exc, OSError):
            raise MsliceError(f"{target}: cannot write the job directory: {exc.strerror}") from None
        raise
    if retired is not None:
        shutil.rmtree(retired, ignore_errors=True)


def write_file(path: Path, data: "bytes | Callable[[BinaryIO], None]") -> None:
    """Write one file whole or not at all: into a temporary file beside it, then renamed.

    ``data`` is the content, or a function that writes it to a binary file.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(handle, "wb") as out:
            if callable(data):
                data(out)
            else:
                out.write(data)
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    except BaseException as exc:
        if "temporary" in locals() and os.path.exists(temporary):
            os.unlink(temporary)
        if isinstance(exc, OSError):
            raise MsliceError(f"{path}: cannot write: {exc.strerror}") from None
        raise


def walls_document(walls: Sequence[LayerWalls], bead_width: float) -> bytes:
    """``walls.json``: outlines and loops of every layer, coordinates in mm to 1 nm."""
    layers = []
    for lw in walls:
        layer = lw.layer
        islands = [[_coords(p.exterior.coords[:-1])] + [_coords(h.coords[:-1]) for h in p.interiors] for p in layer.outline.geoms]
        loops = [
            {"island": l.island, "wall": l.wall, "hole": l.hole, "length": round(l.length, 6), "points": _coords(l.points)}
            for l in lw.loops
        ]
        layers.append({"index": layer.index, "z": round(layer.z, 6), "height": round(layer.height, 6), "outline": islands, "loops": loops})
    # One compact line per layer: readable enough, and json's C encoder only runs without indentation.
    head = {"format": WALLS_FORMAT, "version": FORMAT_VERSION, "units": "mm", "bead_width": bead_width}
    lines = [json.dumps(head, sort_keys=True)[:-1] + ', "layers": [']
    lines.append(",\n".join(json.dumps(layer, sort_keys=True, separators=(",", ":"), allow_nan=False) for layer in layers))
    lines.append("]}")
    return ("\n".join(lines) + "\n").encode("utf-8")


def _coords(points) -> list[list[float]]:
    return np.round(np.asarray(points, dtype=np.float64), 6).tolist()


def _read_document(path: Path, fmt: str, what: str, missing: str) -> dict:
    """A JSON file of ours: parsed, its format and version checked; errors name the file."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MsliceError(missing) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise MsliceError(f"{path}: cannot read {what}: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != fmt:
        raise MsliceError(f"{path}: not an mslice {what} file")
    if data.get("version") != FORMAT_VERSION:
        raise MsliceError(f"{path}: {what} format version {data.get('version')!r}, this mslice reads {FORMAT_VERSION}")
    return data


def read_walls(path: Path) -> tuple[tuple[LayerWalls, ...], float]:
    """Read ``walls.json`` back: the layers with their loops, and the bead width."""
    data = _read_document(Path(path), WALLS_FORMAT, "walls", f"{path}: no such file")
    try:
        walls = []
        for entry in data["layers"]:
            outline = MultiPolygon([Polygon(rings[0], rings[1:]) for rings in entry["outline"]])
            layer = Layer(index=int(entry["index"]), z=float(entry["z"]), height=float(entry["height"]), outline=outline)
            loops = tuple(
                Loop(
                    layer=layer.index,
                    island=int(l["island"]),
                    wall=int(l["wall"]),
                    hole=bool(l["hole"]),
                    points=np.asarray(l["points"], dtype=np.float64).reshape(-1, 2),
                )
                for l in entry["loops"]
            )
            walls.append(LayerWalls(layer=layer, loops=loops))
        return tuple(walls), float(data["bead_width"])
    except (KeyError, TypeError, ValueError) as exc:
        raise MsliceError(f"{path}: malformed walls file ({type(exc).__name__}: {exc})") from None


SCHEDULE_COLUMNS = (
    ("t", 6), ("x", 5), ("y", 5), ("theta", 7), ("v", 5), ("omega", 7), ("phi", 7), ("z", 5),
    ("nozzle_x", 5), ("nozzle_y", 5), ("feed", 6),
)
"""Numeric schedule columns and the decimals each is written with."""


SCHEDULE_RESOLUTION = {name: 10.0**-digits for name, digits in SCHEDULE_COLUMNS}
"""Rounding step of each written column, for the checker."""


def quantize(traj: Trajectory) -> Trajectory:
    """Round the trajectory to the precision of its schedule file, so that checks see what is written.

    Rounds the arrays in place (a long schedule is too large to copy) and returns the same trajectory.
    """
    for name, digits in SCHEDULE_COLUMNS:
        column = getattr(traj, name)
        np.round(column, digits, out=column)
        column += 0.0
    return traj


def schedule_csv(traj: Trajectory) -> Callable[[BinaryIO], None]:
    """``robotN.schedule.csv``: a header row, then one row per sample of the shared clock.

    Returned as a writer that formats the rows in blocks, so that a schedule
    of millions of rows never sits in memory as text.
    """
    names = [name for name, _ in SCHEDULE_COLUMNS] + ["extruding", "layer", "motion"]
    fmt = ",".join(f"%.{digits}f" for _, digits in SCHEDULE_COLUMNS) + ",%d,%d,%s"

    def write(out: BinaryIO, block: int = 65536) -> None:
        out.write((",".join(names) + "\n").encode("ascii"))
        for start in range(0, len(traj.t), block):
            rows = slice(start, start + block)
            columns = [(np.round(getattr(traj, name)[rows], digits) + 0.0).tolist() for name, digits in SCHEDULE_COLUMNS]
            columns += [traj.extruding[rows].tolist(), traj.layer[rows].tolist(), [MOTIONS[m] for m in traj.motion[rows].tolist()]]
            out.write(("\n".join(fmt % row for row in zip(*columns)) + "\n").encode("ascii"))

    return write


def read_schedule(path: Path) -> Trajectory:
    """Read ``robotN.schedule.csv`` back (for ``mslice check``)."""
    names = [name for name, _ in SCHEDULE_COLUMNS] + ["extruding", "layer", "motion"]
    try:
        with open(path, encoding="ascii") as f:
            header = f.readline().strip().split(",")
    except FileNotFoundError:
        raise MsliceError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MsliceError(f"{path}: cannot read: {exc}") from None
    if header != names:
        raise MsliceError(f"{path}: not an mslice schedule (header {','.join(header[:4])}...)")
    count = len(SCHEDULE_COLUMNS)
    try:
        numbers = np.loadtxt(path, delimiter=",", skiprows=1, usecols=range(count + 2), ndmin=2)
        kinds = np.loadtxt(path, delimiter=",", skiprows=1, usecols=[count + 2], dtype=str, ndmin=1)
        motion = np.array([MOTIONS.index(k) for k in kinds], dtype=np.int8) if len(kinds) else np.zeros(0, np.int8)
    except ValueError as exc:
        raise MsliceError(f"{path}: malformed schedule ({exc})") from None
    if len(numbers) == 0:
        raise MsliceError(f"{path}: the schedule has no rows")
    extruding = numbers[:, count].astype(np.int8)
    layer = numbers[:, count + 1].astype(np.int64)
    rows = numbers
    columns = {name: numbers[:, i] for i, (name, _) in enumerate(SCHEDULE_COLUMNS)}
    return Trajectory(extruding=extruding, layer=layer, motion=motion, move=np.zeros(len(rows), dtype=np.int64), **columns)


def read_job(jobdir: Path) -> tuple[dict, tuple[LayerWalls, ...], float, dict[str, bytes]]:
    """A job directory's ``job.json``, its walls, bead width, and the bytes of the files slicing wrote."""
    jobdir = Path(jobdir)
    job = _read_document(jobdir / "job.json", JOB_FORMAT, "job",
                         f"{jobdir}: not a job directory (no job.json); make one with mslice slice")
    walls, bead = read_walls(jobdir / "walls.json")
    kept = {}
    for name in job.get("slice_files", job.get("files", [])):
        try:
            kept[name] = (jobdir / name).read_bytes()
        except OSError as exc:
            raise MsliceError(f"{jobdir / name}: cannot read: {exc.strerror}") from None
    return job, walls, bead, kept


TRACK_COLUMNS = (("frame", 0), ("t", 6), ("x", 4), ("y", 4), ("theta", 7), ("u", 4), ("v", 4), ("angle", 7))
"""Pattern track columns and their decimals."""


def track_csv(track: Track) -> Callable[[BinaryIO], None]:
    """``robotN.pattern.csv``: a header row, then one row per projector frame."""
    fmt = ",".join("%d" if digits == 0 else f"%.{digits}f" for _, digits in TRACK_COLUMNS)

    def write(out: BinaryIO, block: int = 65536) -> None:
        out.write((",".join(name for name, _ in TRACK_COLUMNS) + "\n").encode("ascii"))
        for start in range(0, len(track.t), block):
            rows = slice(start, start + block)
            columns = [(np.round(getattr(track, name)[rows], digits) + 0.0).tolist() if digits else
                       getattr(track, name)[rows].tolist() for name, digits in TRACK_COLUMNS]
            out.write(("\n".join(fmt % row for row in zip(*columns)) + "\n").encode("ascii"))

    return write


def read_track(path: Path) -> Track:
    """Read ``robotN.pattern.csv`` back."""
    names = [name for name, _ in TRACK_COLUMNS]
    try:
        with open(path, encoding="ascii") as f:
            header = f.readline().strip().split(",")
        if header != names:
            raise MsliceError(f"{path}: not an mslice pattern track")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except FileNotFoundError:
        raise MsliceError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise MsliceError(f"{path}: cannot read the pattern track: {exc}") from None
    return Track(*(data[:, i].astype(np.int64) if i == 0 else data[:, i] for i in range(len(names))))
