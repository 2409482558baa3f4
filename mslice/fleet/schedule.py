"""Put every robot's moves on the shared clock, keeping layer order and the robots apart.

Each robot's moves come in blocks (a path's moves up to each of its corners,
the travel to a path, a trip home), each starting and ending at rest with
the nozzle not extruding: the safe points where a robot may wait. Blocks are
placed in the order they can start, each as early as allowed:

- layer order: a robot's first block of a layer starts only when every
  robot whose work in the layer below lies under it (the neighbours at its
  junctions, or the robot that printed its island there) has finished that
  layer (:mod:`mslice.fleet.order`);
- step: robots sharing a loop start printing each pass over it together,
  when the last of them has finished the pass before and travelled to this
  one (a robot with a shorter way sets out later), so that they go round
  together, each leaving a junction before its neighbour arrives there;
- separation: the robot waits at the block's start for the least time that
  keeps its shapes (base disc, arm capsule) the safety distance from every
  other robot, and its pattern dots off their bodies and theirs off its own,
  throughout the wait, the block and HORIZON after it
  (:mod:`mslice.fleet.separation`). The others run as placed, then (a guess,
  checked when they are placed) their next blocks as soon as they may, then
  stand; where that finds no way, they stand at once. A robot that walked
  into a spot it can neither hold nor leave has its previous block undone and
  made to wait longer (BACKOFF, up to MAX_BACKOFF).

The checker verifies the result again on every sample of the written
schedules, and the CLI refuses a plan that fails it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

from ..constants import SAME_TIME
from ..errors import MsliceError
from ..motion.move import Pose
from ..motion.timing import TimedMoves
from ..robot.identity import RobotId
from .blocks import Block
from .order import resting_order, step_order
from .separation import HORIZON, Shapes, delay_for
from .timeline import Hold, Timeline, chain, lead, timed_moves

BACKOFF = 15.0
"""Extra wait (s) given to a robot's previous block each time it walked into a dead end."""

MAX_BACKOFF = 600.0
"""Most extra wait (s) backtracking gives one block."""

LOOK_AHEAD = 2
"""How many of its next blocks a robot's block must leave room for (run right after it), where that is possible."""


@dataclass(frozen=True)
class AddedWait:
    """A wait the scheduler added: which robot, when it starts, how long, where the robot stands, why."""

    robot: RobotId
    t: float
    duration: float
    x: float
    y: float
    reason: str


def _numbers(robots) -> str:
    """``1, 3``: the robots' numbers for a message."""
    return ", ".join(str(r.number) for r in robots)


@dataclass(frozen=True, eq=False)
class Schedule:
    """Every robot's timed moves on the shared clock (waits included) and the waits added."""

    timed: tuple[TimedMoves, ...]
    waits: tuple[AddedWait, ...]


class Dependency(NamedTuple):
    """A block that another robot's block keeps to: this one starts ``shift`` s after that one ends (layer order),
    or after that robot sets out on its next block (step)."""

    robot: int
    block: int
    shift: float


@dataclass(frozen=True, order=True)
class _Ready:
    """A robot's next block that may be placed: from when, and the robots it waits for."""

    earliest: float
    robot: int
    below: tuple[RobotId, ...]
    """Waited for by layer order."""
    beside: tuple[RobotId, ...]
    """Kept in step with."""


@dataclass(frozen=True)
class _Placement:
    """What placing one block changed, to undo it: the robot's run before it and how many waits there were."""

    robot: int
    block: int
    end: float
    placed: int
    layer_end: dict
    holds: int
    added: int


def schedule(blocks: Sequence[Sequence[Block]], timed: Sequence[Sequence[TimedMoves]], homes: Sequence[Pose],
             shapes: Shapes, bead_width: float, in_step: bool = True) -> Schedule:
    """Every robot's blocks on one clock, with the waits that keep layer order and the robots apart.

    Layer order (see :func:`mslice.fleet.order.resting_order`): a block that
    prints on another robot's wall of the layer below starts after that
    robot's block there ends, and no robot starts a layer before every other
    has finished the one two below (travel, lifted by z_hop, clears one layer
    of difference). Where no robot's next block can be placed (one has walked
    into a spot it can neither leave nor hold), the placements back to that
    robot's previous block are undone and that block made to wait BACKOFF
    longer, up to MAX_BACKOFF. Raises :class:`MsliceError` where that finds
    no way either.
    """
    return _Scheduler(blocks, timed, homes, shapes, bead_width, in_step).run()


class _Scheduler:
    """The state of one scheduling: every robot's timeline, what each block waits for, and what was placed."""

    def __init__(self, blocks, timed, homes, shapes: Shapes, bead_width: float, in_step: bool):
        self.blocks, self.timed, self.shapes = blocks, timed, shapes
        self.fleet = [Timeline(t, h) for t, h in zip(timed, homes)]
        self.rests = [[tuple(Dependency(q, c, shapes.lag) for q, c in after) for after in robot_rests]
                      for robot_rests in resting_order(blocks, bead_width)]
        self.steps = [[() for _ in robot_blocks] for robot_blocks in blocks]
        if in_step:
            # Each starts printing the pass when the others are expected to: its lead (travel to the pass) set against theirs.
            leads = [[lead(t) for t in robot_timed] for robot_timed in timed]
            self.steps = [[tuple(Dependency(q, c, leads[q][c + 1] - leads[r][b]) for q, c in after)
                           for b, after in enumerate(robot_steps)] for r, robot_steps in enumerate(step_order(blocks))]
        self.deps = [[a + b for a, b in zip(robot_rests, robot_steps)]
                     for robot_rests, robot_steps in zip(self.rests, self.steps)]
        self.holds: list[list[Hold]] = [[] for _ in self.fleet]
        self.added: list[AddedWait] = []
        self.upto = [0] * len(self.fleet)
        self.history: list[_Placement] = []
        self.held_back: dict[tuple[int, int], float] = {}
        """Least wait (s) backtracking asks of a robot's block."""

    def run(self) -> Schedule:
        while True:
            ready = self._ready()
            if not ready:
                break
            found, failure = self._first_that_fits(ready)
            if found is None:
                self._back_off(ready[0].robot, failure)
                continue
            self._place(*found)
        reach = self.shapes.kinematics.reach
        return Schedule(tuple(timed_moves(robot, holds, reach) for robot, holds in zip(self.fleet, self.holds)),
                        tuple(self.added))

    def _ready(self) -> list[_Ready]:
        """Every robot's next block whose dependencies are placed, soonest first."""
        found = [self._earliest(r) for r in range(len(self.fleet)) if self.upto[r] < len(self.blocks[r])]
        return sorted(e for e in found if e is not None)

    def _first_that_fits(self, ready: Sequence[_Ready]) -> tuple[tuple | None, MsliceError | None]:
        """The first ready block a wait keeps clear, with the wait and the robot that forced it; else None and the
        first refusal. Each is tried first with the others running their next blocks as expected and its own next
        blocks clear too (so that it does not stop where it can neither hold nor go on), then alone, then with the
        others standing."""
        starts = {c.robot: c.earliest for c in ready}
        failure = None
        modes = [(c, True, k) for k in range(LOOK_AHEAD, -1, -1) for c in ready] + [(c, False, 0) for c in ready]
        for candidate, expecting, ahead in modes:
            r = candidate.robot
            if self.upto[r] + ahead >= len(self.blocks[r]):
                continue
            block = self._with_next(candidate, starts, expecting, ahead)
            self._expect(r, starts, expecting, candidate.earliest + block.duration + HORIZON, candidate.earliest)
            try:
                delay, other = delay_for(r, block, candidate.earliest, self.fleet, self.shapes,
                                         self.held_back.get((r, self.upto[r]), 0.0))
                return (candidate, delay, other), None
            except MsliceError as exc:
                failure = failure or exc
        return None, failure

    def _with_next(self, candidate: _Ready, starts: dict, expecting: bool, ahead: int) -> TimedMoves:
        """The candidate's block with its ``ahead`` next blocks after it, each started when what it waits for is
        expected to end."""
        r, earliest = candidate.robot, candidate.earliest
        block = self.timed[r][self.upto[r]]
        for k in range(1, ahead + 1):
            self._expect(r, starts, expecting, earliest + block.duration + HORIZON, earliest)
            ends = [e for d in self.deps[r][self.upto[r] + k] for e in [self.fleet[d.robot].expected_end(d.block) + d.shift]
                    if math.isfinite(e)]
            block = chain(block, self.timed[r][self.upto[r] + k], max(ends + [earliest + block.duration]) - earliest)
        return block

    def _back_off(self, stuck: int, failure: MsliceError) -> None:
        """Undo the placements back to robot ``stuck``'s previous block and make that block wait BACKOFF longer."""
        back = next((k for k in range(len(self.history) - 1, -1, -1) if self.history[k].robot == stuck), None)
        if back is None or self.held_back.get((stuck, self.upto[stuck] - 1), 0.0) + BACKOFF > MAX_BACKOFF:
            raise failure
        while len(self.history) > back:
            undone = self.history.pop()
            self.fleet[undone.robot].rewind(undone.placed, undone.end, undone.layer_end)
            del self.holds[undone.robot][undone.holds:]
            del self.added[undone.added:]
            self.upto[undone.robot] = undone.block
        key = (stuck, self.upto[stuck])
        self.held_back[key] = self.held_back.get(key, 0.0) + BACKOFF

    def _place(self, candidate: _Ready, delay: float, other: int) -> None:
        """Fix the candidate's block to start after ``delay`` (forced by robot index ``other``, -1 none), noting why
        it waits."""
        r = candidate.robot
        robot, b = self.fleet[r], self.upto[r]
        self.history.append(_Placement(r, b, robot.end, robot.placed, dict(robot.layer_end), len(self.holds[r]),
                                       len(self.added)))
        x, y = robot.pose[:2]
        layer = self.blocks[r][b].moves[0].layer
        if candidate.earliest > robot.end + SAME_TIME:
            below, beside = candidate.below, candidate.beside
            reason = (f"layer order: layer {layer} rests on robot {_numbers(below)}'s work in the layer below"
                      if below else f"in step with robot{'s' if len(beside) > 1 else ''} {_numbers(beside)} "
                      "on the loop they share: they start printing the pass together")
            self.added.append(AddedWait(RobotId(r), robot.end, candidate.earliest - robot.end, x, y, reason))
        if delay > 0:
            self.added.append(AddedWait(RobotId(r), candidate.earliest, delay, x, y,
                                        f"{RobotId(other).name} would otherwise come within the safety distance "
                                        "(or a pattern onto the other robot)" if other >= 0 else
                                        "held back: going on sooner led it where it could neither hold nor go on"))
        start = candidate.earliest + delay
        if start > robot.end + SAME_TIME:
            self.holds[r].append(Hold(robot.placed, start - robot.end))
        robot.place(b, start)
        robot.block_start[b] = start
        robot.block_end[b] = robot.end
        if self.blocks[r][b].position >= 0:
            robot.layer_end[self.blocks[r][b].position] = robot.end
        self.upto[r] += 1

    def _expect(self, r: int, starts: dict, expecting: bool, until: float, at: float) -> None:
        """Every robot but r expected to run its next blocks from when it may start them (``expecting``; else to
        stand) until one ends after ``until``: at ``starts`` where it may now, else when the blocks its next one
        waits for are expected to end, r's own run back to back from ``at``."""
        fleet = self.fleet
        others = [q for q in range(len(fleet)) if q != r]
        if not expecting:
            for q in others:
                fleet[q].expect(math.inf, until)
            return
        fleet[r].expect(at, until)
        for q in others:
            fleet[q].expect(starts.get(q, math.inf), until)
        for q in others:
            if q in starts or self.upto[q] >= len(self.deps[q]):
                continue
            ends = [fleet[d.robot].expected_end(d.block) + d.shift for d in self.deps[q][self.upto[q]]]
            if ends:
                fleet[q].expect(max([fleet[q].end] + ends), until)

    def _earliest(self, r: int) -> _Ready | None:
        """When robot r's next block may start for layer order and step, and whom it waits for; None until they are
        placed. A layer-order dependency starts this block after that block ends; a step dependency ``shift`` after
        that robot's next block does (or may: when that block ends)."""
        fleet, upto, index = self.fleet, self.upto, self.upto[r]
        block = self.blocks[r][index]
        start = fleet[r].end
        waited, beside = set(), set()
        for after, whom, in_step in ((self.rests[r][index], waited, False), (self.steps[r][index], beside, True)):
            for q, other, shift in after:
                if upto[q] <= other:
                    return None
                # In step: when the other sets out on the pass, where it has; else when it may.
                end = fleet[q].block_start[other + 1] if in_step and upto[q] > other + 1 else fleet[q].block_end[other]
                if end + shift > start + SAME_TIME:
                    start = end + shift
                    whom.add(RobotId(q))
        if block.opens_layer and block.position >= 2:
            lag = block.position - 2
            for q in range(len(fleet)):
                if q == r:
                    continue
                if upto[q] < len(self.blocks[q]) and 0 <= self.blocks[q][upto[q]].position <= lag:
                    return None
                if fleet[q].layer_end.get(lag, 0.0) > start + SAME_TIME:
                    start = fleet[q].layer_end[lag]
                    waited.add(RobotId(q))
        return _Ready(start, r, tuple(sorted(waited)), tuple(sorted(beside - waited)))
