"""The controller's files: ``robotN.schedule.csv`` (one row per tick of the shared clock) and
``robotN.pattern.csv`` (one row per projector frame), written and read back (docs/plan-format.md)."""

from __future__ import annotations

from pathlib import Path
from typing import BinaryIO, Callable

import numpy as np

from ..errors import MsliceError
from ..motion.moves import MoveKind
from ..motion.timing import Trajectory
from ..projector.pattern import Track

LABELS = [kind.label for kind in MoveKind]
"""The ``motion`` column's names, by code."""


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
            columns += [traj.extruding[rows].tolist(), traj.layer[rows].tolist(), [LABELS[m] for m in traj.motion[rows].tolist()]]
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
        motion = np.array([MoveKind.from_label(k) for k in kinds], dtype=np.int8) if len(kinds) else np.zeros(0, np.int8)
    except ValueError as exc:
        raise MsliceError(f"{path}: malformed schedule ({exc})") from None
    if len(numbers) == 0:
        raise MsliceError(f"{path}: the schedule has no rows")
    extruding = numbers[:, count].astype(np.int8)
    layer = numbers[:, count + 1].astype(np.int64)
    rows = numbers
    columns = {name: numbers[:, i] for i, (name, _) in enumerate(SCHEDULE_COLUMNS)}
    return Trajectory(extruding=extruding, layer=layer, motion=motion, move=np.zeros(len(rows), dtype=np.int64), **columns)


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

