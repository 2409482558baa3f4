"""Speed planning: put every move on one clock with jerk-limited motion, and sample it.

Each move is run from rest to rest along its own parameter u with
jerk-limited profiles from ruckig. Its limits on u follow from the robot's
limits and the move's rates (base speed, turn rate, arm rate, z rate, nozzle
speed per unit of u), so that every limit holds at once: for moves whose
rates are constant that is exact, one profile from rest to rest. A blended
print line (the arm turning along the wall) has rates that vary, often
sharply where the base swings round: it is cut into short segments, each
with the limits its own stretch allows, and a look-ahead pass over them
gives the speed at every junction between segments (as fast as both allow
and the segments ahead can still slow down from), so that only the stretch
that needs it goes slowly; ruckig then runs each segment from its junction
state to the next. The whole profile is checked on a fine grid and slowed
where it breaks a limit (there only) until it holds.

The sampled trajectory has one row per tick of the shared clock (the
profile's ``robot.sample_rate``), plus the final instant.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory as RuckigTrajectory

from ..constants import (DIVISOR_FLOOR, LIMIT_MARGIN, PROFILE_CHECK_POINTS, PROFILE_CHECK_STEP, RATE_FLOOR, RATE_GRID,
                         PLAN_SHARE, SEGMENT_GRID, SLOWDOWN, SLOWDOWN_TRIES)
from ..errors import MsliceError
from ..pool import in_pieces, map_in_order
from ..profile import Profile
from .kinematics import Kinematics, drive_speeds
from .move import Move, frozen_key


@dataclass(frozen=True)
class Limits:
    """Every limit the speed planner must respect, in house units."""

    max_speed: float
    max_angular_speed: float
    max_accel: float
    max_angular_accel: float
    max_jerk: float
    max_angular_jerk: float
    max_wheel_speed: float
    drives: tuple[tuple[float, float, float], ...]
    """The robot kind's drives (:attr:`~mslice.motion.kinematics.Kinematics.drives`), whose speeds max_wheel_speed
    holds."""
    max_arm_rate: float
    max_arm_accel: float
    max_z_speed: float
    max_z_accel: float
    travel_speed: float
    print_speed: float
    first_layer_speed: float

    @classmethod
    def from_profile(cls, profile: Profile, kin: Kinematics) -> "Limits":
        """The profile's limits, for the drives of the robot kind ``kin``."""
        r, p = profile.robot, profile.print
        return cls(r.max_speed, r.max_angular_speed, r.max_accel, r.max_angular_accel, r.max_jerk, r.max_angular_jerk,
                   r.max_wheel_speed, kin.drives, r.max_arm_rate, r.max_arm_accel, r.max_z_speed,
                   r.max_z_accel, p.travel_speed, p.print_speed, p.first_layer_speed)


@dataclass(frozen=True, eq=False)
class Profile1D:
    """A jerk-limited profile of u from rest to rest: phases of constant jerk (seven per ruckig segment)."""

    duration: float
    starts: np.ndarray
    jerk: np.ndarray
    a: np.ndarray
    v: np.ndarray
    p: np.ndarray

    def at(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """u, du/dt, d2u/dt2 at local times ``tau`` (s)."""
        tau = np.clip(np.asarray(tau, dtype=np.float64), 0.0, self.duration)
        k = np.clip(np.searchsorted(self.starts, tau, side="right") - 1, 0, len(self.jerk) - 1)
        s = tau - self.starts[k]
        j, a, v, p = self.jerk[k], self.a[k], self.v[k], self.p[k]
        return p + v * s + a * s**2 / 2 + j * s**3 / 6, v + a * s + j * s**2 / 2, a + j * s


_OTG = Ruckig(1)

RETRY_SCALES = (1.0, 1.0 - 1e-6, 1.0 - 1e-4)
"""Shares of the acceleration and jerk limits tried in turn where ruckig finds no profile."""


def rest_to_rest(length: float, v_max: float, a_max: float, j_max: float) -> Profile1D:
    """ruckig's time-optimal profile of u from 0 to ``length``, at rest at both ends."""
    if length <= 0.0:
        return Profile1D(0.0, np.zeros(1), np.zeros(1), np.zeros(2), np.zeros(2), np.zeros(2))
    profile = _segment(0.0, length, 0.0, 0.0, v_max, a_max, j_max)
    if profile is None:
        raise MsliceError(f"speed planning failed for a move of length {length:g} (v {v_max:g}, a {a_max:g}, j {j_max:g})")
    return profile


def _segment(start: float, length: float, v0: float, v1: float, v_max: float, a_max: float, j_max: float):
    """ruckig's time-optimal profile of u from ``start`` over ``length``, from speed ``v0`` to ``v1`` with no
    acceleration at either end and never backwards; None where there is none."""
    inp = InputParameter(1)
    inp.current_position = [float(start)]
    inp.target_position = [float(start + length)]
    inp.current_velocity = [float(v0)]
    inp.target_velocity = [float(v1)]
    inp.max_velocity = [float(v_max)]
    inp.min_velocity = [0.0]
    trajectory = RuckigTrajectory(1)
    # ruckig 0.19 fails on some lengths where two profile shapes meet (0.4 + 4e-16 at v 5, a 20, j 200);
    # slightly lower acceleration and jerk limits move the length off that edge and still hold.
    for scale in RETRY_SCALES:
        inp.max_acceleration = [float(a_max) * scale]
        inp.max_jerk = [float(j_max) * scale]
        try:
            result = _OTG.calculate(inp, trajectory)
        except RuckigError:
            continue
        if result in (Result.Working, Result.Finished):
            break
    else:
        return None
    profile = trajectory.profiles[0][0]
    phases = np.asarray(profile.t, dtype=np.float64)
    starts = np.concatenate([[0.0], np.cumsum(phases)[:-1]])
    return Profile1D(float(trajectory.duration), starts, np.asarray(profile.j, float), np.asarray(profile.a, float),
                     np.asarray(profile.v, float), np.asarray(profile.p, float))


def _chain(profiles: Sequence[Profile1D]) -> Profile1D:
    """Profiles one after another as one."""
    offsets = np.concatenate([[0.0], np.cumsum([p.duration for p in profiles])])
    phases = [len(p.jerk) for p in profiles]
    return Profile1D(float(offsets[-1]), np.concatenate([p.starts + o for p, o in zip(profiles, offsets)]),
                     np.concatenate([p.jerk for p in profiles]),
                     *(np.concatenate([getattr(p, name)[:k] for p, k in zip(profiles, phases)] + [getattr(profiles[-1], name)[-1:]])
                       for name in ("a", "v", "p")))


SEGMENT_LENGTH = 2.0
"""Length of u (mm) of each speed-planning segment of a move whose rates vary along it."""

MAX_SEGMENTS = 96
"""Most segments a move is cut into."""


def _segment_cuts(move: Move) -> np.ndarray:
    """Where the speed-planning segments of ``move`` (a move whose rates vary) begin and end, along u."""
    count = int(min(MAX_SEGMENTS, max(1, math.ceil(move.length / SEGMENT_LENGTH))))
    return np.linspace(0.0, move.length, count + 1)


def _segmented(move: Move, limits: Limits, cuts: np.ndarray, scales: np.ndarray) -> Profile1D:
    """A rest-to-rest profile over the segments ``cuts`` of ``move``, each as fast as its own stretch allows (see
    module) with its limits shrunk by its share of ``scales``."""
    count = len(cuts) - 1
    grid = cuts[:-1, None] + np.diff(cuts)[:, None] * np.linspace(0.0, 1.0, SEGMENT_GRID)[None, :]
    bounds = np.column_stack(_span_limits(move, limits, grid, PLAN_SHARE)) * scales[:, None]
    lengths = np.diff(cuts)
    speeds = np.zeros(count + 1)
    speeds[1:-1] = np.minimum(bounds[:-1, 0], bounds[1:, 0])
    for k in range(count):
        speeds[k + 1] = min(speeds[k + 1], _reachable(speeds[k], lengths[k], bounds[k, 1], bounds[k, 2]))
    for k in range(count - 1, -1, -1):
        speeds[k] = min(speeds[k], _reachable(speeds[k + 1], lengths[k], bounds[k, 1], bounds[k, 2]))
    # The estimate of what a segment can reach is close, not exact: where ruckig finds no way, slower junctions.
    for share in JUNCTION_SHARES:
        junctions = speeds * share
        pieces = [_segment(cuts[k], lengths[k], junctions[k], junctions[k + 1], *bounds[k]) for k in range(count)]
        if all(piece is not None for piece in pieces):
            return _chain(pieces)
    raise MsliceError(f"speed planning failed for a move of length {move.length:g} in {count} segments")


JUNCTION_SHARES = (1.0, 0.9, 0.5, 0.0)
"""Shares of the look-ahead junction speeds tried in turn; at 0 every segment runs from rest to rest."""


def _reachable(v0: float, length: float, a_max: float, j_max: float) -> float:
    """The highest speed a jerk-limited change from ``v0`` (no acceleration at either end) reaches within ``length``.

    Changing the speed by d takes d / a + a / j (or 2 sqrt(d / j) below a^2 / j)
    at the mean of the two speeds; solved for d.
    """
    if length <= 0.0:
        return v0
    # d^2 / (2a) + d (v0 / a + a / (2j)) + v0 a / j - length = 0
    a2, b, c = 0.5 / a_max, v0 / a_max + 0.5 * a_max / j_max, v0 * a_max / j_max - length
    d = (-b + math.sqrt(max(b * b - 4 * a2 * c, 0.0))) / (2 * a2) if c < 0 else 0.0
    if d >= a_max * a_max / j_max:
        return v0 + d
    # Below the knee: (v0 + s^2 / 2) 2 s / sqrt(j) = length with s = sqrt(d), a cubic s^3 + 2 v0 s - length sqrt(j) = 0
    # with one real root (Cardano).
    p, q = 2.0 * v0, -length * math.sqrt(j_max)
    root = math.sqrt(q * q / 4 + p**3 / 27)
    s = math.cbrt(-q / 2 + root) + math.cbrt(-q / 2 - root)
    return v0 + s * s


def _limit(value: float, rate: np.ndarray) -> np.ndarray:
    return np.where(rate > RATE_FLOOR, value / np.maximum(rate, DIVISOR_FLOOR), np.inf)


def move_limits(move: Move, limits: Limits) -> tuple[float, float, float]:
    """Largest speed, acceleration and jerk of u for which ``move`` keeps every limit (rates at their worst)."""
    grid = np.linspace(0.0, move.length, RATE_GRID) if move.rates_vary else np.zeros(1)
    v, a, j = _span_limits(move, limits, grid[None, :])
    return float(v[0]), float(a[0]), float(j[0])


def _span_limits(move: Move, limits: Limits, grid: np.ndarray, share: float = 1.0
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Largest speed, acceleration and jerk of u over each row of u values in ``grid`` (rates at their worst there),
    at ``share`` of the robot's limits (the nozzle's speed cap whole)."""
    r = move.rates(grid.ravel())
    v, w, arm, z, nozzle = (np.abs(x).reshape(grid.shape).max(axis=1)
                            for x in (np.hypot(r.v, r.side), r.omega, r.phi, r.z, r.nozzle))
    wheel = np.abs(drive_speeds(limits.drives, r.v, r.side, r.omega)).max(axis=0).reshape(grid.shape).max(axis=1)
    if move.extruding:
        cap = limits.first_layer_speed if move.layer == 0 else limits.print_speed
    else:
        cap = limits.travel_speed
    v_max = np.minimum(share * np.minimum.reduce([
        _limit(limits.max_speed, v), _limit(limits.max_angular_speed, w), _limit(limits.max_wheel_speed, wheel),
        _limit(limits.max_arm_rate, arm), _limit(limits.max_z_speed, z)]), _limit(cap, nozzle))
    a_max = share * np.minimum.reduce([_limit(limits.max_accel, v), _limit(limits.max_angular_accel, w),
                                       _limit(limits.max_arm_accel, arm), _limit(limits.max_z_accel, z)])
    j_max = share * np.minimum(_limit(limits.max_jerk, v), _limit(limits.max_angular_jerk, w))
    a_max = np.where(np.isinf(a_max), 10.0 * v_max, a_max)
    j_max = np.where(np.isinf(j_max), 10.0 * a_max, j_max)
    return v_max, a_max, j_max


def _broken(move: Move, profile: Profile1D, limits: Limits) -> np.ndarray:
    """Where (values of u) a profile over a move with varying rates breaks a speed or acceleration limit, on a fine
    grid: a rate read at a grid point, a change between neighbours at the first of them."""
    tau = np.linspace(0.0, profile.duration, max(PROFILE_CHECK_POINTS, int(profile.duration / PROFILE_CHECK_STEP) + 1))
    u, du, _ = profile.at(tau)
    r = move.rates(u)
    v, side, w, arm = r.v * du, r.side * du, r.omega * du, r.phi * du
    dt = tau[1] - tau[0] if len(tau) > 1 else 1.0
    checks = [
        (np.hypot(v, side), limits.max_speed), (np.abs(w), limits.max_angular_speed), (np.abs(arm), limits.max_arm_rate),
        (np.abs(drive_speeds(limits.drives, v, side, w)).max(axis=0), limits.max_wheel_speed),
        (np.hypot(np.diff(v), np.diff(side)) / dt, limits.max_accel), (np.abs(np.diff(w)) / dt, limits.max_angular_accel),
        (np.abs(np.diff(arm)) / dt, limits.max_arm_accel),
    ]
    if len(tau) > 2:
        checks += [(np.hypot(np.diff(v, 2), np.diff(side, 2)) / dt**2, limits.max_jerk),
                   (np.abs(np.diff(w, 2)) / dt**2, limits.max_angular_jerk)]
    over = np.zeros(len(tau), dtype=bool)
    for values, limit in checks:
        over[:len(values)] |= values > LIMIT_MARGIN * limit
    return u[over]


def hold(duration: float) -> Profile1D:
    """The profile of a wait: u is the time, from 0 to ``duration``."""
    return Profile1D(float(duration), np.zeros(1), np.zeros(1), np.zeros(1), np.ones(1), np.zeros(1))


def plan_profile(move: Move, limits: Limits) -> Profile1D:
    """The fastest rest-to-rest profile for ``move`` that keeps every limit.

    A move whose rates vary is slowed only where its profile breaks a limit: the segments there and round them
    by SLOWDOWN at each try."""
    if move.unit == "s":
        return hold(move.length)
    if not move.rates_vary:
        return rest_to_rest(move.length, *move_limits(move, limits))
    cuts = _segment_cuts(move)
    scales = np.ones(len(cuts) - 1)
    segment = np.arange(len(scales))
    for attempt in range(SLOWDOWN_TRIES):
        profile = _segmented(move, limits, cuts, scales)
        broken = _broken(move, profile, limits)
        if not len(broken):
            return profile
        # Slowing a stretch moves the sharp change of speed to its ends: each try slows twice as far round, to a
        # step below the slowest segment that broke.
        at = np.unique(np.searchsorted(cuts, broken, side="right") - 1)
        near = np.abs(segment[:, None] - at[None, :]).min(axis=1) <= 2**attempt
        scales[near] = np.minimum(scales[near], SLOWDOWN * scales[at].min())
    raise MsliceError(f"layer {move.layer}: no speed keeps the limits on a print line starting at "
                      f"({move.start[0]:.1f}, {move.start[1]:.1f}) mm")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One robot's motion sampled on the shared clock; every field an (n,) array.

    ``motion`` holds :class:`~mslice.motion.move.MoveKind` codes; ``move``
    the index of the move each sample belongs to.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    v_side: np.ndarray
    omega: np.ndarray
    phi: np.ndarray
    z: np.ndarray
    nozzle_x: np.ndarray
    nozzle_y: np.ndarray
    feed: np.ndarray
    extruding: np.ndarray
    layer: np.ndarray
    motion: np.ndarray
    move: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0


@dataclass(frozen=True, eq=False)
class TimedMoves:
    """Moves with their start times and profiles."""

    moves: tuple[Move, ...]
    starts: np.ndarray
    profiles: tuple[Profile1D, ...]

    @property
    def duration(self) -> float:
        return float(self.starts[-1] + self.profiles[-1].duration) if self.moves else 0.0


def time_moves(moves: Sequence[Move], limits: Limits, known: dict | None = None) -> TimedMoves:
    """Give each move its profile and start time, one after another. ``known``: profiles planned before with
    these limits, by :func:`profile_key` (reused, and the new ones added)."""
    known = {} if known is None else known
    profiles = []
    for move in moves:
        key = profile_key(move)
        if key not in known:
            known[key] = plan_profile(move, limits)
        profiles.append(known[key])
    return _one_after_another(moves, profiles)


def time_all(move_lists: Sequence[Sequence[Move]], limits: Limits, jobs: int = 1,
             known: dict | None = None) -> list[TimedMoves]:
    """:func:`time_moves` of every list, the profiles not ``known`` planned once each, on up to ``jobs``
    processes (the same profiles whatever their number)."""
    known = {} if known is None else known
    new: dict[tuple, Move] = {}
    for moves in move_lists:
        for move in moves:
            key = profile_key(move)
            if key not in known:
                new.setdefault(key, move)
    todo = list(new.values())
    chunks = [todo[k::max(jobs, 1)] for k in range(max(jobs, 1))]
    planned = map_in_order(functools.partial(_plan_profiles, limits=limits), chunks, jobs)
    for chunk, profiles in zip(chunks, planned):
        known.update(zip(map(profile_key, chunk), profiles))
    return [time_moves(moves, limits, known) for moves in move_lists]


def _plan_profiles(moves: Sequence[Move], limits: Limits) -> list[Profile1D]:
    return [plan_profile(move, limits) for move in moves]


def profile_key(move: Move) -> tuple:
    """What a move's profile depends on: the whole move but its layer and height (no rate depends on them), and
    whether it is on the first layer (whose print speed has its own cap)."""
    return (move.layer == 0, frozen_key(move, skip=("layer", "z")))


def _one_after_another(moves: Sequence[Move], profiles: Sequence[Profile1D]) -> TimedMoves:
    durations = np.array([p.duration for p in profiles])
    starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]]) if len(durations) else np.zeros(0)
    return TimedMoves(tuple(moves), starts, tuple(profiles))


def sample(timed: TimedMoves, dt: float, pressure_advance: float = 0.0, jobs: int = 1) -> Trajectory:
    """The robot's state at t = 0, dt, 2 dt, ... and at the very end, in pieces of time on up to ``jobs`` processes
    (the same samples whatever their number).

    While extruding, the feed leads the nozzle speed by ``pressure_advance``
    (s): feed = k * (speed + pressure_advance * acceleration of the nozzle).
    """
    total = timed.duration
    ticks = np.arange(0.0, total, dt) if total > 0 else np.zeros(0)
    t = np.append(ticks, total)
    names = [f.name for f in dataclasses.fields(Trajectory)]

    def rows(part: slice) -> list[np.ndarray]:
        state = state_at(timed, t[part], pressure_advance)
        return [getattr(state, name) for name in names]

    return Trajectory(**dict(zip(names, in_pieces(rows, len(t), jobs))))


def state_at(timed: TimedMoves, t: np.ndarray, pressure_advance: float = 0.0) -> Trajectory:
    """The robot's state at increasing times ``t`` (held at its last pose after the end)."""
    index = np.clip(np.searchsorted(timed.starts, t, side="right") - 1, 0, max(len(timed.moves) - 1, 0))
    n = len(t)
    columns = {name: np.zeros(n) for name in ("x", "y", "theta", "v", "v_side", "omega", "phi", "z", "nozzle_x",
                                              "nozzle_y", "feed")}
    extruding = np.zeros(n, dtype=np.int8)
    layer = np.full(n, -1, dtype=np.int64)
    motion = np.zeros(n, dtype=np.int8)
    bounds = np.searchsorted(index, np.arange(len(timed.moves) + 1))
    for k, move in enumerate(timed.moves):
        rows = slice(bounds[k], bounds[k + 1])
        if bounds[k] == bounds[k + 1]:
            continue
        u, du, ddu = timed.profiles[k].at(t[rows] - timed.starts[k])
        state, rates = move.state(u), move.rates(u)
        for name in ("x", "y", "theta", "phi", "z", "nozzle_x", "nozzle_y"):
            columns[name][rows] = getattr(state, name)
        columns["v"][rows] = rates.v * du
        columns["v_side"][rows] = rates.side * du
        columns["omega"][rows] = rates.omega * du
        columns["feed"][rows] = rates.feed * (du + pressure_advance * ddu if move.extruding else du)
        extruding[rows] = 1 if move.extruding else 0
        layer[rows] = move.layer
        motion[rows] = move.kind
    return Trajectory(t=t, extruding=extruding, layer=layer, motion=motion, move=index, **columns)
