"""The controller a robot runs: from the camera's dots to wheel speed commands (the paper's LBVS law).

In: the blobs the camera's colour filter finds in each frame (pixels), the
schedule's base speeds at the robot's clock, and an interaction matrix model
``L_e(u)`` (learned by ``mslice lbvs learn``, or the camera's own). Out: the
base's twist ``[v, v_side, omega]``, which the robot kind's drives turn into
wheel speeds. The arm, the lead screw and the extruder are not its business:
they run open-loop from the schedule on the same clock.

Two modes:

- ``paper``: the paper's law, ``v_theta = -lambda L_e^+ e``, with ``e`` as
  it states it for a moving pattern (section III-A): the dots' optical flow
  from the previous frame to the current one, stacked over the dots seen in
  both (``paper_error = "flow"``; a dot missed in the previous frame is given
  the place the flow found since predicts). ``L_e^+ e`` is then the base's
  motion against its pattern over that frame, and each frame's
  ``-lambda L_e^+ e`` changes the command the base runs at, as a velocity
  servo does. The constraints (section III-B): lambda split by the distance
  to the pattern (the dots' RMS offset from ``u*``, where the camera sees
  each dot when the robot keeps to its plan): ``gain_far`` far,
  ``gain_near`` near; the command sent capped at ``speed_cap`` and
  ``turn_cap``; the rotation mode, steering on any ``min_dots`` dots, and
  stopping with fewer. Without them: ``gain_far``, no caps, and the whole
  pattern needed in both frames; short of it the last command is held, as
  the paper saw its robot do, and that frame's flow is lost to the law.
  ``paper_error = "offset"`` reads ``e`` as the dots' offset ``u - u*``
  from their targets instead, the classic law for a still target.
- ``feedforward``: the schedule's twist corrected by a tracking law on the
  pose error ``-d``, ``d = L_e^+ (u - u*)`` the base motion that would make
  the dots' offset from their targets, now with a sideways column beside
  ``L_e``'s (with the pattern beside the base, sideways error is what moves
  the nozzle off the wall, and ``L_e`` alone cannot see it), low-pass
  filtered (``error_filter``) against pixel noise; with the pattern lost,
  the schedule's speeds alone. A base that can move sideways corrects
  sideways error sideways; a differential drive steers it out.
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..constants import SINGULAR
from ..camera.model import Camera, on_floor
from ..motion.kinematics import Kinematics, twist_columns
from ..profile import Profile

Interaction = Callable[[np.ndarray], np.ndarray]
"""``L_e`` (n, 2, 2) at pixels (n, 2): pixel velocity per base speed (mm/s) and turn rate (rad/s)."""

REACQUIRE = 0.5
"""s. A dot unseen for longer than this is looked for where the dots found with it say it should be."""

TRACKING, LOST = 0, 1
"""Controller states, as the simulation's CSV writes them."""


@dataclass(frozen=True)
class ControlSettings:
    """The controller's settings (``[sim]``) and the robot figures it needs."""

    mode: str
    paper_error: str
    """What the paper mode's error is: ``flow`` (from the previous frame) or ``offset`` (from the targets)."""
    gain: float
    gain_far: float
    gain_near: float
    near_error: float
    constraints: bool
    min_dots: int
    max_speed: float
    """The robot's top speed (the feedforward law's scale for sideways error)."""
    speed_cap: float
    turn_cap: float
    sideways: bool
    """Whether the robot kind's drives move the base sideways."""
    smoothing: float
    """Share of a new frame's pose error taken into the feedforward mode's filtered one (from ``error_filter``)."""


def control_settings(profile: Profile, kin: Kinematics, mode: str | None = None) -> ControlSettings:
    """The controller of the profile's robot, of kind ``kin``; ``mode`` overrides ``sim.control_mode``."""
    s = profile.sim
    smoothing = 1.0 - math.exp(-1.0 / (profile.camera.frame_rate * s.error_filter)) if s.error_filter > 0 else 1.0
    return ControlSettings(mode or s.control_mode, s.paper_error, s.gain, s.gain_far, s.gain_near, s.near_error,
                           bool(s.constraints), s.min_dots, profile.robot.max_speed, s.speed_cap, s.turn_cap,
                           "v_side" in twist_columns(kin), smoothing)


class FlowTable:
    """The flow of a floor point seen at each pixel per unit of base motion, [forward mm, sideways mm, turn rad]:
    a model sampled on a grid over the image, read back bilinearly in plain floats (cheap enough for every dot of
    every frame)."""

    def __init__(self, values: np.ndarray, step: float, shape: tuple[int, int]):
        self.step = step
        self.columns, self.rows = shape
        self.values = [array("d", values[:, :, k].ravel()) for k in range(6)]

    def at(self, u: float, v: float) -> list[float]:
        """The 2 x 3 matrix at pixel (u, v), row by row: [du/forward, du/sideways, du/turn, dv/...]."""
        cu = min(max(u / self.step, 0.0), self.columns - 1.000001)
        cv = min(max(v / self.step, 0.0), self.rows - 1.000001)
        i, j = int(cu), int(cv)
        fx, fy = cu - i, cv - j
        k = j * self.columns + i
        w00, w01, w10, w11 = (1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy
        below = k + self.columns
        return [t[k] * w00 + t[k + 1] * w01 + t[below] * w10 + t[below + 1] * w11 for t in self.values]


def flow_table(camera: Camera, interaction: Interaction | None = None, cell: float = 10.0) -> FlowTable:
    """The flow table of ``interaction`` (a learned ``L_e``; None: the camera's true one), every ``cell`` px.

    Its sideways column no calibration run can teach (a differential-drive base never moves sideways), so it comes
    from the camera's model, as the true forward and turn columns do."""
    width, height = camera.resolution
    columns, rows = int(math.ceil(width / cell)) + 1, int(math.ceil(height / cell)) + 1
    us, vs = np.arange(columns) * cell, np.arange(rows) * cell
    grid = np.stack(np.meshgrid(us, vs), axis=-1).reshape(-1, 2)
    matrices = np.nan_to_num((interaction or camera.interaction)(grid))
    p = camera.floor_points(grid)
    shift = 0.01
    left = camera.project(on_floor(p + [0.0, -shift]))[0]
    right = camera.project(on_floor(p + [0.0, shift]))[0]
    sideways = np.nan_to_num((left - right) / (2 * shift))
    values = np.stack([matrices[:, :, 0], sideways, matrices[:, :, 1]], axis=2).reshape(-1, 6)
    return FlowTable(values.reshape(rows, columns, 6), cell, (columns, rows))


class Tracker:
    """Gives each blob of a frame its dot's number: the nearest blob within the gate of where the dot was last
    seen (or, unseen a while, of where the dots found with it say it is)."""

    def __init__(self, desired: np.ndarray, gate: float):
        self.desired = [tuple(map(float, d)) for d in desired]
        self.last = list(self.desired)
        self.seen = [-math.inf] * len(desired)
        self.gate = gate

    def assign(self, blobs: list[tuple[float, float]], stamp: float) -> list[tuple[int, float, float]]:
        """The tracked dots among ``blobs`` of a frame taken at ``stamp``: (number, u, v), by number."""
        fresh = [i for i in range(len(self.desired)) if stamp - self.seen[i] <= REACQUIRE]
        free = list(range(len(blobs)))
        found = self._match(blobs, free, fresh, self.last)
        stale = [i for i in range(len(self.desired)) if stamp - self.seen[i] > REACQUIRE]
        if stale and free:
            if found:
                shifts = sorted(u - self.desired[i][0] for i, u, _ in found), sorted(v - self.desired[i][1]
                                                                                   for i, _, v in found)
                du, dv = shifts[0][len(found) // 2], shifts[1][len(found) // 2]
            else:
                du = dv = 0.0
            found += self._match(blobs, free, stale, [(u + du, v + dv) for u, v in self.desired])
        for i, u, v in found:
            self.last[i] = (u, v)
            self.seen[i] = stamp
        return sorted(found)

    def _match(self, blobs, free: list[int], wanted: list[int], predicted) -> list[tuple[int, float, float]]:
        """Nearest pairs first, each blob and dot used once; ``free`` loses the blobs taken."""
        gate2 = self.gate * self.gate
        pairs = []
        for i in wanted:
            pu, pv = predicted[i]
            for b in free:
                d = (blobs[b][0] - pu) ** 2 + (blobs[b][1] - pv) ** 2
                if d <= gate2:
                    pairs.append((d, i, b))
        pairs.sort()
        taken_dots, taken_blobs, found = set(), set(), []
        for _, i, b in pairs:
            if i not in taken_dots and b not in taken_blobs:
                taken_dots.add(i)
                taken_blobs.add(b)
                found.append((i, blobs[b][0], blobs[b][1]))
        free[:] = [b for b in free if b not in taken_blobs]
        return found


class Controller:
    """The law: tracked dots and the schedule's twist in, the base's twist out."""

    def __init__(self, settings: ControlSettings, desired: np.ndarray, flow: FlowTable):
        self.settings = settings
        self.desired = [tuple(map(float, d)) for d in desired]
        self.flow = flow
        self.last = (0.0, 0.0, 0.0)
        self.state = TRACKING
        self.error = 0.0
        self.correction = (0.0, 0.0, 0.0)
        self.previous: dict[int, tuple[float, float]] = {}
        self.servo = (0.0, 0.0)
        """The paper mode's command [v, omega] before its caps (the flow law's running sum)."""

    def pose_error(self, tracked: list[tuple[int, float, float]]) -> tuple[float, float, float]:
        """The base motion [forward mm, sideways mm, turn rad] that would make the tracked dots' offset
        ``e = u - u*`` from their targets, by least squares over them: ``L_e^+ e`` (paper mode: forward and turn
        only, as the paper's ``L_e`` has no sideways column)."""
        return self._motion([(u, v, u - self.desired[i][0], v - self.desired[i][1]) for i, u, v in tracked],
                            self.settings.mode == "feedforward")

    def flow_motion(self, tracked: list[tuple[int, float, float]]) -> tuple[float, float]:
        """The base's motion [forward mm, turn rad] against its pattern since the previous frame, ``L_e^+ e`` with
        ``e`` the flow of the dots tracked in both frames (the paper's ``L_e``: forward and turn only)."""
        prior = self.previous
        forward, _, turn = self._motion([(u, v, u - prior[i][0], v - prior[i][1]) for i, u, v in tracked
                                         if i in prior], False)
        return forward, turn

    def _motion(self, rows: list[tuple[float, float, float, float]], sideways: bool) -> tuple[float, float, float]:
        """Least-squares base motion for flows (eu, ev) seen at pixels (u, v); without ``sideways``, forward and turn
        only."""
        a = [0.0] * 6
        r = [0.0, 0.0, 0.0]
        for u, v, eu, ev in rows:
            m = self.flow.at(u, v)
            for row, e in ((m[0:3], eu), (m[3:6], ev)):
                f, s, t = row if sideways else (row[0], 0.0, row[2])
                a[0] += f * f
                a[1] += f * s
                a[2] += f * t
                a[3] += s * s
                a[4] += s * t
                a[5] += t * t
                r[0] += f * e
                r[1] += s * e
                r[2] += t * e
        if not sideways:
            det = a[0] * a[5] - a[2] * a[2]
            if abs(det) < SINGULAR:
                return (0.0, 0.0, 0.0)
            return ((a[5] * r[0] - a[2] * r[2]) / det, 0.0, (a[0] * r[2] - a[2] * r[0]) / det)
        return _solve3(a, r)

    def command(self, tracked: list[tuple[int, float, float]] | None, planned: tuple[float, float, float]
                ) -> tuple[float, float, float]:
        """The twist [v, v_side, omega] for a new frame's tracked dots (None: no new frame; the last frame's
        command or correction holds) and the schedule's twist now."""
        if self.settings.mode == "feedforward":
            self.last = self._fed_forward(tracked, planned)
        elif tracked is not None:
            self.last = self._paper(tracked)
        return self.last

    def _measure(self, tracked: list[tuple[int, float, float]], needed: int) -> None:
        """The state and the dots' RMS offset from their targets for a new frame."""
        self.state = TRACKING if len(tracked) >= max(needed, 1) else LOST
        if self.state == TRACKING:
            self.error = math.sqrt(sum((u - self.desired[i][0]) ** 2 + (v - self.desired[i][1]) ** 2
                                       for i, u, v in tracked) / (2 * len(tracked)))

    def _fed_forward(self, tracked, planned: tuple[float, float, float]) -> tuple[float, float, float]:
        s = self.settings
        if tracked is not None:
            self._measure(tracked, s.min_dots)
            if self.state == TRACKING:
                new = self.pose_error(tracked)
                self.correction = tuple(c + s.smoothing * (n - c) for c, n in zip(self.correction, new))
        v, side, omega = planned
        if self.state == TRACKING:
            # The plan's pose relative to the robot's is minus the motion that made the error. A differential
            # drive steers sideways error out: that term turns with the direction of travel and the heading
            # term does not, so the law corrects driving forwards and backwards alike.
            ex, ey, eth = (-c for c in self.correction)
            if s.sideways:
                v, side = v + s.gain * ex, side + s.gain * ey
                omega = omega + s.gain * math.sin(eth)
            else:
                v = v * math.cos(eth) + s.gain * ex
                omega = omega + s.gain * math.sin(eth) + s.gain * s.gain / (4 * s.max_speed ** 2) * planned[0] * ey
        return (v, side, omega)

    def _paper(self, tracked: list[tuple[int, float, float]]) -> tuple[float, float, float]:
        s = self.settings
        flow = s.paper_error == "flow"
        if not s.constraints:
            whole = len(tracked) == len(self.desired) and (not flow or len(self.previous) == len(self.desired))
            self._measure(tracked if whole else [], len(self.desired))
        else:
            self._measure([dot for dot in tracked if dot[0] in self.previous] if flow else tracked, s.min_dots)
        if self.state == LOST:
            if s.constraints:
                self.servo = (0.0, 0.0)
        else:
            gain = s.gain_near if s.constraints and self.error < s.near_error else s.gain_far
            if flow:
                forward, turn = self.flow_motion(tracked)
                self.servo = (self.servo[0] - gain * forward, self.servo[1] - gain * turn)
                self._predict(forward, turn)
            else:
                forward, _, turn = self.pose_error(tracked)
                self.servo = (-gain * forward, -gain * turn)
        v, omega = self.servo
        if s.constraints:
            v = max(-s.speed_cap, min(s.speed_cap, v))
            omega = max(-s.turn_cap, min(s.turn_cap, omega))
        self.previous.update({i: (u, v) for i, u, v in tracked})
        return (v, 0.0, omega)

    def _predict(self, forward: float, turn: float) -> None:
        """Moves every dot's previous position by the flow the frame's motion makes there: a dot missed in this
        frame keeps a previous position the next frame can take its flow from."""
        for i, (u, v) in self.previous.items():
            m = self.flow.at(u, v)
            self.previous[i] = (u + m[0] * forward + m[2] * turn, v + m[3] * forward + m[5] * turn)


def _solve3(a: list[float], r: list[float]) -> tuple[float, float, float]:
    """The solution of the symmetric 3 x 3 system (upper triangle ``a`` by rows) for ``r``, by Cramer's rule; zeros
    where it is singular."""
    a00, a01, a02, a11, a12, a22 = a
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    det = a00 * c00 + a01 * c01 + a02 * c02
    if abs(det) < SINGULAR:
        return (0.0, 0.0, 0.0)
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    return ((c00 * r[0] + c01 * r[1] + c02 * r[2]) / det,
            (c01 * r[0] + c11 * r[1] + c12 * r[2]) / det,
            (c02 * r[0] + c12 * r[1] + c22 * r[2]) / det)
