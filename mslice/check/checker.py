"""The invariant checker: verifies a sampled plan against the invariants, independently of the planner.

It reads only what a plan on disk holds (each robot's sampled schedule and
pattern track, the designed walls and the resolved profile) and reports
every violation with the invariant, the robot, the time, the place and the
size. docs/architecture.md states the invariants; each has its module:
1 :mod:`~mslice.check.path`, 2 and 8 :mod:`~mslice.check.material`, 3 and 4
:mod:`~mslice.check.limits`, 5 :mod:`~mslice.check.feed`, 6
:mod:`~mslice.check.separation`, 7 :mod:`~mslice.check.patterns`, 9 :mod:`~mslice.check.visibility`.
"""

from __future__ import annotations

import functools
from typing import Sequence

from ..motion.timing import Trajectory
from ..pool import map_in_order
from ..projector.pattern import PatternParams, Track
from ..slicing.walls import LayerWalls
from .feed import check_feed, check_total
from .limits import check_limits, check_sideways
from .material import Material, check_clearance, check_through, printed_material
from .path import check_path
from .patterns import check_patterns
from .report import CheckParams, CheckReport, Collector
from .separation import check_separation
from .visibility import check_visibility


def parts(robots: int) -> list[str]:
    """The checker's independent parts, each run whole in one process: visibility (the longest, so first),
    the patterns, each robot's path, limits and feed, the total material, separation and material. Every
    invariant is checked in exactly one part for each robot, so the report is the same however they are
    spread."""
    return ["visibility", "patterns"] + [f"robot {r}" for r in range(1, robots + 1)] + ["total", "separation",
                                                                                         "material"]


def _part(trajectories: Sequence[Trajectory], walls: Sequence[LayerWalls], params: CheckParams,
          tracks: Sequence[Track] | None, pattern: PatternParams | None, material: Material, name: str) -> Collector:
    out = Collector()
    if name == "patterns":
        if tracks is not None and pattern is not None:
            check_patterns(out, trajectories, tracks, params, pattern)
    elif name == "total":
        check_total(out, trajectories, walls, params)
    elif name.startswith("robot "):
        robot = int(name.split()[1])
        traj = trajectories[robot - 1]
        check_path(out, robot, traj, walls, params)
        check_limits(out, robot, traj, params)
        check_sideways(out, robot, traj)
        check_feed(out, robot, traj, walls, params)
    elif name == "separation":
        for first in range(len(trajectories)):
            for second in range(first + 1, len(trajectories)):
                check_separation(out, first + 1, second + 1, trajectories[first], trajectories[second], params)
    elif name == "material":
        for robot, traj in enumerate(trajectories, start=1):
            check_clearance(out, robot, traj, material, params)
            check_through(out, robot, traj, material, params)
    elif tracks is not None and pattern is not None and params.sight is not None:
        check_visibility(out, trajectories, tracks, params.kinematics, pattern, params.sight, material)
    return out


def check_plan(trajectories: Sequence[Trajectory], walls: Sequence[LayerWalls], params: CheckParams,
               tracks: Sequence[Track] | None = None, pattern: PatternParams | None = None,
               jobs: int = 1) -> CheckReport:
    """Verify invariants 1-6 and 8 on the sampled trajectories of all robots, and 7 and 9 given their pattern
    tracks; on up to ``jobs`` processes, with the same report whatever their number."""
    part = functools.partial(_part, list(trajectories), list(walls), params, tracks, pattern,
                             printed_material(trajectories))
    found = map_in_order(part, parts(len(trajectories)), jobs)
    violations, counts = [], {}
    for part in found:
        violations += part.violations
        for invariant, count in part.counts.items():
            counts[invariant] = counts.get(invariant, 0) + count
    violations.sort(key=lambda v: (v.invariant, v.robot, v.t))
    return CheckReport(tuple(violations), dict(sorted(counts.items())), sum(len(t.t) for t in trajectories))


def check_calibration_run(trajectory: Trajectory, params: CheckParams) -> CheckReport:
    """Invariants 3 and 4 on a calibration run's motion: it prints nothing and is driven alone, so the others do
    not apply."""
    out = Collector()
    check_limits(out, 1, trajectory, params)
    check_sideways(out, 1, trajectory)
    out.violations.sort(key=lambda v: (v.invariant, v.robot, v.t))
    return CheckReport(tuple(out.violations), dict(out.counts), len(trajectory.t))
