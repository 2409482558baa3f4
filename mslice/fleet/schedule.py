"""Put every robot's moves on the shared clock, keeping layer order and the robots apart.

Each robot's moves come in blocks (a path's moves up to each of its corners,
the travel to a path, a trip home), each starting and ending at rest with
the nozzle not extruding: the safe points where a robot may wait. Blocks are
placed in the order they can start, each as early as allowed:

- layer order: a robot's first block of a layer starts only when every
  robot whose work in the layer below lies under it (the neighbours at its
  junctions, or the robot that printed its island there) has finished that
  layer;
- step: robots sharing a loop start printing each pass over it together,
  when the last of them has finished the pass before and travelled to this
  one (a robot with a shorter way sets out later), so that they go round
  together, each leaving a junction before its neighbour arrives there;
- separation: the robot waits at the block's start for the least time that
  keeps its shapes (base disc, arm capsule) the safety distance from every
  other robot, and its pattern dots off their bodies and theirs off its own,
  throughout the wait, the block and HORIZON after it. The others run as
  placed, then (a guess, checked when they are placed) their next blocks as
  soon as they may, then stand; where that finds no way, they stand at once.
  A robot that walked into a spot it can neither hold nor leave has its
  previous block undone and made to wait longer (BACKOFF, up to MAX_BACKOFF).

Between scan samples a gap is taken to dip below the smaller sampled value
by a share (BETWEEN) of how far the shapes move (base travel plus arm
swing). The checker verifies the result again on every sample of the
written schedules, and the CLI refuses a plan that fails it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import shapely

from ..errors import MsliceError
from ..robot.kinematics import DiffDriveArm
from ..motion.loops import Block, Pose
from ..motion.moves import Wait
from ..motion.timing import TimedMoves, hold

SCAN_STEP = 0.25
"""Spacing (s) of the scheduler's look at the shared clock."""

BETWEEN = 0.1
"""Share of the motion between two scan samples by which a gap may dip below the smaller of its two sampled
values: smooth motion over a quarter second bends little. The checker verifies every 50 Hz sample."""

HORIZON = 30.0
"""How far (s) past a block's end other robots are expected to run their next blocks (then taken to stand)."""

BACKOFF = 15.0
"""Extra wait (s) given to a robot's previous block each time it walked into a dead end."""

MAX_BACKOFF = 600.0
"""Most extra wait (s) backtracking gives one block."""

LOOK_AHEAD = 2
"""How many of its next blocks a robot's block must leave room for (run right after it), where that is possible."""

MAX_WAIT = 4 * 3600.0
"""Longest wait (s) tried at one block before the conflict is called unresolvable."""

DOTS_MARGIN = 100.0
"""Robots whose centres are farther apart than their reach, pattern spread and this (mm) cannot cover each other's dots."""


@dataclass(frozen=True)
class AddedWait:
    """A wait the scheduler added: which robot, when it starts, how long, where the robot stands, why."""

    robot: int
    t: float
    duration: float
    x: float
    y: float
    reason: str


@dataclass(frozen=True, eq=False)
class Schedule:
    """Every robot's timed moves on the shared clock (waits included) and the waits added."""

    timed: tuple[TimedMoves, ...]
    waits: tuple[AddedWait, ...]


@dataclass(frozen=True, eq=False)
class Shapes:
    """What the scheduler keeps apart: robot shapes by the safety distance, pattern dots off other robots."""

    kinematics: DiffDriveArm
    safety: float
    dots: np.ndarray | None = None
    """Pattern dot centres in the robot frame (n, 2), mm; None: no patterns."""
    dot_radius: float = 0.0


class _Robot:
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
        return _poses(self.moves, self.profiles, self.begins, t, (h.x, h.y, h.theta, h.phi))


def _poses(moves, profiles, begins: np.ndarray, t: np.ndarray, rest) -> tuple[np.ndarray, ...]:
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


def schedule(blocks: Sequence[Sequence[Block]], timed: Sequence[Sequence[TimedMoves]], homes: Sequence[Pose],
             shapes: Shapes, bead_width: float, in_step: bool = True) -> Schedule:
    """Every robot's blocks on one clock, with the waits that keep layer order and the robots apart.

    Layer order (see :func:`resting_order`): a block that prints on another
    robot's wall of the layer below starts after that robot's block there
    ends, and no robot starts a layer before every other has finished the
    one two below (travel, lifted by z_hop, clears one layer of difference).
    Where no robot's next block can be placed (one has walked into a spot it
    can neither leave nor hold), the placements back to that robot's previous
    block are undone and that block made to wait BACKOFF longer, up to
    MAX_BACKOFF. Raises :class:`MsliceError` where that finds no way either.
    """
    fleet = [_Robot(t, h) for t, h in zip(timed, homes)]
    rests = [[tuple((q, c, 0.0) for q, c in after) for after in robot_rests]
             for robot_rests in resting_order(blocks, bead_width)]
    steps = [[() for _ in robot_blocks] for robot_blocks in blocks]
    if in_step:
        # Each starts printing the pass when the others are expected to: its lead (travel to the pass) set against theirs.
        leads = [[_lead(t) for t in robot_timed] for robot_timed in timed]
        steps = [[tuple((q, c, leads[q][c + 1] - leads[r][b]) for q, c in after) for b, after in enumerate(robot_steps)]
                 for r, robot_steps in enumerate(step_order(blocks))]
    deps = [[a + b for a, b in zip(robot_rests, robot_steps)] for robot_rests, robot_steps in zip(rests, steps)]
    waits: list[list[tuple[int, float]]] = [[] for _ in fleet]
    added: list[AddedWait] = []
    upto = [0] * len(fleet)
    history: list[tuple] = []
    floor: dict[tuple[int, int], float] = {}
    while True:
        ready = sorted((e[0], r, e[1], e[2]) for r in range(len(fleet)) if upto[r] < len(blocks[r])
                       for e in [_earliest(r, blocks, fleet, upto, rests, steps)] if e is not None)
        if not ready:
            break
        starts = {r: earliest for earliest, r, _, _ in ready}
        failure = None
        # First with the others running their next blocks as expected and this robot's next block clear too
        # (so that it does not stop where it can neither hold nor go on), then this block alone, then with the
        # others standing.
        modes = [(c, True, k) for k in range(LOOK_AHEAD, -1, -1) for c in ready] + [(c, False, 0) for c in ready]
        for (earliest, r, below, beside), expecting, ahead in modes:
            if upto[r] + ahead >= len(blocks[r]):
                continue
            block = timed[r][upto[r]]
            for k in range(1, ahead + 1):
                # A next block that waits for other robots' blocks starts when they are expected to end.
                _expect(fleet, r, starts, expecting, earliest + block.duration + HORIZON, earliest, deps, upto)
                ends = [e for q, c, shift in deps[r][upto[r] + k] for e in [fleet[q].expected_end(c) + shift]
                        if math.isfinite(e)]
                block = _chain(block, timed[r][upto[r] + k], max(ends + [earliest + block.duration]) - earliest)
            _expect(fleet, r, starts, expecting, earliest + block.duration + HORIZON, earliest, deps, upto)
            try:
                delay, other = _delay(r, block, earliest, fleet, shapes, floor.get((r, upto[r]), 0.0))
                break
            except MsliceError as exc:
                failure = failure or exc
        else:
            stuck = ready[0][1]
            back = next((k for k in range(len(history) - 1, -1, -1) if history[k][0] == stuck), None)
            if back is None or floor.get((stuck, upto[stuck] - 1), 0.0) + BACKOFF > MAX_BACKOFF:
                raise failure
            while len(history) > back:
                q, block, end, placed, layer_end, nwaits, nadded = history.pop()
                fleet[q].end, fleet[q].placed, fleet[q].layer_end = end, placed, layer_end
                fleet[q].begins[placed:] = math.inf
                del waits[q][nwaits:]
                del added[nadded:]
                upto[q] = block
            floor[(stuck, upto[stuck])] = floor.get((stuck, upto[stuck]), 0.0) + BACKOFF
            continue
        robot = fleet[r]
        history.append((r, upto[r], robot.end, robot.placed, dict(robot.layer_end), len(waits[r]), len(added)))
        x, y = robot.pose[:2]
        layer = blocks[r][upto[r]].moves[0].layer
        if earliest > robot.end + 1e-9:
            reason = (f"layer order: layer {layer} rests on robot {', '.join(map(str, below))}'s work in the layer below"
                      if below else f"in step with robot{'s' if len(beside) > 1 else ''} {', '.join(map(str, beside))} "
                      "on the loop they share: they start printing the pass together")
            added.append(AddedWait(r + 1, robot.end, earliest - robot.end, x, y, reason))
        if delay > 0:
            added.append(AddedWait(r + 1, earliest, delay, x, y,
                                   f"robot {other + 1} would otherwise come within the safety distance "
                                   "(or a pattern onto the other robot)" if other >= 0 else
                                   "held back: going on sooner led it where it could neither hold nor go on"))
        start = earliest + delay
        if start > robot.end + 1e-9:
            waits[r].append((robot.placed, start - robot.end))
        robot.place(upto[r], start)
        robot.block_start[upto[r]] = start
        robot.block_end[upto[r]] = robot.end
        if blocks[r][upto[r]].position >= 0:
            robot.layer_end[blocks[r][upto[r]].position] = robot.end
        upto[r] += 1
    return Schedule(tuple(_timed(robot, w, shapes.kinematics.reach) for robot, w in zip(fleet, waits)), tuple(added))


def _expect(fleet, r: int, starts: dict, expecting: bool, until: float, at: float, deps, upto) -> None:
    """Every robot but r expected to run its next blocks from when it may start them (``expecting``; else to
    stand) until one ends after ``until``: at ``starts`` where it may now, else when the blocks its next one
    waits for (``deps``) are expected to end, r's own run back to back from ``at``."""
    others = [q for q in range(len(fleet)) if q != r]
    if not expecting:
        for q in others:
            fleet[q].expect(math.inf, until)
        return
    fleet[r].expect(at, until)
    for q in others:
        fleet[q].expect(starts.get(q, math.inf), until)
    for q in others:
        if q in starts or upto[q] >= len(deps[q]):
            continue
        ends = [fleet[d].expected_end(c) + shift for d, c, shift in deps[q][upto[q]]]
        if ends:
            fleet[q].expect(max([fleet[q].end] + ends), until)


def _chain(one: TimedMoves, two: TimedMoves, at: float) -> TimedMoves:
    """Block ``two`` started ``at`` (s) after ``one`` starts (not before it ends), standing between."""
    moves, starts, profiles = list(one.moves), list(one.starts), list(one.profiles)
    gap = at - one.duration
    if gap > 1e-9:
        moves.append(_standing(one.moves[-1], one.moves[-1].length, gap))
        starts.append(one.duration)
        profiles.append(hold(gap))
    return TimedMoves(tuple(moves) + two.moves, np.concatenate([starts, max(at, one.duration) + two.starts]),
                      tuple(profiles) + two.profiles)


def _standing(move, u: float, duration: float) -> Wait:
    """A wait of ``duration`` where ``move`` stands at distance ``u`` along it."""
    s = move.state(np.array([u]))
    return Wait(move.layer, np.array([s.x[0], s.y[0]]), float(s.theta[0]), float(s.phi[0]), move.reach, float(s.z[0]),
                duration)


def _lead(block: TimedMoves) -> float:
    """Time (s) from a block's start to its first extruding move (its whole duration where none extrudes)."""
    return float(next((t for m, t in zip(block.moves, block.starts) if m.extruding), block.duration))


def _earliest(r: int, blocks, fleet, upto, rests, steps):
    """When robot r's next block may start for layer order and step, and whom it waits for (layer order, step);
    None until they are placed. ``rests`` list (robot, block, 0): this block starts after that one ends;
    ``steps`` list (robot, block, shift): this block starts ``shift`` after that robot's next block does (or
    may: when that block ends)."""
    index = upto[r]
    block = blocks[r][index]
    start = fleet[r].end
    waited, beside = set(), set()
    for after, whom, in_step in ((rests[r][index], waited, False), (steps[r][index], beside, True)):
        for q, other, shift in after:
            if upto[q] <= other:
                return None
            # In step: when the other sets out on the pass, where it has; else when it may.
            end = fleet[q].block_start[other + 1] if in_step and upto[q] > other + 1 else fleet[q].block_end[other]
            if end + shift > start + 1e-9:
                start = end + shift
                whom.add(q + 1)
    if block.opens_layer and block.position >= 2:
        lag = block.position - 2
        for q in range(len(fleet)):
            if q == r:
                continue
            if upto[q] < len(blocks[q]) and 0 <= blocks[q][upto[q]].position <= lag:
                return None
            if fleet[q].layer_end.get(lag, 0.0) > start + 1e-9:
                start = fleet[q].layer_end[lag]
                waited.add(q + 1)
    return start, tuple(sorted(waited)), tuple(sorted(beside - waited))


def resting_order(blocks: Sequence[Sequence[Block]], width: float) -> list[list[tuple]]:
    """For every robot's block, the blocks of other robots in the layer below whose wall it prints on.

    Returns ``rests[r][b]``: (robot index, block index) pairs, each a block
    of another robot, one layer lower, that extrudes within ``width`` of
    where block b of robot r extrudes. Block b may start only when they have
    ended: the junctions' overlaps (and islands that change hands) are the
    only places where one robot's layer rests on another's.
    """
    printed = [[_printed(b, width) for b in robot_blocks] for robot_blocks in blocks]
    by_layer: dict[int, list[tuple[int, int]]] = {}
    for r, robot_blocks in enumerate(blocks):
        for b, block in enumerate(robot_blocks):
            if printed[r][b] is not None:
                by_layer.setdefault(block.position, []).append((r, b))
    rests: list[list[tuple]] = [[() for _ in robot_blocks] for robot_blocks in blocks]
    for position, mine in by_layer.items():
        below = by_layer.get(position - 1, [])
        if not below:
            continue
        tree = shapely.STRtree([printed[q][c] for q, c in below])
        for r, b in mine:
            hits = tree.query(printed[r][b], predicate="intersects")
            rests[r][b] = tuple(sorted(below[i] for i in hits if below[i][0] != r))
    return rests


def step_order(blocks: Sequence[Sequence[Block]]) -> list[list[tuple]]:
    """For every robot's block that starts a pass over a shared loop, the other robots' blocks that end their
    previous pass, where that was the same pass as this robot's previous one (or, for its first pass, the other
    robots whose first pass it is too, block -1).

    Returns ``steps[r][b]`` like :func:`resting_order`: (robot index, block
    index) pairs, the blocks that end those robots' previous pass; block b of
    robot r keeps in step with those robots' next blocks (see :func:`schedule`).
    """
    runs = []
    for robot_blocks in blocks:
        mine: list[list] = []
        for b, block in enumerate(robot_blocks):
            if mine and mine[-1][0] == block.shared:
                mine[-1][2] = b
            else:
                mine.append([block.shared, b, b])
        runs.append(mine)
    # A robot's first pass follows the start (block -1, ending at time 0).
    runs = [[[START, -1, -1]] + mine for mine in runs]
    follows: dict[tuple, list[tuple[int, int]]] = {}
    for q, mine in enumerate(runs):
        for before, after in zip(mine, mine[1:]):
            if before[0] is not None and after[0] is not None:
                follows.setdefault((before[0], after[0]), []).append((q, before[2]))
    steps: list[list[tuple]] = [[() for _ in robot_blocks] for robot_blocks in blocks]
    for r, mine in enumerate(runs):
        for before, after in zip(mine, mine[1:]):
            if before[0] is not None and after[0] is not None:
                steps[r][after[1]] = tuple(sorted(p for p in follows[(before[0], after[0])] if p[0] != r))
    return steps


START = ("start",)
"""What a robot's first block follows in :func:`step_order` (block -1 of every robot, ending at time 0)."""


PRINTED_STEP = 5.0
"""Spacing (mm) of the nozzle positions taken along a block's extruding moves for :func:`resting_order`."""


def _printed(block: Block, width: float):
    """The floor a block's extruding moves cover, grown to ``width`` each side (None if it extrudes nothing)."""
    lines = []
    for move in block.moves:
        if not move.extruding or move.length <= 0:
            continue
        u = np.linspace(0.0, move.length, max(2, int(math.ceil(move.length / PRINTED_STEP)) + 1))
        s = move.state(u)
        lines.append(np.column_stack([s.nozzle_x, s.nozzle_y]))
    if not lines:
        return None
    return shapely.buffer(shapely.multilinestrings([shapely.linestrings(line) for line in lines]), width)


def _delay(r: int, block: TimedMoves, earliest: float, fleet, shapes: Shapes, least: float = 0.0) -> tuple[float, int]:
    """Least wait before robot r's next block that keeps it clear of every other robot, and which robot forced it
    (-1 where none did: the wait is only the ``least`` asked for).

    The others run as placed, then their next blocks as expected, then stand:
    a robot about to move on is not taken to stand in the way, and this one
    must stay clear for HORIZON after the block, standing where it ends. All
    looks are on one grid of the shared clock (multiples of SCAN_STEP), so
    that two robots' checks of the same instant agree; a delayed block starts
    on that grid. Waits of at least ``least`` are tried coarsely (COARSE
    steps), then finely before the first that works; waiting means standing,
    which must stay clear too.
    """
    mine = fleet[r]
    step = SCAN_STEP
    base = int(math.ceil(mine.end / step - 1e-9))
    aligned = int(math.ceil(earliest / step - 1e-9))
    settle = max([o.settled for q, o in enumerate(fleet) if q != r] + [earliest])
    span = int(math.ceil((block.duration + HORIZON) / step)) + 1
    shifts = min(int(math.ceil((max(settle - earliest, least)) / step)) + 1, int(MAX_WAIT / step))
    t = (base + np.arange(aligned - base + shifts + span + 1)) * step
    others = [(q, o.poses(t)) for q, o in enumerate(fleet) if q != r]

    met = [r]

    def blocked(own, offset: int) -> int | None:
        for q, theirs in others:
            window = tuple(a[offset: offset + len(own[0])] for a in theirs)
            if (_shortfalls(own, window, shapes) > 1e-6).any():
                met[0] = q
                return q
        return None

    # As early as allowed: standing from where the robot stopped, then the block.
    now = t[: aligned - base + span]
    first = blocked(_poses(block.moves, block.profiles, earliest + block.starts, now, mine.pose), 0)
    if first is None and least <= 0:
        return 0.0, -1
    first = -1 if first is None else first
    # Standing still must stay clear: a wait may last only until the first sample where it does not.
    standing = tuple(np.full(len(t), v) for v in mine.pose[:4])
    limit = len(t)
    for q, theirs in others:
        bad = np.flatnonzero(_shortfalls(standing, theirs, shapes) > 1e-6)
        if len(bad) and int(bad[0]) < limit:
            limit = int(bad[0])
            met[0] = q
    own = _poses(block.moves, block.profiles, block.starts, np.arange(span) * step, mine.pose)
    lead = aligned - base
    top = min(shifts, limit - lead)
    low = int(math.ceil(least / step))
    for coarse in range(low + COARSE, top + COARSE, COARSE):
        m = min(coarse, top)
        if m > 0 and blocked(own, lead + m) is None:
            for fine in range(max(m - COARSE + 1, low, 1), m):
                if blocked(own, lead + fine) is None:
                    m = fine
                    break
            return float(t[lead + m] - earliest), first
    kin = shapes.kinematics
    x, y = mine.pose[:2]
    first = met[0] if met[0] != r else first
    raise MsliceError(
        f"robots {r + 1} and {first + 1} cannot be kept {shapes.safety:g} mm apart: no wait of robot {r + 1} at "
        f"({x:.1f}, {y:.1f}) mm (t = {earliest:.1f} s) clears robot {first + 1}'s way (base radius "
        f"{kin.base_radius:g} mm, reach {kin.reach:g} mm); try fewer robots or other --homes"
    )


COARSE = 8
"""Scan steps between the waits tried first."""


def _displacement(poses, lever: float, arm: bool = True) -> np.ndarray:
    """How far any point within ``lever`` of the base centre, on the arm (or, not ``arm``, fixed to the base),
    can move between samples."""
    x, y, theta, phi = poses
    turn = np.abs(np.diff(theta + phi if arm else theta))
    return np.hypot(np.diff(x), np.diff(y)) + lever * turn


def _shortfalls(pa, pb, shapes: Shapes) -> np.ndarray:
    """Per scan interval: how far the least gap (shapes, or pattern dots to bodies) may fall short of what is needed."""
    kin = shapes.kinematics
    lever = kin.reach + 0.5 * kin.arm_width
    moved = _displacement(pa, lever) + _displacement(pb, lever)
    gap = kin.gap(pa, pb)
    worst = shapes.safety - np.minimum(gap[:-1], gap[1:]) + BETWEEN * moved
    if shapes.dots is None or not len(shapes.dots):
        return worst
    spread = float(np.linalg.norm(shapes.dots, axis=1).max()) + shapes.dot_radius
    centres = np.hypot(pa[0] - pb[0], pa[1] - pb[1])
    near = np.flatnonzero(centres < spread + lever + DOTS_MARGIN)
    near = near[near < len(worst)]
    if len(near) == 0:
        return worst
    rows = np.unique(np.concatenate([near, near + 1]))
    for one, other in ((pa, pb), (pb, pa)):
        a = tuple(v[rows] for v in one)
        b = tuple(v[rows] for v in other)
        clear = np.full(len(centres), math.inf)
        clear[rows] = _dots_gap(a, b, shapes)
        dots_moved = _displacement(one, spread, arm=False) + _displacement(other, lever)
        worst[near] = np.maximum(worst[near], BETWEEN * dots_moved[near] - np.minimum(clear[near], clear[near + 1]))
    return worst


def _dots_gap(one, other, shapes: Shapes) -> np.ndarray:
    """Least distance from robot ``one``'s pattern dots (their rims) to robot ``other``'s shape."""
    x, y, theta, _ = one
    c, s = np.cos(theta), np.sin(theta)
    count = len(shapes.dots)
    dx, dy = shapes.dots[:, 0], shapes.dots[:, 1]
    px = (x[:, None] + c[:, None] * dx[None, :] - s[:, None] * dy[None, :]).reshape(-1)
    py = (y[:, None] + s[:, None] * dx[None, :] + c[:, None] * dy[None, :]).reshape(-1)
    pose = tuple(np.repeat(a, count) for a in other)
    d = shapes.kinematics.body_distance(np.column_stack([px, py]), pose).reshape(-1, count)
    return d.min(axis=1) - shapes.dot_radius


def _timed(robot: _Robot, waits: Sequence[tuple[int, float]], reach: float) -> TimedMoves:
    """The robot's placed moves with a Wait move wherever it stands between blocks (a robot with none stays home)."""
    moves, profiles = [], []
    at = dict(waits)
    for k, (move, profile) in enumerate(zip(robot.moves, robot.profiles)):
        if k in at:
            moves.append(_standing(move, 0.0, at[k]))
            profiles.append(hold(at[k]))
        moves.append(move)
        profiles.append(profile)
    if not moves:
        h = robot.home
        moves, profiles = [Wait(-1, h.base, h.theta, h.phi, reach, h.z, 0.0)], [hold(0.0)]
    durations = np.array([p.duration for p in profiles])
    starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
    return TimedMoves(tuple(moves), starts, tuple(profiles))
