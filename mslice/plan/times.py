"""Print times the planner reasons with before it schedules: how long each loop takes along its length (for the
partition's equal-time cuts), and how long one robot alone would take (the reference for the speedup)."""

from __future__ import annotations

import dataclasses
import hashlib
import math
import pickle
from typing import Sequence

import numpy as np
import shapely

from .. import __version__
from ..constants import SAME_POINT
from ..fleet.blocks import plan_moves
from ..fleet.islands import TimeProfile
from ..fleet.partition import partition
from ..geometry import closed, vertex_turns
from ..motion.corners import sweep_left_out
from ..motion.kinematics import Kinematics
from ..motion.loops import loop_moves
from ..motion.move import MoveKind, Pose
from ..motion.path import PrintSettingsForMotion, whole
from ..motion.timing import Limits, TimedMoves, time_all, time_moves
from ..slicing.walls import CORNER_ANGLE, LayerWalls, Loop, best_corner, start_at


def least_work(walls: Sequence[LayerWalls], limits: Limits) -> float:
    """A time (s) that the robots printing ``walls`` spend in all at least, whoever prints what and however the
    work is split: a proof, under the motion every plan is made of, of a lower bound on the makespan (this over N).

    The nozzle lays each loop no faster than its layer's print speed. And the base drives parallel to the wall it
    prints, its arm across it, so its heading turns through every corner of the loop at no more than
    ``max_angular_speed``; by the short way round, since it may print the next edge driving backwards (a turn of
    a, or pi - a). The two may overlap (a base turning as it drives round a curve), so each loop counts the
    longer of the two; the pieces of a shared loop take at least as long in all."""
    total = 0.0
    for lw in walls:
        cap = limits.first_layer_speed if lw.layer.index == 0 else limits.print_speed
        for loop in lw.loops:
            turns = np.abs(vertex_turns(loop.points))
            heading = float(np.minimum(turns, math.pi - turns).sum())
            total += max(loop.length / cap, heading / limits.max_angular_speed)
    return total


def loop_times(kin: Kinematics, settings: PrintSettingsForMotion, limits: Limits,
               known: dict | None = None, from_corner: bool = True) -> TimeProfile:
    """Time profiles of loops for the partition: planned and timed as one robot prints them whole (``known``: the
    moves' profiles planned before, see :func:`~mslice.motion.timing.time_moves`).

    A loop printed whole from a seam at a corner leaves that corner's turn out. With ``from_corner``, such a loop is
    timed from its best corner (:func:`~mslice.slicing.walls.best_corner`), whichever corner its seam is at, so that
    the partition's cuts do not move with the seams (robots sharing a loop print it in arcs, where the seam plays no
    part); else from its seam.

    Layers of a prism repeat the same loops, so profiles are kept by loop shape.
    """
    cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    def times(loop: Loop) -> tuple[np.ndarray, np.ndarray]:
        key = (loop.layer == 0, loop.hole, loop.points.tobytes())
        if key not in cache:
            origin = corner_origin(loop) if from_corner else loop.points[0]
            turned = dataclasses.replace(loop, points=start_at(loop.points, origin, 0.0))
            moves = loop_moves(whole(turned), 1.0, 1.0, kin, settings, 0.0, (-0.5 if loop.hole else 0.5) * math.pi)
            s, t = _along(turned, time_moves(moves, limits, known))
            if np.linalg.norm(origin - loop.points[0]) > SAME_POINT:
                s, t = _from_seam(s, t, float(shapely.line_locate_point(shapely.linearrings(closed(loop.points)),
                                                                        shapely.points(origin))))
            cache[key] = (s, t)
        return cache[key]

    return times


def corner_origin(loop: Loop) -> np.ndarray:
    """Where :func:`loop_times` times a loop from: its best corner where its seam is at a corner, else its seam."""
    at_corner = abs(float(vertex_turns(loop.points)[0])) > CORNER_ANGLE
    return best_corner(loop.points) if at_corner else loop.points[0]


def _from_seam(s: np.ndarray, t: np.ndarray, origin: float) -> tuple[np.ndarray, np.ndarray]:
    """A loop's time profile measured from a point ``origin`` mm along it, re-measured from its seam: time runs on
    round the loop past the point where the profile began."""
    length, total = float(s[-1]), float(t[-1])
    twice_s, twice_t = np.concatenate([s, s[1:] + length]), np.concatenate([t, t[1:] + total])
    begin = length - origin
    first = int(np.searchsorted(twice_s, begin, side="left"))
    last = int(np.searchsorted(twice_s, begin + length, side="left"))
    at = float(np.interp(begin, twice_s[first - 1:first + 1], twice_t[first - 1:first + 1])) \
        if twice_s[first] > begin else float(twice_t[first])
    inner = slice(first + (twice_s[first] <= begin), last)
    return (np.concatenate([[0.0], twice_s[inner] - begin, [length]]),
            np.concatenate([[0.0], twice_t[inner] - at, [total]]))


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


def single_robot_key(walls: Sequence[LayerWalls], kin: Kinematics, settings: PrintSettingsForMotion,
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


def single_robot_time(walls: Sequence[LayerWalls], kin: Kinematics, settings: PrintSettingsForMotion, limits: Limits,
                      home: Pose, jobs: int = 1, known: dict | None = None) -> float:
    """How long one robot alone would take: the reference for the speedup (its moves timed on up to ``jobs``
    processes, reusing the profiles ``known``)."""
    alone = partition(walls, 1, lambda loop: (np.zeros(1), np.zeros(1)), None, [home.base])
    blocks = plan_moves(walls, alone.work, kin, settings, [home])[0][0]
    return float(sum(timed.duration for timed in time_all([b.moves for b in blocks], limits, jobs, known)))

