"""The invariant checker: verifies a sampled plan against the invariants, independently of the planner.

It reads only what a plan on disk holds (each robot's sampled schedule and
pattern track, the designed walls and the resolved profile) and reports
every violation with the invariant, the robot, the time, the place and the
size. docs/architecture.md states the invariants; each has its module:
1 :mod:`~mslice.check.path`, 2 and 8 :mod:`~mslice.check.material`, 3 and 4
:mod:`~mslice.check.limits`, 5 :mod:`~mslice.check.feed`, 6
:mod:`~mslice.check.separation`, 7 :mod:`~mslice.check.patterns`, 9 :mod:`~mslice.check.visibility`; with
robots running late, 6 and layer order :mod:`~mslice.check.lag`.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..motion.timing import Trajectory
from ..pool import map_in_order
from ..projector.pattern import PatternParams, Track
from ..robot.identity import RobotId, fleet
from ..slicing.walls import LayerWalls
from .feed import check_feed, check_total
from .lag import check_lag
from .limits import check_limits, check_sideways
from .material import Material, check_clearance, check_through, printed_material
from .path import check_path
from .patterns import check_patterns, dots_where_seen
from .report import CheckParams, CheckReport, Collector
from .separation import check_separation
from .visibility import check_visibility


@dataclass(frozen=True, eq=False)
class _Plan:
    """What every part of the check reads: the plan as sampled, the walls, the profile's values, the pattern
    tracks and pattern (None for a plan checked without them) and the material printed."""

    trajectories: Sequence[Trajectory]
    walls: Sequence[LayerWalls]
    params: CheckParams
    tracks: Sequence[Track] | None
    pattern: PatternParams | None
    material: Material
    lag: float = 0.0
    """s. How late any robot may run (0: on time): the lag part checks separation and layer order then."""
    verdict_only: bool = False
    """Whether a part may stop at its first violations: the plan is to be kept or dropped, not reported on."""


def _visibility(plan: _Plan, out: Collector, robot: RobotId | None) -> None:
    if plan.tracks is not None and plan.pattern is not None and plan.params.sight is not None:
        check_visibility(out, plan.trajectories, plan.tracks, plan.params.kinematics, plan.pattern, plan.params.sight,
                         plan.material, until_found=plan.verdict_only)


def _patterns(plan: _Plan, out: Collector, robot: RobotId | None) -> None:
    if plan.tracks is not None and plan.pattern is not None:
        check_patterns(out, plan.trajectories, plan.tracks, plan.params, plan.pattern)


def _robot(plan: _Plan, out: Collector, robot: RobotId | None) -> None:
    traj = plan.trajectories[robot]
    check_path(out, robot, traj, plan.walls, plan.params)
    check_limits(out, robot, traj, plan.params)
    check_sideways(out, robot, traj, plan.params.kinematics)
    check_feed(out, robot, traj, plan.walls, plan.params)


def _total(plan: _Plan, out: Collector, robot: RobotId | None) -> None:
    check_total(out, plan.trajectories, plan.walls, plan.params)


def _separation(plan: _Plan, out: Collector, robot: RobotId | None) -> None:
    robots = fleet(len(plan.trajectories))
    for first in robots:
        for second in robots[first + 1:]:
            check_separation(out, first, second, plan.trajectories[first], plan.trajectories[second], plan.params)


def _material(plan: _Plan, out: Collector, robot: RobotId | None) -> None:
    for each, traj in zip(fleet(len(plan.trajectories)), plan.trajectories):
        check_clearance(out, each, traj, plan.material, plan.params)
        check_through(out, each, traj, plan.material, plan.params)


def _lag(plan: _Plan, out: Collector, robot: RobotId | None) -> None:
    if plan.lag > 0:
        check_lag(out, plan.trajectories, plan.params, plan.lag)


PARTS: dict[str, Callable[[_Plan, Collector, RobotId | None], None]] = {
    "visibility": _visibility, "patterns": _patterns, "robot": _robot, "total": _total, "separation": _separation,
    "material": _material, "lag": _lag}
"""The checker's independent parts by name, each run whole in one process (``robot``: one robot's path, limits and
feed; the others cover every robot at once). Every invariant is checked in exactly one part for each robot, so
the report is the same however they are spread."""


PATTERN_PARTS = ("visibility", "patterns")
"""The pattern's parts (invariants 9 and 7), which a try that is only kept or dropped runs first."""


def parts(robots: int) -> list[tuple[str, RobotId | None]]:
    """The parts to run for a plan of ``robots`` robots, visibility (the longest) first."""
    return [("visibility", None), ("patterns", None)] + [("robot", r) for r in fleet(robots)] + [
        ("total", None), ("separation", None), ("material", None), ("lag", None)]


def _part(plan: _Plan, part: tuple[str, RobotId | None]) -> Collector:
    name, robot = part
    out = Collector()
    PARTS[name](plan, out, robot)
    return out


def check_plan(trajectories: Sequence[Trajectory], walls: Sequence[LayerWalls], params: CheckParams,
               tracks: Sequence[Track] | None = None, pattern: PatternParams | None = None,
               jobs: int = 1, lag: float = 0.0, verdict_only: bool = False, pattern_first: bool = False) -> CheckReport:
    """Verify invariants 1-6 and 8 on the sampled trajectories of all robots, and 7 and 9 given their pattern
    tracks; with ``lag``, separation and layer order also with any robot up to that late (:mod:`.lag`); on up to
    ``jobs`` processes, with the same report whatever their number.

    ``verdict_only``: a plan that fails will be dropped or refused, not written, so the visibility part may stop at
    the first block of frames that fails (the report is then ``partial``); ``pattern_first`` besides: the pattern's
    parts run before the others, which run only where they pass. A plan that passes gets the whole report either
    way.
    """
    plan = _Plan(list(trajectories), list(walls), params, tracks, pattern, printed_material(trajectories), lag,
                 verdict_only)
    todo = parts(len(trajectories))
    found = []
    if verdict_only and pattern_first:
        found = map_in_order(functools.partial(_part, plan), [p for p in todo if p[0] in PATTERN_PARTS], jobs)
        if any(part.violations for part in found):
            return dataclasses.replace(_merged(found, trajectories), partial=True)
        todo = [p for p in todo if p[0] not in PATTERN_PARTS]
    report = _merged(found + map_in_order(functools.partial(_part, plan), todo, jobs), trajectories)
    return dataclasses.replace(report, partial=verdict_only and 9 in report.counts)


def pattern_fails(trajectories: Sequence[Trajectory], tracks: Sequence[Track], robot: int, pattern: PatternParams,
                  params: CheckParams, material: Material) -> bool:
    """Whether robot ``robot``'s (from 0) pattern, over the frames its track holds (the others' tracks may hold
    none), fails for where it is drawn: a dot unseen by its camera (invariant 9), off the image or on a robot
    (invariant 7). The planner asks it of stretches of a plan; :func:`check_plan` decides."""
    out = Collector()
    if params.sight is not None:
        check_visibility(out, trajectories, tracks, params.kinematics, pattern, params.sight, material,
                         until_found=True)
    if not out.violations:
        dots_where_seen(out, trajectories, tracks, params.kinematics, pattern, slice(None))
    return bool(out.violations)


def _merged(found: Sequence[Collector], trajectories: Sequence[Trajectory]) -> CheckReport:
    """One report of the parts' findings, in order of invariant, robot and time, each named with the layer its
    robot was on."""
    violations, counts = [], {}
    for part in found:
        violations += [dataclasses.replace(v, layer=_layer_at(trajectories[v.robot], v.t)) for v in part.violations]
        for invariant, count in part.counts.items():
            counts[invariant] = counts.get(invariant, 0) + count
    violations.sort(key=lambda v: (v.invariant, v.robot, v.t))
    return CheckReport(tuple(violations), dict(sorted(counts.items())), sum(len(t.t) for t in trajectories))


def _layer_at(trajectory: Trajectory, t: float) -> int:
    """The layer of the sample at or just before ``t`` (-1 off the layers)."""
    if len(trajectory.t) == 0:
        return -1
    k = int(np.searchsorted(trajectory.t, t, side="right")) - 1
    return int(trajectory.layer[max(k, 0)])


def check_calibration_run(trajectory: Trajectory, params: CheckParams) -> CheckReport:
    """Invariants 3 and 4 on a calibration run's motion: it prints nothing and is driven alone, so the others do
    not apply."""
    out = Collector()
    check_limits(out, RobotId(0), trajectory, params)
    check_sideways(out, RobotId(0), trajectory, params.kinematics)
    out.violations.sort(key=lambda v: (v.invariant, v.robot, v.t))
    return CheckReport(tuple(out.violations), dict(out.counts), len(trajectory.t))
