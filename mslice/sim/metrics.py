"""How a simulated print compares with its plan: trajectory error, nozzle deviation from the wall, tracking losses."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import shapely

from ..constants import SAME_TIME
from ..motion.timing import Trajectory
from ..projector.pattern import Track, dots_on_floor
from ..robot.identity import fleet
from ..slicing.walls import LayerWalls
from .control import LOST
from .run import SimRun

LOST_FOR = 0.25
"""s. The shortest loss of the pattern reported as a tracking loss: shorter ones are a frame or a few whose dots the
tracker dropped, and the controller coasts through them on its last estimate."""

DRIVING = 5.0
"""mm/s. The least planned speed at which the commanded speed is compared with it."""

WORST_APART = 60.0
"""s. Least time between two of the worst stretches reported."""


def stats(values: np.ndarray) -> dict:
    """RMS, mean, median, standard deviation, least and most of ``values`` (all zero when empty), as evo_ape gives
    them."""
    values = np.asarray(values, dtype=np.float64)
    if len(values) == 0:
        return {"rms": 0.0, "mean": 0.0, "median": 0.0, "std": 0.0, "min": 0.0, "max": 0.0}
    return {"rms": float(np.sqrt(np.mean(values**2))), "mean": float(values.mean()), "median": float(np.median(values)),
            "std": float(values.std()), "min": float(values.min()), "max": float(values.max())}


def se2_alignment(points: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rotation (2, 2) and translation (2,) that best lay ``points`` (n, 2) onto ``reference`` (n, 2) in the
    least-squares sense (Umeyama 1991, without scale): what ``evo_ape -a`` does in SE(3), on the floor."""
    mp, mr = points.mean(axis=0), reference.mean(axis=0)
    covariance = (reference - mr).T @ (points - mp) / len(points)
    u, _, vt = np.linalg.svd(covariance)
    sign = np.diag([1.0, np.sign(np.linalg.det(u @ vt)) or 1.0])
    rotation = u @ sign @ vt
    return rotation, mr - rotation @ mp


def planned_base(run: SimRun, schedule: Trajectory) -> np.ndarray:
    """Where the plan puts the base (n, 2) at each of the run's (true) times: where the projector's pattern asks it
    to be."""
    return np.column_stack([np.interp(run.t, schedule.t, schedule.x), np.interp(run.t, schedule.t, schedule.y)])


def trajectory_error(run: SimRun, schedule: Trajectory) -> dict:
    """The base's absolute trajectory error against the plan at the same times (mm): unaligned, after the SE(2)
    alignment that best lays the whole run onto the plan, how far ahead of the plan along its heading the base
    runs (negative: the lag behind the pattern), and how late (s) it runs where the plan drives: that distance
    behind over the plan's speed."""
    truth = np.column_stack([run.x, run.y])
    plan = planned_base(run, schedule)
    rotation, shift = se2_alignment(truth, plan)
    aligned = truth @ rotation.T + shift
    heading = np.interp(run.t, schedule.t, schedule.theta)
    offset = truth - plan
    along = offset[:, 0] * np.cos(heading) + offset[:, 1] * np.sin(heading)
    # Late (s): how far behind the plan along its way, over the plan's speed, where the plan drives.
    speed = np.interp(run.t, schedule.t, schedule.v)
    driving = np.abs(speed) >= DRIVING
    late = -along[driving] / speed[driving]
    return {"unaligned": stats(np.linalg.norm(truth - plan, axis=1)),
            "aligned": stats(np.linalg.norm(aligned - plan, axis=1)),
            "ahead": {"mean": float(along.mean()), "median": float(np.median(along))} if len(along) else
            {"mean": 0.0, "median": 0.0},
            "late": {"median": float(np.median(late)), "p95": float(np.percentile(late, 95)), "max": float(late.max())}
            if len(late) else {"median": 0.0, "p95": 0.0, "max": 0.0},
            "alignment": {"angle": float(math.atan2(rotation[1, 0], rotation[0, 0])), "shift": shift.tolist()}}


def nozzle_deviation(run: SimRun, schedule: Trajectory, walls: Sequence[LayerWalls]) -> np.ndarray:
    """The simulated nozzle's distance (mm) from the designed wall while extruding: from the wall loop the plan's
    nozzle is printing at the same moment of the robot's clock, at every row of the run that extrudes (NaN
    elsewhere). A robot running late still lays its wall where the design has it; the next loop in, a bead away,
    is not mistaken for it."""
    deviation = np.full(len(run.t), np.nan)
    clock = run.t + run.clock_offset
    planned = np.column_stack([np.interp(clock, schedule.t, schedule.nozzle_x),
                               np.interp(clock, schedule.t, schedule.nozzle_y)])
    here = shapely.points(np.column_stack([run.nozzle_x, run.nozzle_y]))
    for lw in walls:
        rows = np.flatnonzero((run.extruding == 1) & (run.layer == lw.layer.index))
        if len(rows) == 0 or not lw.loops:
            continue
        rings = np.array([shapely.LinearRing(loop.points) for loop in lw.loops])
        loop = shapely.STRtree(rings).query_nearest(shapely.points(planned[rows]), all_matches=False)[1]
        deviation[rows] = shapely.distance(here[rows], rings[loop])
    return deviation


def worst_stretches(run: SimRun, deviation: np.ndarray, count: int = 3) -> list[dict]:
    """The ``count`` largest deviations at least WORST_APART apart: time, layer, place and size."""
    order = np.argsort(-np.nan_to_num(deviation, nan=-1.0), kind="stable")
    picked: list[int] = []
    for k in order:
        if not np.isfinite(deviation[k]) or len(picked) == count:
            break
        if all(abs(run.t[k] - run.t[p]) >= WORST_APART for p in picked):
            picked.append(int(k))
    return [{"t": round(float(run.t[k]), 3), "layer": int(run.layer[k]), "x": round(float(run.nozzle_x[k]), 3),
             "y": round(float(run.nozzle_y[k]), 3), "deviation": round(float(deviation[k]), 4)} for k in picked]


def speed_ratio(run: SimRun, schedule: Trajectory) -> float:
    """The commanded base speed over the planned one, median over the rows where the plan drives at least
    DRIVING: 1 when the wheels do what the robot believes, off by a wrong wheel radius or steady slip (which the
    feedback makes up for)."""
    planned = np.interp(run.t + run.clock_offset, schedule.t, schedule.v)
    driving = np.abs(planned) >= DRIVING
    return float(np.median(run.v[driving] / planned[driving])) if driving.any() else 1.0


def tracking_losses(run: SimRun, settle: float) -> tuple[list[dict], int]:
    """Every stretch of at least LOST_FOR in which the controller had lost its pattern, after the first ``settle``
    s (before the first frame arrives it has seen nothing yet): start, length and the base's place; and how many
    shorter ones there were."""
    lost = (run.state == LOST) & (run.t >= settle)
    edges = np.diff(np.concatenate([[0], lost.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    period = float(run.t[1] - run.t[0]) if len(run.t) > 1 else 0.0
    long = (stops - starts) * period >= LOST_FOR - SAME_TIME
    return ([{"t": round(float(run.t[a]), 3), "duration": round(float((b - a) * period), 3),
              "x": round(float(run.x[a]), 3), "y": round(float(run.y[a]), 3), "layer": int(run.layer[a])}
             for a, b in zip(starts[long], stops[long])], int((~long).sum()))


def _held_rows(run: SimRun, kinematics, rows: np.ndarray) -> tuple[np.ndarray, ...]:
    """The run's poses (x, y, theta, phi) at motor updates ``rows``: a robot whose run has ended stays where it
    stopped."""
    index = np.minimum(rows, len(run.t) - 1)
    x, y, theta = run.x[index], run.y[index], run.theta[index]
    jx, jy, _, _ = kinematics.arm_ends(x, y, theta, np.zeros(len(index)))
    return x, y, theta, np.arctan2(run.nozzle_y[index] - jy, run.nozzle_x[index] - jx) - theta


APART_ROWS = 65_536
"""Motor updates or projector frames measured at a time between two robots (bounds the memory of long prints)."""


def robots_apart(runs: Sequence[SimRun], kinematics) -> list[dict]:
    """For each pair of simulated robots, the least distance between their shapes (base disc, arm capsule) over
    the print, where the robots truly were (not where their plans put them), and when and where it happened (the
    midpoint of their centres)."""
    pairs = []
    rows = max((len(r.t) for r in runs), default=0)
    period = float(runs[0].t[1] - runs[0].t[0]) if runs and len(runs[0].t) > 1 else 0.0
    for a in range(len(runs)):
        for b in range(a + 1, len(runs)):
            best = None
            for start in range(0, rows, APART_ROWS):
                part = np.arange(start, min(start + APART_ROWS, rows))
                one, other = _held_rows(runs[a], kinematics, part), _held_rows(runs[b], kinematics, part)
                gap = kinematics.gap(one, other)
                k = int(np.argmin(gap))
                if best is None or gap[k] < best["least"]:
                    best = {"robots": [runs[a].robot.number, runs[b].robot.number], "least": float(gap[k]),
                            "t": int(part[k]) * period, "x": 0.5 * float(one[0][k] + other[0][k]),
                            "y": 0.5 * float(one[1][k] + other[1][k])}
            pairs.append(best)
    return pairs


def patterns_apart(tracks: Sequence[Track], layout: np.ndarray, dot_size: float) -> list[dict]:
    """For each pair of robots, the least distance between the edges of their patterns' dots on the floor over the
    print (as the projector draws them), and when: only the colour filter tells a camera whose dots are whose, so
    patterns that come close are where a robot may read another's."""
    pairs = []
    robots = fleet(len(tracks))
    for a in robots:
        for b in robots[a + 1:]:
            frames = min(len(tracks[a].t), len(tracks[b].t))
            best = {"robots": [a.number, b.number], "least": math.inf, "t": 0.0}
            for start in range(0, frames, APART_ROWS):
                rows = slice(start, min(start + APART_ROWS, frames))
                one, other = dots_on_floor(tracks[a].part(rows), layout), dots_on_floor(tracks[b].part(rows), layout)
                apart = np.linalg.norm(one[:, :, None, :] - other[:, None, :, :], axis=-1).min(axis=(1, 2)) - dot_size
                k = int(np.argmin(apart))
                if apart[k] < best["least"]:
                    best.update(least=float(apart[k]), t=float(tracks[a].t[start + k]))
            pairs.append(best)
    return pairs


SEAM_BAND = 100.0
"""mm. How near the overlap of two projectors' images a nozzle or a wall station counts as at a seam."""


def seam_band(tiles):
    """The floor within SEAM_BAND of where two projectors' images overlap (a shapely geometry), or None with one
    projector."""
    images = [shapely.polygons(c) for c in tiles.images_on_floor()]
    overlaps = [shapely.intersection(a, b) for i, a in enumerate(images) for b in images[i + 1:]]
    overlaps = [o for o in overlaps if o.area > 0]
    if not overlaps:
        return None
    band = shapely.buffer(shapely.union_all(overlaps), SEAM_BAND)
    shapely.prepare(band)
    return band


def near(band, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Whether each point lies in ``band``."""
    return shapely.contains_xy(band, x, y)
