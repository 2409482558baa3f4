"""The controller's files: ``robotN.schedule.csv`` (one row per tick of the shared clock) and
``robotN.pattern.csv`` (one row per projector frame), written and read back (docs/plan-format.md)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Callable, Sequence

import numpy as np

from ...constants import LARGEST_VALUE
from ...errors import MsliceError
from ...motion.kinematics import twist_columns
from ...motion.move import MoveKind
from ...motion.timing import Trajectory
from ...profile import Profile
from ...projector.pattern import Track
from ...robot.kinematics import kinematics_for
from .csvtext import csv_writer, fixed, labelled
from ..files import input_bytes

LABELS = [kind.label for kind in MoveKind]
"""The ``motion`` column's names, by code."""


DIGITS = {"t": 6, "x": 5, "y": 5, "theta": 7, "v": 5, "v_side": 5, "omega": 7, "phi": 7, "z": 5, "nozzle_x": 5,
          "nozzle_y": 5, "feed": 6}
"""Every numeric schedule column and the decimals it is written with."""


def schedule_columns(twist: Sequence[str]) -> tuple[tuple[str, int], ...]:
    """The numeric columns of a schedule for a robot kind driven by the twist components ``twist`` (its
    :func:`~mslice.motion.kinematics.twist_columns`), with their decimals."""
    return tuple((name, DIGITS[name]) for name in ("t", "x", "y", "theta", *twist, "phi", "z", "nozzle_x", "nozzle_y",
                                                   "feed"))


def profile_twist(profile: Profile) -> tuple[str, ...]:
    """The velocity columns of the schedules of the robot kind ``profile`` names."""
    return twist_columns(kinematics_for(profile.robot))


SCHEDULE_RESOLUTION = {name: 10.0**-digits for name, digits in DIGITS.items()}
"""Rounding step of each written column, for the checker."""


def quantize(traj: Trajectory) -> Trajectory:
    """Round the trajectory to the precision of its schedule file, so that checks see what is written.

    Rounds the arrays in place (a long schedule is too large to copy) and returns the same trajectory.
    """
    for name, digits in DIGITS.items():
        column = getattr(traj, name)
        np.round(column, digits, out=column)
        column += 0.0
    return traj


def schedule_names(twist: Sequence[str]) -> tuple[str, ...]:
    """The schedule's columns in order, as its header row names them."""
    return tuple(name for name, _ in schedule_columns(twist)) + ("extruding", "layer", "motion")


def schedule_csv(traj: Trajectory, twist: Sequence[str], jobs: int = 1) -> Callable[[BinaryIO], None]:
    """``robotN.schedule.csv``: a header row, then one row per sample of the shared clock, the base's velocity as
    the twist components ``twist``, formatted in blocks on up to ``jobs`` processes."""
    columns = schedule_columns(twist)

    def cells(rows: slice) -> list[np.ndarray]:
        return [fixed(getattr(traj, name)[rows], digits) for name, digits in columns] + \
            [fixed(traj.extruding[rows], 0), fixed(traj.layer[rows], 0), labelled(traj.motion[rows], LABELS)]

    return csv_writer(schedule_names(twist), len(traj.t), cells, jobs)


TICK_SLACK = 1e-6
"""s. How far a row's time may be from its tick: times are written to 1e-6 s."""


def read_schedule(path: Path, sample_rate: float, twist: Sequence[str]) -> Trajectory:
    """Read ``robotN.schedule.csv`` back as a controller would, refusing what it could not run.

    The header must be exactly the documented one; every row has every column,
    every value is finite, ``extruding`` is 0 or 1, ``layer`` a whole number
    from -1 up, ``motion`` one of the documented kinds, and the rows stand on
    the tick of ``sample_rate`` (row k at k / sample_rate s) with none missing
    or repeated, the last at the schedule's end, at most a tick after the one
    before. The velocity columns are the twist components ``twist`` of the robot kind; the others are zero. A
    refusal names the file, the line and what is wrong.
    """
    columns, names = schedule_columns(twist), schedule_names(twist)
    table = _table(path, names, "schedule")
    rows = table.rows
    count = len(columns)
    numbers = csv_numbers(path, rows, names, count + 2)
    csv_finite(path, numbers, names)
    extruding, layer = numbers[:, count], numbers[:, count + 1]
    first_bad(path, (extruding != 0) & (extruding != 1), lambda i: f"extruding is {extruding[i]:g}, not 0 or 1")
    first_bad(path, (layer != np.round(layer)) | (layer < -1), lambda i: f"layer is {layer[i]:g}, not a whole number "
               "from -1 up")
    codes = _labels(table, LABELS)
    first_bad(path, codes < 0, lambda i: f"motion {rows[i][rows[i].rfind(',') + 1:]!r} is none of "
              f"{', '.join(LABELS)}")
    t = numbers[:, 0]
    dt = 1.0 / sample_rate
    ticks = np.arange(len(t)) * dt
    off = np.abs(t - ticks) > TICK_SLACK
    if len(t) > 1:
        # The last row is the schedule's end: after the tick before it, at most a tick later.
        off[-1] = not (TICK_SLACK < t[-1] - t[-2] <= dt + TICK_SLACK)
    first_bad(path, off, lambda i: (f"t = {t[i]:.6f} s where the {1 / dt:g} Hz clock's tick is {ticks[i]:.6f} s: a row "
                                     "is missing or repeated before it" if i < len(t) - 1 else
                                     f"t = {t[i]:.6f} s does not end the schedule (the row before is at {t[i - 1]:.6f} s)"))
    motion = np.array([MoveKind.from_label(label) for label in LABELS], dtype=np.int8)[codes]
    values = {name: np.zeros(len(t)) for name in DIGITS}
    values.update((name, numbers[:, i].copy()) for i, (name, _) in enumerate(columns))
    return Trajectory(extruding=extruding.astype(np.int8), layer=layer.astype(np.int64), motion=motion,
                      move=np.zeros(len(t), dtype=np.int64), **values)


def csv_rows(path: Path, names: Sequence[str], what: str, crlf: bool = False) -> list[str]:
    """The data rows of one of our CSV files, its header checked, every row holding every column. ``crlf``: a file
    a person writes, whose lines may end in CR LF (as Windows editors and spreadsheets save them)."""
    return _table(path, names, what, crlf).rows


@dataclass(frozen=True, eq=False)
class _Table:
    """A CSV file's data rows, and their text's bytes: where each row's last column starts and where it ends."""

    rows: list[str]
    text: np.ndarray
    last: np.ndarray
    ends: np.ndarray


def _table(path: Path, names: Sequence[str], what: str, crlf: bool = False) -> _Table:
    """:func:`csv_rows`, with where each row's last column is in the rows' text."""
    try:
        text = input_bytes(path, what).decode("ascii")
    except UnicodeDecodeError as exc:
        raise MsliceError(f"{path}: not an mslice {what}: byte {exc.start} is not text") from None
    if crlf:
        text = text.replace("\r\n", "\n")
    elif "\r" in text.partition("\n")[0]:
        raise MsliceError(f"{path}: not an mslice {what}: its lines end in CR LF (an editor or spreadsheet saved it); "
                          "mslice writes LF")
    if not text.endswith("\n"):
        raise MsliceError(f"{path}: the last line is cut short (the file does not end with a newline)")
    header, _, body = text.partition("\n")
    if header != ",".join(names):
        raise MsliceError(f"{path}: not an mslice {what}: the header is not {','.join(names[:4])},...")
    if not body:
        raise MsliceError(f"{path}: the {what} has no rows")
    rows = body[:-1].split("\n")
    raw = np.frombuffer(body.encode("ascii"), dtype=np.uint8)
    ends = np.flatnonzero(raw == ord("\n"))
    commas = np.flatnonzero(raw == ord(","))
    before = np.searchsorted(commas, ends)
    counts = np.diff(before, prepend=0)
    wrong = np.flatnonzero(counts != len(names) - 1)
    if len(wrong):
        i = int(wrong[0])
        found = "is blank" if not rows[i].strip() else f"has {counts[i] + 1} columns, not {len(names)}"
        raise MsliceError(f"{path}: line {i + 2} {found}")
    return _Table(rows, raw, commas[before - 1] + 1, ends)


def _labels(table: _Table, labels: Sequence[str]) -> np.ndarray:
    """Which of ``labels`` each row's last column is (its index), -1 for none."""
    length = table.ends - table.last
    codes = np.full(len(length), -1, dtype=np.int64)
    for code, label in enumerate(labels):
        rows = np.flatnonzero(length == len(label))
        same = np.ones(len(rows), dtype=bool)
        for k, byte in enumerate(label.encode("ascii")):
            same &= table.text[table.last[rows] + k] == byte
        codes[rows[same]] = code
    return codes


def csv_numbers(path: Path, rows: list[str], names: Sequence[str], columns: int) -> np.ndarray:
    """The first ``columns`` columns of the rows as numbers; a refusal names the line and column of a value that is
    not one."""
    try:
        return np.loadtxt(rows, delimiter=",", usecols=range(columns), comments=None, ndmin=2)
    except ValueError:
        for i, row in enumerate(rows):
            for name, value in zip(names[:columns], row.split(",")):
                try:
                    float(value)
                except ValueError:
                    raise MsliceError(f"{path}: line {i + 2}: {name} is {value!r}, not a number") from None
        raise


def csv_finite(path: Path, numbers: np.ndarray, names: Sequence[str]) -> None:
    """Refuse a value that is not finite, or larger than any plan holds (LARGEST_VALUE)."""
    bad = ~np.isfinite(numbers) | (np.abs(numbers) > LARGEST_VALUE)
    rows = np.flatnonzero(bad.any(axis=1))
    if len(rows):
        i = int(rows[0])
        column = int(np.flatnonzero(bad[i])[0])
        value = numbers[i, column]
        why = "not a finite number" if not np.isfinite(value) else f"larger than any plan holds ({LARGEST_VALUE:g})"
        raise MsliceError(f"{path}: line {i + 2}: {names[column]} is {value}, {why}")


def first_bad(path: Path, bad: np.ndarray, why) -> None:
    """Refuse the file at the first row where ``bad`` holds, saying ``why(row)``."""
    rows = np.flatnonzero(bad)
    if len(rows):
        raise MsliceError(f"{path}: line {int(rows[0]) + 2}: {why(int(rows[0]))}")


TRACK_COLUMNS = (("frame", 0), ("t", 6), ("x", 4), ("y", 4), ("theta", 7), ("u", 4), ("v", 4), ("angle", 7))
"""Pattern track columns and their decimals; with several projectors a last column, ``tile``, says which one draws
the frame (from 0, in the profile's order)."""

TILE_COLUMNS = (("tile", 0), ("blend", 4))
"""With several projectors: the one drawing the frame, and the share drawn by the one it is cross-fading to."""


def _track_columns(tiles: int) -> tuple[tuple[str, int], ...]:
    return TRACK_COLUMNS + (TILE_COLUMNS if tiles > 1 else ())


def track_csv(track: Track, tiles: int = 1, jobs: int = 1) -> Callable[[BinaryIO], None]:
    """``robotN.pattern.csv`` of a floor lit by ``tiles`` projectors: a header row, then one row per projector frame
    (formatted on up to ``jobs`` processes)."""
    columns = _track_columns(tiles)
    return csv_writer([name for name, _ in columns], len(track.t),
                      lambda rows: [fixed(getattr(track, name)[rows], digits) for name, digits in columns], jobs)


def read_track(path: Path, frame_rate: float, tiles: int = 1) -> Track:
    """Read ``robotN.pattern.csv`` back as a projector would: the documented header, every value finite, frames
    numbered 0, 1, 2, ... each at frame / ``frame_rate`` s, each drawn by one of the ``tiles`` projectors. A refusal
    names the file, the line and what is wrong."""
    names = tuple(name for name, _ in _track_columns(tiles))
    rows = csv_rows(path, names, "pattern track")
    data = csv_numbers(path, rows, names, len(names))
    csv_finite(path, data, names)
    frame, t = data[:, 0], data[:, 1]
    first_bad(path, frame != np.arange(len(frame)), lambda i: f"frame {frame[i]:g} where frame {i} comes: frames "
               "are missing, repeated or out of order")
    first_bad(path, np.abs(t - frame / frame_rate) > TICK_SLACK,
               lambda i: f"t = {t[i]:.6f} s, but frame {i} shows at {i / frame_rate:.6f} s ({frame_rate:g} Hz)")
    if tiles > 1:
        tile, blend = data[:, -2], data[:, -1]
        first_bad(path, (tile != np.round(tile)) | (tile < 0) | (tile >= tiles),
                  lambda i: f"tile {tile[i]:g}: the profile has projectors 0 to {tiles - 1}")
        first_bad(path, (blend < 0) | (blend >= 1), lambda i: f"blend {blend[i]:g}: a share from 0 to below 1")
        return Track(frame.astype(np.int64), *(data[:, i].copy() for i in range(1, len(names) - 2)),
                     tile.astype(np.int64), blend.copy())
    return Track(frame.astype(np.int64), *(data[:, i].copy() for i in range(1, len(names))))
