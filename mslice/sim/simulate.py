"""A plan's print simulated robot by robot, and what it predicts: trajectory error, nozzle deviation, the walls laid.

Reads nothing but what a job directory holds (schedules, pattern tracks,
walls, profile, junctions), as the robots would.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..motion.timing import Trajectory
from ..pool import map_in_order
from ..profile import Profile
from ..progress import Progress, quiet
from ..projector.pattern import Track, pattern_params
from ..robot.identity import RobotId, fleet
from ..robot.kinematics import kinematics_for
from ..slicing.walls import LayerWalls
from . import deposit, metrics
from .control import Interaction
from .run import SimRun, simulate_robot


@dataclass(frozen=True, eq=False)
class Simulation:
    """Every robot's simulated run with its nozzle deviation (mm, NaN where not extruding), and the report that
    ``sim.json`` holds."""

    runs: tuple[SimRun, ...]
    deviations: tuple[np.ndarray, ...]
    report: dict


def _rounded(value):
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    return round(value, 4) if isinstance(value, float) else value


def simulate_plan(schedules: Sequence[Trajectory], tracks: Sequence[Track], walls: Sequence[LayerWalls],
                  junctions: Sequence[dict], profile: Profile, *, mode: str | None = None, seed: int = 0,
                  interaction: Interaction | None = None, jobs: int = 1, progress: Progress = quiet) -> Simulation:
    """Simulate every robot (on up to ``jobs`` processes; the same result whatever their number) and measure the
    print against the plan: ``junctions`` as job.json's ``plan.junctions`` gives them."""
    mode = mode or profile.sim.control_mode
    robots = fleet(len(schedules))
    workers = min(jobs, len(robots))
    told = progress if workers <= 1 else quiet

    def one(robot: RobotId) -> tuple[SimRun, np.ndarray]:
        run = simulate_robot(robot, schedules, tracks, profile, interaction=interaction, mode=mode, seed=seed,
                             progress=told)
        return run, metrics.nozzle_deviation(run, schedules[robot], walls)

    if workers > 1:
        progress(f"simulating {len(robots)} robots on {workers} processes", 0, 1)
    results = map_in_order(one, robots, workers)
    runs = tuple(r for r, _ in results)
    deviations = tuple(d for _, d in results)
    progress("measuring the walls", 0, 1)
    p = profile.print
    heights = deposit.layer_heights(walls)

    def beads(robot, t, x, y, feed, extruding, layer):
        return deposit.lay_beads(robot, t, x, y, feed, extruding, layer, heights, p.filament_diameter, p.bead_width,
                                 p.nozzle_diameter)

    planned = deposit.join([beads(robot.number, s.t, s.nozzle_x, s.nozzle_y, s.feed, s.extruding, s.layer)
                            for robot, s in zip(robots, schedules)])
    laid = deposit.join([beads(r.robot.number, r.t, r.nozzle_x, r.nozzle_y, r.feed, r.extruding, r.layer) for r in runs])
    settle = profile.camera.latency + 2.0 / profile.camera.frame_rate
    dots = len(pattern_params(profile).dots)
    per_robot = [_robot_report(run, schedule, deviation, settle, dots, profile.sim.motor_rate)
                 for run, schedule, deviation in zip(runs, schedules, deviations)]
    every = np.concatenate([d[np.isfinite(d)] for d in deviations]) if deviations else np.zeros(0)
    band = metrics.seam_band(pattern_params(profile).tiles)
    report = {
        "mode": mode, "seed": seed, "robots": per_robot,
        "nozzle_deviation": _percentiles(every),
        "walls": deposit.wall_report(walls, planned, laid, p.bead_width, p.walls, band),
        "junctions": deposit.junction_report(junctions, walls, planned, laid, p.bead_width),
        "tracking_losses": sum(r["tracking"]["losses"] for r in per_robot),
        "between_robots": _between_robots(runs, tracks, profile),
    }
    if band is not None:
        near = [metrics.near(band, run.nozzle_x, run.nozzle_y) for run in runs]
        report["seams"] = {"band": metrics.SEAM_BAND, "nozzle_near": _percentiles(np.concatenate(
            [d[np.isfinite(d) & n] for d, n in zip(deviations, near)])), "nozzle_elsewhere": _percentiles(
            np.concatenate([d[np.isfinite(d) & ~n] for d, n in zip(deviations, near)]))}
    return Simulation(runs, deviations, _rounded(report))


def _between_robots(runs: Sequence[SimRun], tracks: Sequence[Track], profile: Profile) -> dict:
    """How close the simulated robots came to each other (their shapes, where they truly were) against
    ``fleet.safety_distance``, and their patterns on the floor, pair by pair; the least of each."""
    pattern = pattern_params(profile)
    robots = metrics.robots_apart(runs, kinematics_for(profile.robot))
    patterns = metrics.patterns_apart(tracks, pattern.layout, pattern.dot_size)
    least = min(robots, key=lambda p: p["least"], default=None)
    return {"safety_distance": profile.fleet.safety_distance, "least": least, "pairs": robots,
            "patterns": {"least": min(patterns, key=lambda p: p["least"], default=None), "pairs": patterns}}


def _robot_report(run: SimRun, schedule: Trajectory, deviation: np.ndarray, settle: float, dots: int,
                  motor_rate: float) -> dict:
    """One robot's entry of the report: where it stopped, its trajectory error, speed ratio, nozzle deviation and
    tracking (losses after the first ``settle`` s; time with fewer than its ``dots`` in view)."""
    losses, dropouts = metrics.tracking_losses(run, settle)
    out_of_view = ((run.in_view < dots) & (run.t >= settle)).sum() / motor_rate
    return {
        "robot": run.robot.number, "print_time": round(schedule.duration, 3), "clock_offset": run.clock_offset,
        "stopped": ({"t": float(run.t[-1]), "x": float(run.x[-1]), "y": float(run.y[-1])}
                    if run.stopped and len(run.t) else None),
        "trajectory_error": metrics.trajectory_error(run, schedule),
        "speed_ratio": metrics.speed_ratio(run, schedule),
        "nozzle_deviation": {**_percentiles(deviation[np.isfinite(deviation)]),
                             "worst": metrics.worst_stretches(run, deviation)},
        "tracking": {"losses": len(losses), "lost_time": round(sum(x["duration"] for x in losses), 3),
                     "longest": max((x["duration"] for x in losses), default=0.0), "list": losses[:100],
                     "short_dropouts": dropouts, "out_of_view_time": round(float(out_of_view), 3)},
    }


def _percentiles(values: np.ndarray) -> dict:
    """Median, 95th percentile and largest of the nozzle's deviation while extruding (mm)."""
    if len(values) == 0:
        return {"median": 0.0, "p95": 0.0, "max": 0.0}
    return {"median": float(np.median(values)), "p95": float(np.percentile(values, 95)), "max": float(values.max())}
