"""Where the robots start and park, and what is refused before anything is planned: homes inside or against the
part, homes on each other, patterns off the image, a part the fleet cannot work around, idle robots in the way."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import shapely

from ..constants import SAME_POINT
from ..errors import MsliceError
from ..fleet.partition import Partition
from ..geometry import closed, frame_to_floor
from ..motion.kinematics import Kinematics
from ..motion.move import Pose
from ..motion.travel import arm_in_sight
from ..profile import Profile
from ..projector.pattern import PatternParams
from ..robot.identity import RobotId, fleet
from ..slicing.walls import LayerWalls


def part_outline(walls: Sequence[LayerWalls]):
    """The floor the part covers on any layer (its outer loops filled)."""
    return shapely.union_all([shapely.polygons(closed(l.points)) for lw in walls for l in lw.loops
                              if not l.hole])


HOME_STEP = 50.0
"""mm between the places on the floor a home is chosen from, where the profile and --homes give too few."""

HOME_TURNS = 16
"""Headings, evenly round, at which a chosen home keeps the robot's pattern on the image."""


def fill_homes(homes: Sequence[tuple[float, float, float]], count: int, outline, kin: Kinematics,
               pattern: PatternParams, safety: float) -> list[tuple[float, float, float]]:
    """``homes`` (x, y, theta), and for the robots up to ``count`` beyond them homes of their own, one by one: the
    place on the projected floor (every HOME_STEP mm) farthest from every home before it where the robot stands
    clear of where the working robots reach by the safety distance, and keeps its whole pattern inside the image
    and clear of that band too at any heading (HOME_TURNS of them): it turns at home to leave and to park, and
    may stay idle there. It faces the part's centre."""
    homes = [tuple(map(float, h)) for h in homes[:count]]
    given = len(homes)
    if given >= count:
        return homes
    floor = pattern.floor()
    x0, y0, x1, y1 = shapely.bounds(floor)
    xs, ys = np.meshgrid(np.arange(x0, x1 + SAME_POINT, HOME_STEP), np.arange(y0, y1 + SAME_POINT, HOME_STEP))
    x, y = xs.ravel(), ys.ravel()
    cx, cy = shapely.get_coordinates(shapely.centroid(outline))[0]
    theta = np.arctan2(cy - y, cx - x)
    band = shapely.buffer(outline, kin.reach + kin.base_radius)
    spot = shapely.points(np.column_stack([x, y]))
    fits = shapely.covers(floor, spot) & (shapely.distance(spot, band) >= kin.body_radius + safety)
    for turn in np.arange(HOME_TURNS) * (2 * math.pi / HOME_TURNS):
        dots = frame_to_floor(x, y, theta + turn, pattern.dots).reshape(-1, 2)
        fits &= ((pattern.beyond_image(dots)[0].reshape(len(x), -1).max(axis=1) < 0)
                 & (shapely.distance(shapely.points(dots), band).reshape(len(x), -1).min(axis=1)
                    > 0.5 * pattern.dot_size))
    x, y, theta = x[fits], y[fits], theta[fits]
    while len(homes) < count:
        if homes:
            taken = np.array([h[:2] for h in homes])
            far = np.min(np.linalg.norm(np.column_stack([x, y])[:, None, :] - taken[None], axis=2), axis=1)
            # Two robots' bodies reach at most their reach from their centres: room for both and the safety distance.
            room = far >= 2 * kin.body_radius + safety
        else:
            far = np.asarray(shapely.distance(shapely.points(np.column_stack([x, y])), outline))
            room = np.ones(len(x), dtype=bool)
        if not room.any():
            raise MsliceError(f"[fleet] homes lists {given} poses for {count} robots, and the projected floor has no "
                              f"room for {RobotId(len(homes)).name}'s home where it may turn clear of the part's band and "
                              f"of the other homes ({len(homes) - given} found): give one pose per robot (--homes "
                              "'X,Y,DEG;...') or use fewer robots")
        best = int(np.argmax(np.where(room, far, -np.inf)))
        homes.append((float(x[best]), float(y[best]), float(theta[best])))
    return homes


def home_pose(x: float, y: float, theta: float, outline, kin: Kinematics, z: float, camera_at=(), dots=()) -> Pose:
    """A robot's home with its arm across the heading, out of its camera's sight of its pattern (``camera_at`` and
    ``dots`` in the robot frame) and on the side away from the part (``outline``), so that a robot standing at home
    sees its pattern and reaches no nearer the work than its base does."""
    sides = [phi for phi in (0.5 * math.pi, -0.5 * math.pi) if kin.phi_min <= phi <= kin.phi_max] or [0.5 * math.pi]

    def rank(phi: float) -> tuple[int, float]:
        hidden = arm_in_sight(kin, np.array([phi]), camera_at, dots) if len(camera_at) and len(dots) else 0
        nozzle = kin.nozzle([x], [y], [theta], [phi])[0]
        return hidden, -float(shapely.distance(shapely.points(nozzle), outline))

    return Pose(x, y, theta, min(sides, key=rank), z)


def check_fleet(homes: Sequence[Pose], outline, kin: Kinematics, profile: Profile,
                pattern: PatternParams, bead_width: float) -> None:
    """Refuse homes inside or against the part (``outline``), overlapping each other, or whose patterns leave
    the image, and a part the robots cannot work around within the projected floor."""
    floor = pattern.floor()
    work = shapely.buffer(outline, kin.base_radius + 0.5 * kin.reach)
    if not shapely.covers(floor, work):
        x, y = shapely.get_coordinates(shapely.difference(work, floor))[0]
        raise MsliceError(f"the fleet cannot fit around the part: bases working its walls reach to ({x:.1f}, {y:.1f}) mm, "
                          "outside the projected floor; move the part (--at) or the projector")
    need = kin.keep_out + 0.5 * bead_width
    for k, home in zip(fleet(len(homes)), homes):
        where = f"[fleet] homes: {k.name}'s home ({home.x:.1f}, {home.y:.1f}) mm"
        point = shapely.points(home.x, home.y)
        if shapely.contains(outline, point):
            raise MsliceError(f"{where} lies inside the part")
        gap = float(shapely.distance(point, outline))
        if gap < need:
            raise MsliceError(f"{where} is {gap:.1f} mm from the part's walls; its base needs {need:.1f} mm "
                              "(base radius + clearance + half a bead)")
        centres = frame_to_floor(home.x, home.y, home.theta, pattern.dots)[0]
        if (pattern.tiles.beyond(centres, 0.0)[0].max(axis=0) > 0).all():
            raise MsliceError(f"{where} puts its pattern outside the projected image")
    robots = fleet(len(homes))
    for a in robots:
        for b in robots[a + 1:]:
            one, other = homes[a], homes[b]
            gap = float(kin.gap(*(tuple(np.array([v]) for v in (h.x, h.y, h.theta, h.phi)) for h in (one, other)))[0])
            if gap < profile.fleet.safety_distance:
                raise MsliceError(f"[fleet] homes: robots {a.number} and {b.number} at ({one.x:.1f}, {one.y:.1f}) and "
                                  f"({other.x:.1f}, {other.y:.1f}) mm are {gap:.1f} mm apart, less than the safety "
                                  f"distance {profile.fleet.safety_distance:g} mm")


def check_idle(split: Partition, homes: Sequence[Pose], outline, kin: Kinematics, safety: float,
               dots: np.ndarray | None = None, dot_radius: float = 0.0) -> None:
    """Refuse a robot with nothing to do whose home lies where the working robots' bases and arms reach, or whose
    pattern (``dots`` in its frame) falls there."""
    idle = [r for r in fleet(split.robots) if not any(layer[r] for layer in split.work)]
    if not idle:
        return
    band = shapely.buffer(outline, kin.reach + kin.base_radius)
    for r in idle:
        home = homes[r]
        where = f"[fleet] homes: {r.name} has nothing to do, and at its home ({home.x:.1f}, {home.y:.1f}) mm"
        joint, nozzle = kin.arm_segments([home.x], [home.y], [home.theta], [home.phi])
        body = shapely.union(shapely.buffer(shapely.points(home.x, home.y), kin.base_radius),
                             shapely.buffer(shapely.linestrings([joint[0], nozzle[0]]), 0.5 * kin.arm_width))
        gap = float(shapely.distance(body, band))
        if gap < safety:
            raise MsliceError(
                f"{where} it stands {gap:.1f} mm from where the working robots reach (less than the safety distance "
                f"{safety:g} mm): move its home further out (--homes) or use fewer robots"
            )
        if dots is not None and len(dots):
            pattern = shapely.buffer(shapely.multipoints(frame_to_floor(home.x, home.y, home.theta, dots)[0]),
                                     dot_radius)
            inside = shapely.intersection(pattern, band)
            if not inside.is_empty:
                x, y = shapely.get_coordinates(inside.representative_point())[0]
                raise MsliceError(
                    f"{where} its pattern falls where the working robots reach (near ({x:.1f}, {y:.1f}) mm), where "
                    "they would cover it: turn it away (--homes X,Y,DEG), move it further out, or use fewer robots"
                )
