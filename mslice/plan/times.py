"""Print times the planner reasons with before it schedules: how long each loop takes along its length (for the
partition's equal-time cuts), and how long one robot alone would take (the reference for the speedup)."""

from __future__ import annotations

import hashlib
import math
import pickle
from typing import Sequence

import numpy as np

from .. import __version__
from ..fleet.blocks import plan_moves
from ..fleet.islands import TimeProfile
from ..fleet.partition import partition
from ..motion.corners import sweep_left_out
from ..motion.loops import loop_moves
from ..motion.moves import MoveKind, Pose
from ..motion.path import PrintSettingsForMotion
from ..motion.timing import Limits, TimedMoves, time_all, time_moves
from ..robot.kinematics import DiffDriveArm
from ..slicing.walls import LayerWalls, Loop


def loop_times(kin: DiffDriveArm, settings: PrintSettingsForMotion, limits: Limits,
               known: dict | None = None) -> TimeProfile:
    """Time profiles of loops for the partition: planned and timed as one robot prints them whole (``known``: the
    moves' profiles planned before, see :func:`~mslice.motion.timing.time_moves`).

    Layers of a prism repeat the same loops, so profiles are kept by loop shape.
    """
    cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    def times(loop: Loop) -> tuple[np.ndarray, np.ndarray]:
        key = (loop.layer == 0, loop.hole, loop.points.tobytes())
        if key not in cache:
            moves = loop_moves(loop, 1.0, 1.0, kin, settings, 0.0, (-0.5 if loop.hole else 0.5) * math.pi)
            cache[key] = _along(loop, time_moves(moves, limits, known))
        return cache[key]

    return times


def _along(loop: Loop, timed: TimedMoves) -> tuple[np.ndarray, np.ndarray]:
    """Distance along the loop and time reached at every move boundary, from its first printing move on.

    Distance grows by the length of each printing move (overprint passes go
    back and forth, corner moves stand still, a fixed-arm sweep passes the
    wall it rounds off); the heading set-up before the first printing move
    belongs to the travel there, not to the loop.
    """
    moves = timed.moves
    first = next(k for k, m in enumerate(moves) if m.extruding)
    advance = [m.length if m.kind == MoveKind.PRINT else sweep_left_out(m) if m.kind == MoveKind.SWEEP else 0.0
               for m in moves[first:]]
    s = np.concatenate([[0.0], np.cumsum(advance)])
    ends = np.array([timed.starts[k] + timed.profiles[k].duration for k in range(first, len(moves))])
    t = np.concatenate([[0.0], ends - timed.starts[first]])
    return s * (loop.length / s[-1]), t


def single_robot_key(walls: Sequence[LayerWalls], kin: DiffDriveArm, settings: PrintSettingsForMotion,
                     limits: Limits, home: Pose) -> str:
    """A digest of everything :func:`single_robot_time` depends on (and of the mslice that plans it), so that a
    stored time is reused only for the same walls, robot, settings, limits and home."""
    digest = hashlib.sha256(__version__.encode())
    for lw in walls:
        digest.update(np.array([lw.layer.index, lw.layer.z, lw.layer.height]).tobytes())
        for loop in lw.loops:
            digest.update(np.array([loop.island, loop.wall, loop.hole]).tobytes())
            digest.update(np.ascontiguousarray(loop.points, dtype=np.float64).tobytes())
    digest.update(pickle.dumps((kin, settings, limits, home), protocol=4))
    return digest.hexdigest()


def single_robot_time(walls: Sequence[LayerWalls], kin: DiffDriveArm, settings: PrintSettingsForMotion, limits: Limits,
                      home: Pose, jobs: int = 1, known: dict | None = None) -> float:
    """How long one robot alone would take: the reference for the speedup (its moves timed on up to ``jobs``
    processes, reusing the profiles ``known``)."""
    alone = partition(walls, 1, lambda loop: (np.zeros(1), np.zeros(1)), None, [home.base])
    blocks = plan_moves(walls, alone.work, kin, settings, [home])[0][0]
    return float(sum(timed.duration for timed in time_all([b.moves for b in blocks], limits, jobs, known)))

