"""One robot's blocks on the shared clock: those placed at their times, the rest expected to follow.

The scheduler keeps a :class:`Timeline` per robot. Blocks are placed one at
a time; the blocks after the last placed are expected back to back from a
given start (or, not expected, the robot stands), which is how the scheduler
guesses where robots about to move on will be.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from ..constants import SAME_TIME
from ..motion.move import Pose
from ..motion.moves import Wait
from ..motion.timing import TimedMoves, hold


class Hold(NamedTuple):
    """A wait the scheduler put in a robot's run: before move ``move`` (its index in the run), ``duration`` s."""

    move: int
    duration: float


class Timeline:
    """One robot's blocks on the clock: those placed at their times, the rest expected back to back after them."""

    def __init__(self, timed: Sequence[TimedMoves], home: Pose):
        self.moves = [m for tm in timed for m in tm.moves]
        self.profiles = [p for tm in timed for p in tm.profiles]
        durations = np.array([p.duration for p in self.profiles])
        self.offsets = np.concatenate([[0.0], np.cumsum(durations)])
        self.first = np.concatenate([[0], np.cumsum([len(tm.moves) for tm in timed])]).astype(int)
        self.begins = self.offsets[:-1].copy()
        self.begins[self.first[1] if len(self.first) > 1 else 0:] = math.inf
        self.placed = 0
        self.end = 0.0
        self.home = home
        self.layer_end: dict[int, float] = {}
        self.block_start: dict[int, float] = {}
        self.block_end: dict[int, float] = {-1: 0.0}

    @property
    def pose(self) -> tuple[float, ...]:
        """Where the robot stands after its placed moves: x, y, heading, arm angle, z."""
        if self.placed == 0:
            h = self.home
            return (h.x, h.y, h.theta, h.phi, h.z)
        last = self.moves[self.placed - 1]
        s = last.state(np.array([last.length]))
        return (float(s.x[0]), float(s.y[0]), float(s.theta[0]), float(s.phi[0]), float(s.z[0]))

    def place(self, block: int, start: float) -> None:
        """Fix block ``block`` (the next one) to start at ``start``; the one after it is expected right after it."""
        first, last = self.first[block], self.first[block + 1]
        self.begins[first:] = start + self.offsets[first:-1] - self.offsets[first]
        self.placed = last
        self.end = start + self.offsets[last] - self.offsets[first]
        self.begins[last:] = math.inf

    def rewind(self, placed: int, end: float, layer_end: dict[int, float]) -> None:
        """Undo placements back to the first ``placed`` moves, the run then ending at ``end``."""
        self.end, self.placed, self.layer_end = end, placed, layer_end
        self.begins[placed:] = math.inf

    def expect(self, start: float, until: float) -> None:
        """Expect the next blocks back to back from ``start`` until one ends after ``until``; then the robot stands."""
        block = int(np.searchsorted(self.first, self.placed))
        if block + 1 >= len(self.first):
            return
        first = self.first[block]
        self.begins[first:] = start + self.offsets[first:-1] - self.offsets[first]
        ends = start + self.offsets[self.first[block + 1:]] - self.offsets[first]
        over = np.flatnonzero(ends >= until)
        if len(over) and block + 2 + over[0] < len(self.first):
            self.begins[self.first[block + 1 + over[0]]:] = math.inf

    def expected_end(self, block: int) -> float:
        """When block ``block`` ends, as placed or expected (infinite: not expected to run; -1: the start)."""
        if block < 0:
            return 0.0
        last = self.first[block + 1] - 1
        return float(self.begins[last] + self.profiles[last].duration)

    @property
    def settled(self) -> float:
        """When the robot stops moving, as placed and expected."""
        finite = np.flatnonzero(np.isfinite(self.begins))
        if len(finite) == 0:
            return 0.0
        last = int(finite[-1])
        return float(self.begins[last] + self.profiles[last].duration)

    def poses(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        """Base x, y, heading and arm angle at increasing times ``t``, as placed and then as expected."""
        h = self.home
        return poses_at(self.moves, self.profiles, self.begins, t, (h.x, h.y, h.theta, h.phi))


def poses_at(moves, profiles, begins: np.ndarray, t: np.ndarray, rest) -> tuple[np.ndarray, ...]:
    """Poses of a run of moves starting at ``begins`` at times ``t``; ``rest`` (x, y, theta, phi) where none runs."""
    out = [np.full(len(t), float(v)) for v in rest[:4]]
    if not moves:
        return tuple(out)
    index = np.searchsorted(begins, t, side="right") - 1
    before = index < 0
    index = np.clip(index, 0, len(moves) - 1)
    bounds = np.searchsorted(index, np.arange(len(moves) + 1))
    for k in np.unique(index):
        rows = slice(bounds[k], bounds[k + 1])
        u, _, _ = profiles[k].at(t[rows] - begins[k])
        state = moves[k].state(u)
        for column, value in zip(out, (state.x, state.y, state.theta, state.phi)):
            column[rows] = value
    if before.any():
        first = moves[0].state(np.zeros(1))
        for column, value in zip(out, (first.x, first.y, first.theta, first.phi)):
            column[before] = value[0]
    return tuple(out)


def chain(one: TimedMoves, two: TimedMoves, at: float) -> TimedMoves:
    """Block ``two`` started ``at`` (s) after ``one`` starts (not before it ends), standing between."""
    moves, starts, profiles = list(one.moves), list(one.starts), list(one.profiles)
    gap = at - one.duration
    if gap > SAME_TIME:
        moves.append(standing(one.moves[-1], one.moves[-1].length, gap))
        starts.append(one.duration)
        profiles.append(hold(gap))
    return TimedMoves(tuple(moves) + two.moves, np.concatenate([starts, max(at, one.duration) + two.starts]),
                      tuple(profiles) + two.profiles)


def standing(move, u: float, duration: float) -> Wait:
    """A wait of ``duration`` where ``move`` stands at distance ``u`` along it."""
    s = move.state(np.array([u]))
    return Wait(move.layer, np.array([s.x[0], s.y[0]]), float(s.theta[0]), float(s.phi[0]), move.reach, float(s.z[0]),
                duration)


def lead(block: TimedMoves) -> float:
    """Time (s) from a block's start to its first extruding move (its whole duration where none extrudes)."""
    return float(next((t for m, t in zip(block.moves, block.starts) if m.extruding), block.duration))


def timed_moves(robot: Timeline, holds: Sequence[Hold], reach: float) -> TimedMoves:
    """The robot's placed moves with a Wait move wherever it stands between blocks (a robot with none stays home)."""
    moves, profiles = [], []
    at = dict(holds)
    for k, (move, profile) in enumerate(zip(robot.moves, robot.profiles)):
        if k in at:
            moves.append(standing(move, 0.0, at[k]))
            profiles.append(hold(at[k]))
        moves.append(move)
        profiles.append(profile)
    if not moves:
        h = robot.home
        moves, profiles = [Wait(-1, h.base, h.theta, h.phi, reach, h.z, 0.0)], [hold(0.0)]
    durations = np.array([p.duration for p in profiles])
    starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
    return TimedMoves(tuple(moves), starts, tuple(profiles))

