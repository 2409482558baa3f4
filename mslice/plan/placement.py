"""Where the projector draws a robot's servo pattern, relative to its base: a variable of the plan.

The projector can draw the pattern anywhere the robot's camera sees the
floor, and the profile's ``pattern_offset`` is only where a plan starts. A
part whose outer wall runs near the image's edge pushes a pattern beside the
base off the image, and a notch can put a dot on a wall printed before; a
pattern drawn a little nearer the base, or farther out, or ahead, keeps
clear. The planner tries the profile's placement first, then these others,
nearest first, and keeps the first whose plan passes the checker: one
placement for the whole plan and every robot, recorded in job.json
(``plan.pattern_offset``) so that the projector, the checker and the
simulated robot all draw and look for the pattern there.
"""

from __future__ import annotations

import itertools
import math
from typing import Sequence

import numpy as np

from ..camera.model import camera_for, dot_across, sees
from ..errors import MsliceError
from ..geometry import frame_to_floor
from ..motion.travel import states_along
from ..profile import Profile
from ..projector.pattern import PatternParams, dot_layout
from ..robot.identity import RobotId
from ..robot.kinematics import kinematics_for

STEP = 30.0
"""mm between neighbouring placements tried."""

MOST = 8
"""Placements tried besides the profile's, at most: each is a whole plan."""

STRETCH_SEARCH = 300.0
"""mm. How far from the plan's placement, in x and in y, a stretch may draw the pattern (``pattern_search``'s
largest value): anywhere the camera sees it whole, for a while."""

STRETCH_STEP = 60.0
"""mm between neighbouring places a stretch tries: twice as far apart as a plan's, over the camera's whole view."""

STRETCH_MOST = 40
"""Places a stretch tries, at most."""

PATTERN_INVARIANTS = frozenset({7, 9})
"""The invariants where the pattern is (and not the moves or the timing) fails: those another placement may pass."""


class PatternOffImage(MsliceError):
    """The moves take a robot's pattern off the projected image, whatever their timing (invariant 7); ``poses``: the
    base poses (x, y, theta) where it leaves."""

    def __init__(self, poses, message: str):
        super().__init__(message)
        self.poses = tuple(poses)

    def __reduce__(self):
        return type(self), (self.poses, str(self))


def pattern_on_image(pattern: PatternParams, robot: int, block, elsewhere: Sequence[tuple[float, float]] = ()) -> None:
    """Refuse a block of moves that takes robot ``robot``'s (from 0) pattern off the projected image (invariant 7)
    where it is drawn and at every place of ``elsewhere`` (where a stretch may draw it instead): where the base goes,
    which no timing changes, so found as the moves are planned, before any scheduling."""
    for move in block.moves:
        state = states_along(move)
        beyond = _beyond(pattern, state, pattern.offset)
        leaving = np.flatnonzero(beyond.max(axis=1) > 0)
        for offset in elsewhere:
            if not len(leaving):
                break
            leaving = leaving[_beyond(pattern, state, offset, leaving).max(axis=1) > 0]
        if len(leaving):
            k = int(leaving[np.argmax(beyond[leaving].max(axis=1))])
            dot = int(np.argmax(beyond[k]))
            x, y = frame_to_floor(state.x[k], state.y[k], state.theta[k], pattern.dots[dot:dot + 1])[0, 0]
            x0, y0, x1, y1 = pattern.floor().bounds
            when = f"layer {move.layer}" if move.layer >= 0 else "parking"
            anywhere = (f" and at every other place within {STRETCH_SEARCH:g} mm where the camera would see it "
                        f"({len(elsewhere)} tried)") if elsewhere else ""
            raise PatternOffImage(
                [(float(state.x[k]), float(state.y[k]), float(state.theta[k]))],
                f"{when}: {RobotId(robot).name}'s pattern would leave the projected image by "
                f"{beyond[k, dot]:.2f} px at ({x:.1f}, {y:.1f}) mm{anywhere}, its base at ({state.x[k]:.1f}, "
                f"{state.y[k]:.1f}) mm, whatever the timing (the projector lights {x0:.0f}..{x1:.0f} x "
                f"{y0:.0f}..{y1:.0f} mm; move the part or the homes, or the pattern nearer the base)")


def _beyond(pattern: PatternParams, state, offset, rows=slice(None)) -> np.ndarray:
    """How far (px) each dot of the pattern drawn at ``offset`` reaches past the image from the base states ``rows``
    of ``state`` (states, dots)."""
    dots = np.asarray(pattern.layout) + np.asarray(offset)
    centres = frame_to_floor(state.x[rows], state.y[rows], state.theta[rows], dots)
    return pattern.beyond_image(centres.reshape(-1, 2))[0].reshape(len(centres), len(dots))


def leaves_image(pattern: PatternParams, offset: tuple[float, float], poses) -> bool:
    """Whether the pattern drawn at ``offset`` leaves the image from any of the base ``poses``: a placement that
    cannot mend what another failed on is not worth a plan."""
    dots = np.asarray(pattern.layout) + np.asarray(offset)
    return any(pattern.beyond_image(frame_to_floor([x], [y], [theta], dots).reshape(-1, 2))[0].max() > 0
               for x, y, theta in poses)


def placements(profile: Profile, search: float | None = None, most: int = MOST,
               step: float = STEP) -> tuple[tuple[float, float], ...]:
    """The pattern offsets (mm, robot frame) a plan tries: the profile's, then up to ``most`` others on a grid
    ``step`` apart around it within ``search`` (default: ``projector.pattern_search``) in x and in y, nearest first, each
    with every dot inside the camera's image by a dot's diameter, not behind the base's body and beyond the arm's
    sweep, seen from the base at rest."""
    pr, robot = profile.projector, profile.robot
    camera = camera_for(profile.camera)
    kin = kinematics_for(robot)
    layout = dot_layout(pr.pattern_dots, pr.pattern_spacing)
    radius = 0.5 * pr.pattern_dot_size
    clear = kin.body_radius + radius
    first = (float(pr.pattern_offset[0]), float(pr.pattern_offset[1]))
    rings = int((pr.pattern_search if search is None else search) // step)
    steps = sorted((p for p in itertools.product(range(-rings, rings + 1), repeat=2) if p != (0, 0)),
                   key=lambda p: (math.hypot(*p), math.atan2(p[1], p[0])))
    found = [first]
    for i, j in steps:
        offset = (first[0] + step * i, first[1] + step * j)
        dots = layout + np.asarray(offset)
        if np.linalg.norm(dots, axis=1).min() < clear:
            continue
        pixels, seen = sees(camera, dots, kin.base_radius, robot.body_height)
        if seen.all() and (camera.in_image(pixels, dot_across(camera, dots, radius)) >= 0).all():
            found.append(offset)
        if len(found) > most:
            break
    return tuple(found)


def pattern_failure(report) -> bool:
    """Whether every invariant the checker's ``report`` finds failing is of where the pattern is, which another
    placement may mend."""
    return bool(report.counts) and set(report.counts) <= PATTERN_INVARIANTS
