"""The world a simulated robot prints in: its wheels, the projector's dots and what its camera makes of them.

Every figure comes from the profile (``[sim]``, ``[camera]``, ``[projector]``,
``[robot]``); docs/simulate.md gives their sources. The world knows the true
pose; the controller (:mod:`mslice.sim.control`) sees only what the camera
delivers.
"""

from __future__ import annotations

import colorsys
import math
from array import array
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from ..camera.model import Camera, sees
from ..constants import FLOOR_GUARD, NO_TURN
from ..motion.kinematics import Kinematics
from ..profile import Profile
from ..projector.homography import Homography
from ..projector.tiles import next_tiles
from ..projector.pattern import Track, dots_on_floor, drawn
from ..robot.kinematics import kinematics_for

RPM = 2 * math.pi / 60
"""rad/s per rpm."""


@dataclass(frozen=True)
class Wheels:
    """The drive as it really is: wheel speed quantum and top speed, acceleration, true radius and geometry, slip.

    Speeds are of each wheel's rim over the floor (mm/s) as the robot believes them; ``scale`` is the true rim speed
    per believed one (the radius error), ``true`` the robot kind with its true wheel geometry, whose forward
    kinematics move the base.
    """

    step: float
    top: float
    accel: float
    scale: float
    true: Kinematics
    slip: float
    slip_noise: float
    period: float

    def quantised(self, rim: float) -> float:
        """The rim speed (mm/s, believed) a commanded one becomes on the servo: a whole number of speed steps, within
        the top speed."""
        rim = max(-self.top, min(self.top, rim))
        return round(rim / self.step) * self.step if self.step > 0 else rim


def wheels_for(profile: Profile) -> Wheels:
    """The true drive of the profile's robot: its wheels ``sim.track_error`` further apart (side to side and, for a
    four-wheeled base, front to back) than the profile says."""
    s, r = profile.sim, profile.robot
    true = replace(r, wheel_separation=r.wheel_separation * (1.0 + s.track_error),
                   wheel_base=r.wheel_base * (1.0 + s.track_error))
    return Wheels(step=s.speed_step * RPM * s.wheel_radius, top=s.top_wheel_speed, accel=s.wheel_accel,
                  scale=1.0 + s.wheel_radius_error, true=kinematics_for(true), slip=s.slip, slip_noise=s.slip_noise,
                  period=1.0 / s.motor_rate)


def drive(pose: tuple[float, float, float], now: tuple[float, ...], target: tuple[float, ...], wheels: Wheels,
          slips: tuple[float, ...]) -> tuple[tuple[float, float, float], tuple[float, ...]]:
    """One motor period: each wheel's rim speed (believed mm/s) ramps from ``now`` to ``target`` at the acceleration
    limit, then holds; the floor moves under them at their true speed less ``slips``. Returns the pose at the
    period's end and the rim speeds reached. Each piece is integrated exactly at its mean twist (constant in the
    base's frame: an arc, slid along for a base that moves sideways)."""
    x, y, theta = pose
    period, accel = wheels.period, wheels.accel
    reached = []
    ramp = 0.0
    for n, t in zip(now, target):
        change = t - n
        limit = accel * period
        end = t if abs(change) <= limit else n + math.copysign(limit, change)
        reached.append(end)
        ramp = max(ramp, abs(end - n) / accel)
    means = [(n + e) / 2 if ramp > 0 else e for n, e in zip(now, reached)]
    pieces = ((ramp, means), (period - ramp, reached))
    for span, rims in pieces:
        if span <= 0:
            continue
        v, side, omega = wheels.true.twist(tuple(rim * (wheels.scale * (1.0 - slip)) for rim, slip in zip(rims, slips)))
        turn = omega * span
        if abs(turn) < NO_TURN:
            c, s = math.cos(theta + 0.5 * turn), math.sin(theta + 0.5 * turn)
            x += v * span * c - side * span * s
            y += v * span * s + side * span * c
        else:
            sin_change = math.sin(theta + turn) - math.sin(theta)
            cos_change = math.cos(theta + turn) - math.cos(theta)
            radius, across = v / omega, side / omega
            x += radius * sin_change + across * cos_change
            y -= radius * cos_change - across * sin_change
        theta += turn
    return (x, y, theta), tuple(reached)


def hue(colour) -> float:
    """The hue (0 to 1, round the colour wheel) of an 8-bit RGB colour."""
    return colorsys.rgb_to_hsv(*(c / 255 for c in colour))[0]


def passes_filter(own, other, window: float) -> bool:
    """Whether a camera filtering for the colour ``own`` also passes dots of ``other``: their hues within ``window``
    of each other round the wheel."""
    gap = abs(hue(own) - hue(other)) % 1.0
    return min(gap, 1.0 - gap) <= window


@dataclass(frozen=True, eq=False)
class Projected:
    """Dots as the projector puts them on the floor, per projector frame (frames, n, 2): a robot's own first, then
    those of other patterns its colour filter lets through."""

    frame_rate: float
    dots: np.ndarray
    own: int

    def frame(self, t: float) -> int:
        """The frame the projector shows at time ``t`` (s, its clock)."""
        return min(max(int(math.floor(t * self.frame_rate + FLOOR_GUARD)), 0), len(self.dots) - 1)

    def at(self, t: float) -> list[list[float]]:
        """The dots on the floor while the projector shows time ``t`` (s, its clock)."""
        return self.dots[self.frame(t)].tolist()


@dataclass(frozen=True)
class Misregistration:
    """Where one projector truly draws against its fitted homography: turned by ``turn`` (rad) about ``centre`` (its
    image's centre on the floor, mm), then moved by ``shift`` (mm)."""

    shift: tuple[float, float] = (0.0, 0.0)
    turn: float = 0.0
    centre: tuple[float, float] = (0.0, 0.0)

    def apply(self, floor: np.ndarray) -> np.ndarray:
        c, s = math.cos(self.turn), math.sin(self.turn)
        d = floor - self.centre
        return np.stack([c * d[..., 0] - s * d[..., 1], s * d[..., 0] + c * d[..., 1]], axis=-1) + self.centre + \
            self.shift


def misregistrations(tiles: Sequence[Homography], resolution: tuple[int, int], offset: float, rotation: float,
                     seed: int) -> tuple[Misregistration, ...]:
    """Each projector's misregistration: a shift of ``offset`` (mm, ``sim.tile_offset``) and a turn of ``rotation``
    (rad, ``sim.tile_rotation``), of those sizes exactly, their direction and sense drawn from ``seed``; none with one
    projector, whose error moves the whole print with it."""
    if len(tiles) < 2:
        return (Misregistration(),)
    rng = np.random.default_rng([seed, len(tiles)])
    centre = np.array([[0.5 * resolution[0], 0.5 * resolution[1]]])
    wrong = []
    for h in tiles:
        heading, sense = rng.uniform(0.0, 2.0 * math.pi), rng.choice((-1.0, 1.0))
        wrong.append(Misregistration((offset * math.cos(heading), offset * math.sin(heading)), float(sense * rotation),
                                     tuple(map(float, h.to_floor(centre)[0]))))
    return tuple(wrong)


def projected(track: Track, others: list[Track], layout: np.ndarray, tiles: Sequence[Homography], rendering: str,
              frame_rate: float, wrong: Sequence[Misregistration] = ()) -> Projected:
    """Where the projectors put a robot's dots (and the ``others`` its filter passes) in every frame: the track's
    dots mapped to the pixels of the projector (of ``tiles``) drawing them, placed as ``rendering`` draws them, back
    onto the floor, and moved by that projector's misregistration (``wrong``, one per tile). A pattern whose plan
    ends first stays where it ended."""
    frames = max([len(track.t)] + [len(o.t) for o in others])
    parts = []
    for tr in [track] + others:
        designed = dots_on_floor(tr, layout)
        floor = designed.copy()
        fading = np.flatnonzero(tr.blend > 0.0)
        towards = next_tiles(tr.tile, tr.blend)
        for k, homography in enumerate(tiles):
            rows = tr.tile == k
            if rows.any():
                floor[rows] = _drawn_by(homography, wrong[k] if len(tiles) > 1 else None, designed[rows], rendering)
        for k, homography in enumerate(tiles):
            ending = fading[towards[fading] == k]
            if len(ending):
                # A cross-fade: the camera sees each dot where the two projectors' images of it weigh in.
                share = tr.blend[ending][:, None, None]
                floor[ending] = (1.0 - share) * floor[ending] + share * _drawn_by(
                    homography, wrong[k], designed[ending], rendering)
        parts.append(np.concatenate([floor, np.repeat(floor[-1:], frames - len(floor), axis=0)]))
    return Projected(frame_rate, np.concatenate(parts, axis=1), len(layout))


def _drawn_by(homography: Homography, wrong: Misregistration | None, floor: np.ndarray, rendering: str) -> np.ndarray:
    """Where a projector puts dots designed at ``floor`` (..., 2): through its pixels as drawn, and its
    misregistration."""
    placed = homography.to_floor(drawn(homography.to_pixels(floor.reshape(-1, 2)), rendering)).reshape(floor.shape)
    return placed if wrong is None else wrong.apply(placed)


VIEW_SPACING = 1.0
"""mm. Spacing of the grid of floor points (in the robot frame) whose pixels the camera's view table holds; read back
bilinearly, within 0.01 px of the lens model on the prototype's camera."""

VIEW_MARGIN = 250.0
"""mm. How far beyond the pattern's dots the view table reaches; dots farther out are projected one by one."""


class View:
    """What the camera sees of the floor around its pattern: the pixel of each floor point in the robot frame, NaN
    where it is outside the image or behind the robot's body, tabulated so that a frame's dots cost plain floats."""

    def __init__(self, camera: Camera, body: tuple[float, float], dots: np.ndarray):
        low = np.floor(np.asarray(dots).min(axis=0) - VIEW_MARGIN)
        high = np.ceil(np.asarray(dots).max(axis=0) + VIEW_MARGIN)
        self.camera, self.body = camera, body
        self.origin = (float(low[0]), float(low[1]))
        self.columns, self.rows = (int((high - low)[0] / VIEW_SPACING) + 1, int((high - low)[1] / VIEW_SPACING) + 1)
        xs = low[0] + VIEW_SPACING * np.arange(self.columns)
        ys = low[1] + VIEW_SPACING * np.arange(self.rows)
        grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
        pixels, seen = sees(camera, grid, *body)
        pixels[~seen] = np.nan
        self.u, self.v = array("d", pixels[:, 0]), array("d", pixels[:, 1])

    def pixel(self, x: float, y: float) -> tuple[float, float] | None:
        """The pixel where the floor point (x, y) of the robot frame appears, or None if the camera does not see it."""
        cx, cy = (x - self.origin[0]) / VIEW_SPACING, (y - self.origin[1]) / VIEW_SPACING
        i, j = int(cx), int(cy)
        if not (0 <= cx and 0 <= cy and i < self.columns - 1 and j < self.rows - 1):
            pixels, seen = sees(self.camera, np.array([[x, y]]), *self.body)
            return (float(pixels[0, 0]), float(pixels[0, 1])) if seen[0] else None
        fx, fy = cx - i, cy - j
        k = j * self.columns + i
        w00, w01, w10, w11 = (1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy
        below = k + self.columns
        u, v = self.u, self.v
        pu = u[k] * w00 + u[k + 1] * w01 + u[below] * w10 + u[below + 1] * w11
        pv = v[k] * w00 + v[k + 1] * w01 + v[below] * w10 + v[below + 1] * w11
        return None if pu != pu else (pu, pv)

    def blobs(self, pose: tuple[float, float, float], dots, noise, lost, own: int
              ) -> tuple[list[tuple[float, float]], int]:
        """The image positions of the floor ``dots`` [(x, y), ...] the camera sees from ``pose``, each off by its
        ``noise`` (du, dv) px, leaving out those ``lost`` (dropped by the tracker this frame); and how many of the
        first ``own`` (the robot's own pattern) are in view, dropped or not."""
        x, y, theta = pose
        c, s = math.cos(theta), math.sin(theta)
        out = []
        in_view = 0
        for k, ((dx, dy), (nu, nv), gone) in enumerate(zip(dots, noise, lost)):
            ax, ay = dx - x, dy - y
            seen = self.pixel(c * ax + s * ay, -s * ax + c * ay)
            if seen is not None:
                in_view += k < own
                if not gone:
                    out.append((seen[0] + nu, seen[1] + nv))
        return out, in_view
