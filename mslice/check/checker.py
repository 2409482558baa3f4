"""The invariant checker: verifies a sampled plan against DESIGN.md, independently of the planner.

It reads only what a plan on disk holds (each robot's sampled schedule, the
designed walls and the resolved profile) and reports every violation with
the invariant, the robot, the time, the place and the size. Invariants
checked here:

1. While extruding, the nozzle is on the designed wall path (within
   ``path_tolerance``), and the schedule's nozzle columns agree with its base
   pose and arm angle through the kinematics. A fixed-arm ``sweep`` is
   declared off the path: it starts and ends on it, and between, the base
   stands still and the arm holds its angle.
2. No base (disc grown by the clearance) comes within half a bead of
   material printed before that instant, by any robot.
3. Every limit holds: base speed, turn rate, accelerations, jerks, wheel
   speeds, arm range, rate and acceleration, z range and speed.
4. The base never moves sideways.
5. Filament feed is proportional to nozzle speed while extruding (in
   overprint passes by ``overprint_flow`` of that) and zero on other motion
   (lifts may retract and prime); the total matches the design, less the
   wall that sweeps leave out (measured along the wall between their ends).
6. The shapes of any two robots (base disc, arm capsule) keep at least the
   fleet's safety distance at every instant; a robot whose schedule has
   ended stays where it stopped.
7. Each robot's pattern track is its schedule's base pose at the same
   instant through the homography (within half a pixel); no pattern dot ever
   leaves the projected image or falls on a robot's base or arm.
8. The nozzle never moves through material standing higher than its tip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import shapely

from ..slicing.bead import bead_area
from ..robot.kinematics import DiffDriveArm
from ..projector.pattern import Track, base_pose_at, dots_on_floor, pattern_pose
from ..projector.homography import Homography
from ..motion.timing import MOTIONS, Limits, Trajectory
from ..slicing.walls import LayerWalls

NAMES = {
    1: "nozzle on the wall path",
    2: "base clear of printed material",
    3: "limits",
    4: "no sideways motion",
    5: "feed proportional to nozzle speed",
    6: "robots keep the safety distance",
    7: "patterns on the shared clock, in the image, off the robots",
    8: "nozzle never through material",
}

KEEP = 20
"""Violations kept per invariant and robot (all are counted)."""


@dataclass(frozen=True)
class CheckParams:
    """The resolved profile values the checker uses, in house units."""

    kinematics: DiffDriveArm
    limits: Limits
    bead_width: float
    filament_diameter: float
    path_tolerance: float
    z_travel: float
    overprint_flow: float = 0.0
    pressure_advance: float = 0.0
    safety_distance: float = 0.0
    resolution: dict = field(default_factory=dict)
    """Rounding step of each schedule column as written (mm, rad, s); finite differences allow for it."""
    overlap: dict = field(default_factory=dict)
    """Wall length (mm) printed twice at junctions between robots, per layer index: declared extra material
    (negative where edge passes leave wall out at their joints)."""


@dataclass(frozen=True)
class Violation:
    """One breach of an invariant: where, when and by how much."""

    invariant: int
    robot: int
    t: float
    x: float
    y: float
    amount: float
    unit: str
    detail: str

    def __str__(self) -> str:
        return (f"invariant {self.invariant} ({NAMES[self.invariant]}) fails for robot {self.robot} at t = {self.t:.2f} s, "
                f"({self.x:.1f}, {self.y:.1f}) mm: {self.detail} by {self.amount:.4g} {self.unit}")


@dataclass(frozen=True)
class CheckReport:
    """Every violation found (up to KEEP per invariant and robot) and how many there were."""

    violations: tuple[Violation, ...]
    counts: dict = field(default_factory=dict)
    samples: int = 0

    @property
    def ok(self) -> bool:
        return not self.violations

    def summary(self) -> dict:
        return {
            "ok": self.ok,
            "samples": self.samples,
            "invariants": {str(k): {"name": v, "violations": int(self.counts.get(k, 0))} for k, v in NAMES.items()},
            "first": [str(v) for v in self.violations[:10]],
        }


class _Collector:
    def __init__(self):
        self.violations: list[Violation] = []
        self.counts: dict[int, int] = {}

    def add(self, invariant, robot, traj: Trajectory, mask, excess, unit, detail):
        """Record the samples where ``mask`` holds; ``excess`` the size there."""
        rows = np.flatnonzero(mask)
        if len(rows) == 0:
            return
        self.counts[invariant] = self.counts.get(invariant, 0) + len(rows)
        excess = np.broadcast_to(np.asarray(excess, dtype=np.float64), mask.shape)
        for i in rows[:KEEP]:
            self.violations.append(Violation(invariant, robot, float(traj.t[i]), float(traj.x[i]), float(traj.y[i]),
                                             float(excess[i]), unit, detail))


@dataclass(frozen=True, eq=False)
class PatternParams:
    """What invariant 7 needs: the projector and the servo pattern, in house units."""

    homography: Homography
    resolution: tuple[int, int]
    layout: np.ndarray
    offset: tuple[float, float]
    dot_size: float


def check_plan(trajectories: Sequence[Trajectory], walls: Sequence[LayerWalls], params: CheckParams,
               tracks: Sequence[Track] | None = None, pattern: PatternParams | None = None) -> CheckReport:
    """Verify invariants 1-6 and 8 on the sampled trajectories of all robots, and 7 given their pattern tracks."""
    out = _Collector()
    if tracks is not None and pattern is not None:
        _patterns(out, trajectories, tracks, params, pattern)
    for robot, traj in enumerate(trajectories, start=1):
        _path(out, robot, traj, walls, params)
        _limits(out, robot, traj, params)
        _sideways(out, robot, traj)
        _feed(out, robot, traj, walls, params)
    for first in range(len(trajectories)):
        for second in range(first + 1, len(trajectories)):
            _separation(out, first + 1, second + 1, trajectories[first], trajectories[second], params)
    material = _material(trajectories)
    for robot, traj in enumerate(trajectories, start=1):
        _clearance(out, robot, traj, material, params)
        _through(out, robot, traj, material, params)
    designed = design_filament(walls, params.bead_width, params.filament_diameter, params.overlap)
    designed -= sum(left_out_filament(traj, walls, params.bead_width, params.filament_diameter) for traj in trajectories)
    pushed = total_filament(trajectories)
    if abs(pushed - designed) > 0.005 * designed + 1e-6:
        last = trajectories[0]
        end = np.zeros(len(last.t), dtype=bool)
        end[-1] = True
        out.add(5, 1, last, end, abs(pushed - designed), "mm of filament",
                f"total filament {pushed:.1f} mm differs from the design's {designed:.1f} mm")
    out.violations.sort(key=lambda v: (v.invariant, v.robot, v.t))
    return CheckReport(tuple(out.violations), dict(out.counts), sum(len(t.t) for t in trajectories))


def _path(out, robot, traj, walls, params):
    kin = params.kinematics
    nozzle = kin.nozzle(traj.x, traj.y, traj.theta, traj.phi)
    gap = np.hypot(nozzle[:, 0] - traj.nozzle_x, nozzle[:, 1] - traj.nozzle_y)
    out.add(1, robot, traj, gap > 1e-4, gap, "mm", "nozzle columns disagree with base pose and arm angle")
    by_layer = {lw.layer.index: lw for lw in walls}
    extruding = traj.extruding.astype(bool)
    distance = np.zeros(len(traj.t))
    for layer in np.unique(traj.layer[extruding]):
        rows = np.flatnonzero(extruding & (traj.layer == layer))
        lw = by_layer.get(int(layer))
        if lw is None or not lw.loops:
            distance[rows] = math.inf
            continue
        segments = _loop_segments(lw)
        tree = shapely.STRtree(segments)
        points = shapely.points(traj.nozzle_x[rows], traj.nozzle_y[rows])
        _, d = tree.query_nearest(points, return_distance=True, all_matches=False)
        distance[rows] = d
        wrong_z = np.abs(traj.z[rows] - lw.layer.z) > 1e-6
        out.add(1, robot, traj, _mask(len(traj.t), rows[wrong_z]), np.abs(traj.z - lw.layer.z), "mm",
                f"extruding at a height other than layer {int(layer)}'s")
    tol = params.path_tolerance
    declared = np.zeros(len(traj.t), dtype=bool)
    for first, last in sweep_runs(traj):
        declared[first + 1:last] = True
        rows = np.arange(first, last + 1)
        moved = np.maximum(np.hypot(traj.x[rows] - traj.x[first], traj.y[rows] - traj.y[first]),
                           kin.reach * np.abs(traj.phi[rows] - traj.phi[first]))
        out.add(1, robot, traj, _mask(len(traj.t), rows[moved > tol]), _spread(moved, rows, len(traj.t)), "mm",
                "a fixed-arm sweep whose base or arm moves")
    out.add(1, robot, traj, extruding & ~declared & (distance > tol), distance - tol, "mm",
            "extruding off the designed wall path")


def sweep_runs(traj: Trajectory) -> list[tuple[int, int]]:
    """First and last row of each run of ``sweep`` samples."""
    sweeping = np.concatenate([[False], traj.motion == MOTIONS.index("sweep"), [False]]).astype(np.int8)
    edges = np.diff(sweeping)
    return list(zip(np.flatnonzero(edges == 1).tolist(), (np.flatnonzero(edges == -1) - 1).tolist()))


def left_out_filament(traj: Trajectory, walls: Sequence[LayerWalls], bead_width: float, filament_diameter: float) -> float:
    """Filament the walls would have taken where the robot's sweeps round corners off.

    For each sweep, the wall between where it leaves the path and where it
    comes back, measured along the loop both ends lie on (the shorter way).
    """
    by_layer = {lw.layer.index: lw for lw in walls}
    area = math.pi * filament_diameter**2 / 4
    total = 0.0
    for first, last in sweep_runs(traj):
        lw = by_layer.get(int(traj.layer[first]))
        if lw is None or not lw.loops:
            continue
        ends = shapely.points([traj.nozzle_x[first], traj.nozzle_x[last]], [traj.nozzle_y[first], traj.nozzle_y[last]])
        rings = [shapely.LinearRing(loop.points) for loop in lw.loops]
        ring = min(rings, key=lambda r: float(shapely.distance(ends, r).max()))
        along = np.abs(np.diff(shapely.line_locate_point(ring, ends)))[0]
        total += min(along, ring.length - along) * bead_area(bead_width, lw.layer.height) / area
    return total


def _spread(values, rows, n):
    full = np.zeros(n)
    full[rows] = values
    return full


def _mask(n, rows):
    mask = np.zeros(n, dtype=bool)
    mask[rows] = True
    return mask


def _loop_segments(lw: LayerWalls) -> np.ndarray:
    pieces = []
    for loop in lw.loops:
        closed = np.vstack([loop.points, loop.points[:1]])
        pieces.append(np.stack([closed[:-1], closed[1:]], axis=1))
    return shapely.linestrings(np.concatenate(pieces))


def _rate(values, t):
    dt = np.diff(t)
    return np.diff(values) / np.where(dt > 0, dt, np.inf), dt


def _limits(out, robot, traj, params):
    lim, kin = params.limits, params.kinematics
    eps = 1e-6
    t = traj.t
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    res = params.resolution

    def slack(column, order):
        """How much rounding a column to its written precision can add to its order-th finite difference."""
        return 2.0**order * res.get(column, 0.0) / dt**order

    def over(values, limit, unit, what, rows=None, allowance=0.0):
        values = np.abs(values)
        mask = values > limit * (1 + eps) + allowance + 1e-9
        full, excess = np.zeros(len(t), dtype=bool), np.zeros(len(t))
        index = np.arange(len(values)) if rows is None else rows
        full[index] = mask
        excess[index] = values - limit
        out.add(3, robot, traj, full, excess, unit, what)

    over(traj.v, lim.max_speed, "mm/s", "base speed above max_speed")
    over(traj.omega, lim.max_angular_speed, "rad/s", "turn rate above max_angular_speed")
    left, right = kin.wheel_speeds(traj.v, traj.omega)
    over(np.maximum(np.abs(left), np.abs(right)), lim.max_wheel_speed, "mm/s", "wheel speed above max_wheel_speed")
    rows = np.arange(len(t) - 1)
    accel, _ = _rate(traj.v, t)
    over(accel, lim.max_accel, "mm/s^2", "base acceleration above max_accel", rows, slack("v", 1))
    angular_accel, _ = _rate(traj.omega, t)
    over(angular_accel, lim.max_angular_accel, "rad/s^2", "angular acceleration above max_angular_accel", rows,
         slack("omega", 1))
    arm_rate, _ = _rate(traj.phi, t)
    over(arm_rate, lim.max_arm_rate, "rad/s", "arm rate above max_arm_rate", rows, slack("phi", 1))
    z_rate, _ = _rate(traj.z, t)
    over(z_rate, lim.max_z_speed, "mm/s", "z speed above max_z_speed", rows, slack("z", 1))
    if len(t) > 2:
        mid = 0.5 * (t[1:] + t[:-1])
        rows2 = np.arange(1, len(t) - 1)
        jerk, _ = _rate(accel, mid)
        over(jerk, lim.max_jerk, "mm/s^3", "base jerk above max_jerk", rows2, slack("v", 2))
        angular_jerk, _ = _rate(angular_accel, mid)
        over(angular_jerk, lim.max_angular_jerk, "rad/s^3", "angular jerk above max_angular_jerk", rows2, slack("omega", 2))
        arm_accel, _ = _rate(arm_rate, mid)
        over(arm_accel, lim.max_arm_accel, "rad/s^2", "arm acceleration above max_arm_accel", rows2, slack("phi", 2))
    low, high = kin.phi_min, kin.phi_max
    out.add(3, robot, traj, (traj.phi < low - eps) | (traj.phi > high + eps),
            np.maximum(low - traj.phi, traj.phi - high), "rad", "arm angle outside phi_min..phi_max")
    out.add(3, robot, traj, (traj.z < -eps) | (traj.z > params.z_travel + eps),
            np.maximum(-traj.z, traj.z - params.z_travel), "mm", "nozzle height outside the z travel")


def _sideways(out, robot, traj):
    if len(traj.t) < 2:
        return
    step_x, step_y = np.diff(traj.x), np.diff(traj.y)
    heading = 0.5 * (traj.theta[1:] + traj.theta[:-1])
    dt = np.diff(traj.t)
    lateral = (-np.sin(heading) * step_x + np.cos(heading) * step_y) / np.where(dt > 0, dt, np.inf)
    mask = np.zeros(len(traj.t), dtype=bool)
    mask[:-1] = np.abs(lateral) > 0.01
    excess = np.zeros(len(traj.t))
    excess[:-1] = np.abs(lateral)
    out.add(4, robot, traj, mask, excess, "mm/s", "base moving across its heading")


def _feed(out, robot, traj, walls, params):
    width = params.bead_width
    filament_area = math.pi * params.filament_diameter**2 / 4
    extruding = traj.extruding.astype(bool)
    top = max([lw.layer.index for lw in walls] + [int(traj.layer.max(initial=0))]) + 1
    per_layer = np.zeros(top + 1)
    for lw in walls:
        per_layer[lw.layer.index] = bead_area(width, lw.layer.height) / filament_area
    k = per_layer[np.where(traj.layer >= 0, traj.layer, top)]
    # Overprint passes are declared extra material: a share of a bead, as the profile says.
    k = np.where(traj.motion == MOTIONS.index("overprint"), k * params.overprint_flow, k)
    if len(traj.t) >= 2:
        dt = np.diff(traj.t)
        nozzle_step = np.hypot(np.diff(traj.nozzle_x), np.diff(traj.nozzle_y))
        fed = 0.5 * (traj.feed[1:] + traj.feed[:-1]) * dt
        both = extruding[1:] & extruding[:-1]
        expected = k[1:] * nozzle_step
        if params.pressure_advance > 0:
            # The lead adds pressure_advance times the change of nozzle speed (central differences at the samples).
            speed = np.zeros(len(traj.t))
            speed[1:-1] = (nozzle_step[1:] + nozzle_step[:-1]) / np.maximum(dt[1:] + dt[:-1], 1e-12)
            speed[~extruding] = 0.0
            expected = expected + k[1:] * params.pressure_advance * np.diff(speed)
        error = np.abs(fed - expected)
        # Trapezoids of feed against chords of the path differ by up to jerk * dt^3 / 12 (in nozzle mm).
        allowance = 5.0 * k[1:] * params.limits.max_jerk * dt**3 / 12.0
        allowance = allowance + k[1:] * params.pressure_advance * params.limits.max_jerk * dt**2
        bad = both & (error > 0.01 * np.abs(expected) + allowance + 1e-4)
        mask = np.zeros(len(traj.t), dtype=bool)
        mask[:-1] = bad
        excess = np.zeros(len(traj.t))
        excess[:-1] = error
        out.add(5, robot, traj, mask, excess, "mm of filament", "feed not proportional to nozzle speed")
    lift = traj.motion == MOTIONS.index("lift")
    stray = ~extruding & ~lift & (np.abs(traj.feed) > 1e-9)
    out.add(5, robot, traj, stray, np.abs(traj.feed), "mm/s", "filament fed while not printing")


def design_filament(walls: Sequence[LayerWalls], bead_width: float, filament_diameter: float,
                    overlap: dict | None = None) -> float:
    """Filament length the walls need, by design, with ``overlap`` (mm of wall per layer index) printed twice."""
    area = math.pi * filament_diameter**2 / 4
    extra = overlap or {}
    return sum((lw.length + extra.get(lw.layer.index, 0.0)) * bead_area(bead_width, lw.layer.height) for lw in walls) / area


def total_filament(trajectories: Sequence[Trajectory], motion: str | None = None) -> float:
    """Filament pushed while printing walls (or in the ``motion`` given: ``overprint`` passes, ``sweep``s), by trapezoids."""
    total = 0.0
    declared = [MOTIONS.index(kind) for kind in ("overprint", "sweep")]
    for traj in trajectories:
        if len(traj.t) < 2:
            continue
        both = traj.extruding[1:].astype(bool) & traj.extruding[:-1].astype(bool)
        if motion is None:
            both &= ~np.isin(traj.motion[1:], declared) | ~np.isin(traj.motion[:-1], declared)
        else:
            kind = MOTIONS.index(motion)
            both &= (traj.motion[1:] == kind) & (traj.motion[:-1] == kind)
        total += float((0.5 * (traj.feed[1:] + traj.feed[:-1]) * np.diff(traj.t))[both].sum())
    return total


@dataclass(frozen=True, eq=False)
class _Material:
    """Printed material as short pieces: geometry, when each piece started and finished, its top height."""

    pieces: np.ndarray
    first: np.ndarray
    last: np.ndarray
    top: np.ndarray
    tree: shapely.STRtree
    segments: dict


PIECE = 100
"""Samples per material piece: coarse pieces first, exact sample segments where timing matters."""


def _material(trajectories: Sequence[Trajectory]) -> _Material:
    pieces, first, last, top, segments = [], [], [], [], {}
    for traj in trajectories:
        extruding = traj.extruding.astype(bool)
        both = np.flatnonzero(extruding[1:] & extruding[:-1])
        if len(both) == 0:
            continue
        # Runs of consecutive printed intervals, cut into pieces of at most PIECE intervals.
        breaks = np.flatnonzero(np.diff(both) != 1) + 1
        for run in np.split(both, breaks):
            for start in range(0, len(run), PIECE):
                chunk = run[start:start + PIECE]
                rows = np.append(chunk, chunk[-1] + 1)
                xy = np.column_stack([traj.nozzle_x[rows], traj.nozzle_y[rows]])
                segments[len(pieces)] = (xy, traj.t[rows])
                pieces.append(shapely.linestrings(xy) if len(xy) >= 2 else shapely.points(xy[0]))
                first.append(traj.t[rows[1]])
                last.append(traj.t[rows[-1]])
                top.append(float(traj.z[rows].max()))
    pieces_arr = np.array(pieces, dtype=object)
    return _Material(pieces_arr, np.array(first), np.array(last), np.array(top), shapely.STRtree(pieces_arr), segments)


def _near_material(material: _Material, x, y, t, distance):
    """Pairs (sample, piece) where the piece is within ``distance`` of the point and some of it exists at t."""
    if len(material.pieces) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0)
    points = shapely.points(x, y)
    sample, piece = material.tree.query(points, predicate="dwithin", distance=distance)
    exists = material.first[piece] <= t[sample]
    sample, piece = sample[exists], piece[exists]
    gap = shapely.distance(points[sample], material.pieces[piece])
    # Where the piece was still being printed, measure only to what was already there.
    partial = np.flatnonzero(material.last[piece] > t[sample])
    for k in partial:
        xy, times = material.segments[int(piece[k])]
        done = np.flatnonzero(times[1:] <= t[sample[k]])
        if len(done) == 0:
            gap[k] = math.inf
            continue
        upto = xy[: done[-1] + 2]
        gap[k] = shapely.distance(points[sample[k]], shapely.linestrings(upto))
    keep = gap <= distance
    return sample[keep], piece[keep], gap[keep]


def _clearance(out, robot, traj, material, params):
    kin = params.kinematics
    need = kin.base_radius + kin.clearance + 0.5 * params.bead_width
    rows = np.flatnonzero(_maybe_within(material, traj.x, traj.y, need))
    sample, _, gap = _near_material(material, traj.x[rows], traj.y[rows], traj.t[rows], need - 1e-6)
    mask = np.zeros(len(traj.t), dtype=bool)
    excess = np.zeros(len(traj.t))
    mask[rows[sample]] = True
    np.maximum.at(excess, rows[sample], need - gap)
    out.add(2, robot, traj, mask, excess, "mm", "base (with clearance) closer to printed walls than allowed")


STRIDE = 16
"""Samples per window of the coarse clearance pass."""


def _maybe_within(material: _Material, x, y, distance) -> np.ndarray:
    """Samples that may come within ``distance`` of material at some time: all but the windows of STRIDE samples
    whose first lies farther than that, plus how far the window spreads, from everything ever printed."""
    n = len(x)
    if len(material.pieces) == 0 or n == 0:
        return np.zeros(n, dtype=bool)
    windows = -(-n // STRIDE)
    pad = windows * STRIDE - n
    wx = np.concatenate([x, np.full(pad, x[-1])]).reshape(windows, STRIDE)
    wy = np.concatenate([y, np.full(pad, y[-1])]).reshape(windows, STRIDE)
    spread = np.hypot(wx - wx[:, :1], wy - wy[:, :1]).max(axis=1)
    reach = distance + spread
    points = shapely.points(wx[:, 0], wy[:, 0])
    window, piece = material.tree.query(points, predicate="dwithin", distance=float(reach.max()))
    near = np.zeros(windows, dtype=bool)
    gap = shapely.distance(points[window], material.pieces[piece])
    near[window[gap <= reach[window]]] = True
    return np.repeat(near, STRIDE)[:n]


def _through(out, robot, traj, material, params):
    if len(material.pieces) == 0:
        return
    # Only samples below the highest material printed so far can be inside material: find those first.
    order = np.argsort(material.first, kind="stable")
    highest = np.maximum.accumulate(material.top[order])
    printed = np.searchsorted(material.first[order], traj.t, side="right")
    below = np.flatnonzero((printed > 0) & (traj.z < highest[np.maximum(printed - 1, 0)] - 1e-6))
    if len(below) == 0:
        return
    mask = np.zeros(len(traj.t), dtype=bool)
    excess = np.zeros(len(traj.t))
    # Samples by the lowest material top above them, each measured against only the material that high
    # (a nozzle below a stack of walls is over every layer of it, and only the top few matter).
    levels = np.unique(material.top)
    level = np.searchsorted(levels, traj.z[below] + 1e-6, side="right")
    for k in np.unique(level):
        rows = below[level == k]
        higher = np.flatnonzero((material.top >= levels[k]) & (material.first <= traj.t[rows].max()))
        if len(higher) == 0:
            continue
        sample, piece, _ = _near_material(_subset(material, higher), traj.nozzle_x[rows], traj.nozzle_y[rows],
                                          traj.t[rows], 0.5 * params.bead_width)
        mask[rows[sample]] = True
        np.maximum.at(excess, rows[sample], material.top[higher[piece]] - traj.z[rows[sample]])
    out.add(8, robot, traj, mask, excess, "mm", "nozzle below the top of printed material it is over")


def _subset(material: _Material, pieces: np.ndarray) -> _Material:
    """The material of the given pieces only."""
    geometry = material.pieces[pieces]
    return _Material(geometry, material.first[pieces], material.last[pieces], material.top[pieces],
                     shapely.STRtree(geometry), {new: material.segments[int(old)] for new, old in enumerate(pieces)})


def _held(traj: Trajectory, n: int) -> dict[str, np.ndarray]:
    """Pose columns of ``traj`` over n samples of the shared clock, the last pose held after its end."""
    rows = np.minimum(np.arange(n), len(traj.t) - 1)
    return {name: getattr(traj, name)[rows] for name in ("x", "y", "theta", "phi")}


def pair_gaps(one: Trajectory, other: Trajectory, kinematics: DiffDriveArm) -> tuple[np.ndarray, np.ndarray]:
    """Times and gaps between two robots' shapes on the shared clock (a robot whose schedule ended stays put)."""
    n = max(len(one.t), len(other.t))
    a, b = _held(one, n), _held(other, n)
    poses = [tuple(p[k] for k in ("x", "y", "theta", "phi")) for p in (a, b)]
    return (one.t if len(one.t) >= len(other.t) else other.t), kinematics.gap(*poses)


def closest_approach(trajectories: Sequence[Trajectory], kinematics: DiffDriveArm) -> dict | None:
    """The least gap between any two robots' shapes over the whole plan: how much, when, where, which robots."""
    best = None
    for first in range(len(trajectories)):
        for second in range(first + 1, len(trajectories)):
            t, gap = pair_gaps(trajectories[first], trajectories[second], kinematics)
            i = int(np.argmin(gap))
            if best is None or gap[i] < best["gap"]:
                held = _held(trajectories[first], len(t))
                best = {"gap": round(float(gap[i]), 3), "t": round(float(t[i]), 3), "robots": [first + 1, second + 1],
                        "at": [round(float(held["x"][i]), 3), round(float(held["y"][i]), 3)]}
    return best


def _separation(out, first, second, one: Trajectory, other: Trajectory, params):
    """Invariant 6 for one pair of robots, sample by sample of the shared clock."""
    _, gap = pair_gaps(one, other, params.kinematics)
    shortfall = params.safety_distance - gap
    longer = one if len(one.t) >= len(other.t) else other
    rows = shortfall > 1e-6
    out.add(6, first, longer, rows, shortfall, "mm", f"robots {first} and {second} closer than the safety distance")


FRAME_CHUNK = 100_000
"""Frames checked at once for invariant 7 (bounds the memory of long prints)."""


def _frame_violation(out, robot, t, x, y, amount, unit, detail, count):
    out.counts[7] = out.counts.get(7, 0) + count
    if sum(1 for v in out.violations if v.invariant == 7 and v.robot == robot) < KEEP:
        out.violations.append(Violation(7, robot, float(t), float(x), float(y), float(amount), unit, detail))


def _patterns(out, trajectories, tracks, params, pattern):
    """Invariant 7: tracks follow the schedules; dots stay in the image and off every robot."""
    kin = params.kinematics
    width, height = pattern.resolution
    radius = 0.5 * pattern.dot_size
    for robot, (traj, track) in enumerate(zip(trajectories, tracks), start=1):
        x, y, theta = base_pose_at(traj, track.t)
        centre, heading = pattern_pose(x, y, theta, pattern.offset)
        expected = pattern.homography.to_pixels(centre)
        miss = np.hypot(expected[:, 0] - track.u, expected[:, 1] - track.v)
        off = np.flatnonzero(miss > 0.5)
        if len(off):
            i = off[0]
            _frame_violation(out, robot, track.t[i], track.x[i], track.y[i], miss[i] - 0.5, "px",
                             f"pattern frame {int(track.frame[i])} is off the schedule's pose", len(off))
        turned = np.abs(np.angle(np.exp(1j * (heading - track.theta))))
        if (turned > 1e-3).any():
            i = int(np.argmax(turned > 1e-3))
            _frame_violation(out, robot, track.t[i], track.x[i], track.y[i], turned[i], "rad",
                             f"pattern frame {int(track.frame[i])} turned from the schedule's heading", int((turned > 1e-3).sum()))
    for start in range(0, max((len(tr.t) for tr in tracks), default=0), FRAME_CHUNK):
        _pattern_chunk(out, trajectories, tracks, params, pattern, slice(start, start + FRAME_CHUNK), kin, width, height, radius)


def _pattern_chunk(out, trajectories, tracks, params, pattern, rows, kin, width, height, radius):
    poses = []
    for traj, track in zip(trajectories, tracks):
        t = track.t[rows]
        x, y, theta = base_pose_at(traj, t)
        phi = np.interp(np.clip(t, traj.t[0], traj.t[-1]), traj.t, traj.phi)
        poses.append((x, y, theta, phi))
    for robot, track in enumerate(tracks, start=1):
        part = Track(*(getattr(track, f)[rows] for f in ("frame", "t", "x", "y", "theta", "u", "v", "angle")))
        if len(part.t) == 0:
            continue
        dots = dots_on_floor(part, pattern.layout)
        frames, count = dots.shape[:2]
        flat = dots.reshape(-1, 2)
        pixels = pattern.homography.to_pixels(flat)
        # A dot's radius in pixels, from the local scale of the mapping.
        scale = np.linalg.norm(pattern.homography.to_pixels(flat + [radius, 0.0]) - pixels, axis=1)
        outside = np.maximum.reduce([scale - pixels[:, 0], pixels[:, 0] + scale - width, scale - pixels[:, 1],
                                     pixels[:, 1] + scale - height])
        bad = np.flatnonzero(outside > 0)
        if len(bad):
            i = bad[0]
            u, v = pixels[i]
            _frame_violation(out, robot, part.t[i // count], flat[i, 0], flat[i, 1], outside[i], "px",
                             f"a pattern dot leaves the projected image (at pixel {u:.1f}, {v:.1f})", len(bad))
        for other, pose in enumerate(poses, start=1):
            depth = radius - kin.body_distance(flat, tuple(np.repeat(a, count) for a in pose))
            covered = np.flatnonzero(depth > 0)
            if len(covered):
                i = covered[0]
                whose = "its own" if other == robot else f"robot {other}'s"
                _frame_violation(out, robot, part.t[i // count], flat[i, 0], flat[i, 1], depth[i], "mm",
                                 f"a pattern dot falls on {whose} body", len(covered))
