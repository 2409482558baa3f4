"""Keeping robots apart on the shared clock: how long a robot must wait before a block so that it stays clear.

Clear means the shapes of any two robots (base disc, arm capsule) keep the
safety distance, also with either running up to ``lag`` seconds late (each
robot's pose set against the other's at every scan sample within the lag),
and no robot's pattern dots fall on another robot's body. Robots are looked
at on one grid of the shared clock (multiples of SCAN_STEP); between two samples a gap is taken to dip below the smaller
sampled value by a share (BETWEEN) of how far the shapes move (base travel
plus arm swing). The checker verifies the result again on every sample of
the written schedules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..constants import CHECK_SLACK, FLOOR_GUARD
from ..errors import MsliceError
from ..motion.kinematics import Kinematics
from ..motion.timing import TimedMoves
from ..robot.identity import RobotId
from .timeline import Timeline, poses_at

SCAN_STEP = 0.25
"""Spacing (s) of the scheduler's look at the shared clock; a delayed block starts on this grid."""

BETWEEN = 0.1
"""Share of the motion between two scan samples by which a gap may dip below the smaller of its two sampled
values: smooth motion over a quarter second bends little. The checker verifies every 50 Hz sample."""

HORIZON = 30.0
"""How far (s) past a block's end other robots are expected to run their next blocks (then taken to stand)."""

MAX_WAIT = 4 * 3600.0
"""Longest wait (s) tried at one block before the conflict is called unresolvable."""

COARSE = 8
"""Scan steps between the waits tried first."""

DOTS_MARGIN = 100.0
"""Robots whose centres are farther apart than their reach, pattern spread and this (mm) cannot cover each other's dots."""


@dataclass(frozen=True, eq=False)
class Shapes:
    """What the scheduler keeps apart: robot shapes by the safety distance, pattern dots off other robots."""

    kinematics: Kinematics
    safety: float
    dots: np.ndarray | None = None
    """Pattern dot centres in the robot frame (n, 2), mm; None: no patterns."""
    dot_radius: float = 0.0
    lag: float = 0.0
    """How late (s) any robot may run: shapes keep the safety distance between any two poses this close in time."""

    @property
    def lag_steps(self) -> int:
        """The lag in scan steps, rounded up."""
        return math.ceil(self.lag / SCAN_STEP - FLOOR_GUARD)


def delay_for(r: int, block: TimedMoves, earliest: float, fleet: Sequence[Timeline], shapes: Shapes,
              least: float = 0.0) -> tuple[float, int]:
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
    base = int(math.ceil(mine.end / step - FLOOR_GUARD))
    aligned = int(math.ceil(earliest / step - FLOOR_GUARD))
    settle = max([o.settled for q, o in enumerate(fleet) if q != r] + [earliest])
    span = int(math.ceil((block.duration + HORIZON) / step)) + 1
    shifts = min(int(math.ceil((max(settle - earliest, least)) / step)) + 1, int(MAX_WAIT / step))
    t = (base + np.arange(aligned - base + shifts + span + 1)) * step
    lag = shapes.lag_steps
    # The others are looked at lag steps either side of each instant: their poses run that much longer each way.
    others = [(q, o.poses((base + np.arange(-lag, len(t) + lag)) * step)) for q, o in enumerate(fleet) if q != r]
    if not others and least <= 0:
        return 0.0, -1
    # As early as allowed: standing from where the robot stopped, then the block.
    now = t[: aligned - base + span]
    first = _in_the_way_at(poses_at(block.moves, block.profiles, earliest + block.starts, now, mine.pose), [0], others,
                           shapes)[0]
    if first is None and least <= 0:
        return 0.0, -1
    met = r if first is None else first
    first = -1 if first is None else first
    # Standing still must stay clear: a wait may last only until the first sample where it does not.
    standing = tuple(np.full(len(t), v) for v in mine.pose[:4])
    limit = len(t)
    for q, theirs in others:
        bad = np.flatnonzero(lagged_shortfalls(standing, theirs, shapes) > CHECK_SLACK)
        if len(bad) and int(bad[0]) < limit:
            limit = int(bad[0])
            met = q
    own = poses_at(block.moves, block.profiles, block.starts, np.arange(span) * step, mine.pose)
    lead = aligned - base
    top = min(shifts, limit - lead)
    low = int(math.ceil(least / step))
    coarse = [m for m in (min(c, top) for c in range(low + COARSE, top + COARSE, COARSE)) if m > 0]
    done, batch = 0, 1
    while done < len(coarse):
        tried = coarse[done:done + batch]
        for m, blocker in zip(tried, _in_the_way_at(own, [lead + m for m in tried], others, shapes)):
            if blocker is not None:
                met = blocker
                continue
            fine = list(range(max(m - COARSE + 1, low, 1), m))
            clear = _in_the_way_at(own, [lead + f for f in fine], others, shapes)
            m = next((f for f, b in zip(fine, clear) if b is None), m)
            return float(t[lead + m] - earliest), first
        done += len(tried)
        batch = min(4 * batch, BATCH)
    kin = shapes.kinematics
    x, y = mine.pose[:2]
    me, other = RobotId(r), RobotId(met if met != r else first)
    raise MsliceError(
        f"robots {me.number} and {other.number} cannot be kept {shapes.safety:g} mm apart: no wait of {me.name} at "
        f"({x:.1f}, {y:.1f}) mm (t = {earliest:.1f} s) clears {other.name}'s way (base radius "
        f"{kin.base_radius:g} mm, reach {kin.reach:g} mm); try fewer robots or other --homes"
    )


BATCH = 16
"""Most waits looked at together: the first few one by one (most blocks need none), then in growing batches, each
in one pass over all its windows (the answer is the same as one by one: the first wait that clears)."""


def _in_the_way_at(own, offsets: Sequence[int], others, shapes: Shapes) -> list[int | None]:
    """For each of ``offsets``, the first other robot (index) that poses ``own``, started that many scan steps
    into the others' poses, would come too near (None where they stay clear); all in one pass, the windows
    stacked end to end, the intervals across their joins left out."""
    n = len(own[0])
    lag = shapes.lag_steps
    blockers: list[int | None] = [None] * len(offsets)
    for q, theirs in others:
        todo = [k for k, b in enumerate(blockers) if b is None]
        if not todo:
            break
        # Each window with the lag's steps either side, stacked: the k-th lagged look pairs own sample i with
        # theirs i + k - lag of the same window.
        width = n + 2 * lag
        window = tuple(np.concatenate([a[offsets[k]: offsets[k] + width] for k in todo]) for a in theirs)
        bad = (_stacked_shortfalls(own, window, len(todo), n, shapes) > CHECK_SLACK).any(axis=1)
        for k, hit in zip(todo, bad):
            if hit:
                blockers[k] = q
    return blockers


def _with_next(intervals: np.ndarray, samples: int) -> np.ndarray:
    """The samples at either end of the given scan intervals, in order, each once."""
    ends = np.zeros(samples, dtype=bool)
    ends[intervals] = True
    ends[intervals + 1] = True
    return np.flatnonzero(ends)


class _Motion:
    """How far points of a robot can move between samples: its base centre's travel, and the turns of its base and
    of its arm."""

    def __init__(self, poses):
        x, y, theta, phi = poses
        self.travel = np.hypot(np.diff(x), np.diff(y))
        self.base_turn, self.arm_turn = np.abs(np.diff(theta)), np.abs(np.diff(theta + phi))

    def on_arm(self, lever: float) -> np.ndarray:
        """How far any point on the arm within ``lever`` of the base centre can move."""
        return self.travel + lever * self.arm_turn

    def on_base(self, lever: float) -> np.ndarray:
        """How far any point fixed to the base within ``lever`` of its centre can move."""
        return self.travel + lever * self.base_turn


def lagged_shortfalls(pa, pb, shapes: Shapes) -> np.ndarray:
    """:func:`shortfalls` of poses ``pa`` against ``pb``, whose samples run ``shapes.lag_steps`` longer each way:
    the worst over every pairing of pa's sample with pb's within the lag (patterns' dots at no lag only)."""
    return _stacked_shortfalls(pa, pb, 1, len(pa[0]), shapes)[0]


def _stacked_shortfalls(own, windows, count: int, n: int, shapes: Shapes) -> np.ndarray:
    """Per window (``count`` of them stacked in ``windows``, each n + 2 lag samples) and scan interval (n - 1): the
    worst shortfall of ``own`` (n samples) against the window at every offset within the lag.

    At no lag it is :func:`shortfalls`. The other offsets are looked at only
    where the centres at no lag, less the other's base travel within the
    lag, leave room for doubt; there each is measured as :func:`shortfalls`
    measures (the centres, then the shapes where those do not settle it)."""
    lag = shapes.lag_steps
    width = n + 2 * lag
    mine = tuple(np.tile(a, count) for a in own)
    window_of = np.arange(count)[:, None]
    at_lag = ((window_of * width + lag) + np.arange(n)[None, :]).ravel()
    worst = np.append(shortfalls(mine, tuple(a[at_lag] for a in windows), shapes), -math.inf)
    worst = worst.reshape(count, n)[:, :n - 1].ravel()
    if lag == 0:
        return worst.reshape(count, n - 1)
    kin = shapes.kinematics
    lever = kin.reach + 0.5 * kin.arm_width
    body = kin.body_radius
    mine_at = (window_of * n + np.arange(n - 1)[None, :]).ravel()
    theirs_at = (window_of * width + np.arange(n - 1)[None, :]).ravel()
    arm_a = _Motion(mine).on_arm(lever)[mine_at]
    arm_b = _Motion(windows).on_arm(lever)
    arm_b_most = np.max([arm_b[theirs_at + k] for k in range(2 * lag + 1)], axis=0)
    travel = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(windows[0]), np.diff(windows[1])))])
    roam = travel[theirs_at + 2 * lag + 1] - travel[theirs_at]
    x, y = mine[0], mine[1]
    centres = np.minimum(np.hypot(x[mine_at] - windows[0][theirs_at + lag], y[mine_at] - windows[1][theirs_at + lag]),
                         np.hypot(x[mine_at + 1] - windows[0][theirs_at + lag + 1],
                                  y[mine_at + 1] - windows[1][theirs_at + lag + 1]))
    # A window already blocked at no lag needs no other offset.
    open_ = np.repeat(~(worst.reshape(count, n - 1) > CHECK_SLACK).any(axis=1), n - 1)
    doubt = np.flatnonzero(open_ & (shapes.safety - (centres - roam - 2.0 * body) + BETWEEN * (arm_a + arm_b_most)
                                    > CHECK_SLACK))
    if not len(doubt):
        return worst.reshape(count, n - 1)
    # Every other offset of the doubtful intervals at once: (offset, interval) pairs, by the centres, then the shapes.
    offsets = np.array([k for k in range(2 * lag + 1) if k != lag])
    interval = np.repeat(doubt, len(offsets))
    a0 = mine_at[interval]
    b0 = theirs_at[interval] + np.tile(offsets, len(doubt))
    moved = arm_a[interval] + arm_b[b0]
    near = np.minimum(np.hypot(x[a0] - windows[0][b0], y[a0] - windows[1][b0]),
                      np.hypot(x[a0 + 1] - windows[0][b0 + 1], y[a0 + 1] - windows[1][b0 + 1]))
    short = shapes.safety - (near - 2.0 * body) + BETWEEN * moved
    close = np.flatnonzero(short > CHECK_SLACK)
    if len(close):
        rows_a, rows_b = np.concatenate([a0[close], a0[close] + 1]), np.concatenate([b0[close], b0[close] + 1])
        arms_a, arms_b = kin.arm_ends(*mine), kin.arm_ends(*windows)
        gap = kin.gap_of_arms(x[rows_a], y[rows_a], tuple(v[rows_a] for v in arms_a), windows[0][rows_b],
                              windows[1][rows_b], tuple(v[rows_b] for v in arms_b)).reshape(2, len(close))
        short[close] = shapes.safety - gap.min(axis=0) + BETWEEN * moved[close]
    np.maximum.at(worst, interval, short)
    return worst.reshape(count, n - 1)


def shortfalls(pa, pb, shapes: Shapes) -> np.ndarray:
    """Per scan interval: how far the least gap (shapes, or pattern dots to bodies) may fall short of what is needed."""
    kin = shapes.kinematics
    lever = kin.reach + 0.5 * kin.arm_width
    motion_a, motion_b = _Motion(pa), _Motion(pb)
    arm_a, arm_b = motion_a.on_arm(lever), motion_b.on_arm(lever)
    moved = arm_a + arm_b
    centres = np.hypot(pa[0] - pb[0], pa[1] - pb[1])
    # Every point of a robot lies within its body's radius of its centre: where the centres alone show the shapes
    # clear, that bound stands for the gap; elsewhere the shapes are measured.
    body = kin.body_radius
    worst = shapes.safety - (np.minimum(centres[:-1], centres[1:]) - 2.0 * body) + BETWEEN * moved
    doubt = np.flatnonzero(worst > CHECK_SLACK)
    if len(doubt):
        rows = _with_next(doubt, len(centres))
        gap = np.full(len(centres), math.inf)
        gap[rows] = kin.gap(tuple(v[rows] for v in pa), tuple(v[rows] for v in pb))
        worst[doubt] = shapes.safety - np.minimum(gap[doubt], gap[doubt + 1]) + BETWEEN * moved[doubt]
    if shapes.dots is None or not len(shapes.dots):
        return worst
    spread = float(np.linalg.norm(shapes.dots, axis=1).max()) + shapes.dot_radius
    near = np.flatnonzero(centres < spread + lever + DOTS_MARGIN)
    near = near[near < len(worst)]
    if len(near) == 0:
        return worst
    rows = _with_next(near, len(centres))
    for one, other, motion, other_arm in ((pa, pb, motion_a, arm_b), (pb, pa, motion_b, arm_a)):
        a = tuple(v[rows] for v in one)
        b = tuple(v[rows] for v in other)
        clear = np.full(len(centres), math.inf)
        clear[rows] = kin.dots_gap(a, b, shapes.dots, shapes.dot_radius)
        dots_moved = motion.on_base(spread) + other_arm
        worst[near] = np.maximum(worst[near], BETWEEN * dots_moved[near] - np.minimum(clear[near], clear[near + 1]))
    return worst
