"""The calibration run: the motion a robot drives while its camera records the calibration dots.

The robot holds a sequence of velocity commands ``(v, omega)``, each reached
by a smooth jerk-limited change (a quintic blend, whose peak acceleration
and jerk are known in closed form) and held for a while. Two styles:

- ``mixed`` (the default): both at once, at several speeds: every
  combination of four speed levels of ``v`` and of ``omega``, both signs,
  drawn in a seeded order, so that the two columns of the interaction matrix
  are excited together and the dots sweep the whole image;
- ``paper``: the paper's procedure: straight runs forwards and backwards,
  then spins in place, each at the same four levels.

Every command is chosen so that the robot's base and the floor its camera
looks at stay inside the projected floor for the whole of its blend and hold;
where a command would leave it, the next in the drawn order is tried (a spin
in place is always possible where the robot stands).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from ..constants import RATE_FLOOR, SAME_POINT, SPAN_FLOOR
from ..camera.model import Camera
from ..errors import MsliceError
from ..geometry import frame_to_floor
from ..motion.kinematics import Kinematics, drive_speeds
from ..motion.move import MoveKind, Pose
from ..motion.timing import Limits, Trajectory

STYLES = ("mixed", "paper")
"""Calibration run styles (see the module)."""

SPEED_LEVELS = (0.25, 0.5, 0.75, 1.0)
"""Shares of the largest speed (and turn rate) the commands are drawn from."""

SPEED_SHARE = 0.9
"""Share of each limit (speed, turn rate, wheel speed, acceleration, jerk) the run uses: a margin for the
controller."""

HOLD = (1.0, 3.0)
"""s. Shortest and longest time a command is held after its blend."""

BLEND_ACCEL = 1.875
"""Peak of the quintic blend's first derivative (10 s^3 - 15 s^4 + 6 s^5 has 15/8)."""

BLEND_JERK = 10.0 / math.sqrt(3.0)
"""Peak of its second derivative."""

VIEW_SHARE = 0.5
"""Share of the image (about its centre, on each axis) whose floor must stay inside the projected floor."""

VIEW_RANGE = 1500.0
"""mm. Floor seen farther than this from the camera does not count as looked at (rays near the horizon)."""

TRIES = 40
"""Commands tried in turn before the run settles for a spin in place."""

INTEGRATION_STEPS = 20
"""Sub-steps per tick over which the pose is integrated."""


@dataclass(frozen=True, eq=False)
class CalibrationRun:
    """A calibration run: its style, the commands (m, 2) of v (mm/s) and omega (rad/s) with the times (m,) each
    is reached, and the sampled motion on the shared clock."""

    style: str
    commands: np.ndarray
    reached: np.ndarray
    trajectory: Trajectory

    @property
    def duration(self) -> float:
        return self.trajectory.duration


def view_points(camera: Camera, kin: Kinematics) -> np.ndarray:
    """Points (k, 2) in the robot frame that must stay inside the projected floor: the base's edge and the floor
    the middle of the image sees."""
    ring = np.linspace(0.0, 2 * math.pi, 24, endpoint=False)
    edge = kin.base_radius * np.column_stack([np.cos(ring), np.sin(ring)])
    width, height = camera.resolution
    u, v = np.meshgrid(np.linspace(0.5 - VIEW_SHARE / 2, 0.5 + VIEW_SHARE / 2, 9) * width,
                       np.linspace(0.5 - VIEW_SHARE / 2, 0.5 + VIEW_SHARE / 2, 7) * height)
    floor = camera.floor_points(np.column_stack([u.ravel(), v.ravel()]))
    near = np.isfinite(floor).all(axis=1)
    near[near] = np.linalg.norm(floor[near] - camera.position[:2], axis=1) <= VIEW_RANGE
    return np.vstack([edge, floor[near]])


def calibration_run(limits: Limits, kin: Kinematics, camera: Camera, floor, start: Pose, *, style: str,
                    duration: float, seed: int, sample_rate: float) -> CalibrationRun:
    """The calibration run of ``style`` from ``start``, about ``duration`` s long, inside ``floor`` (a polygon);
    seeded, sampled at ``sample_rate``."""
    if style not in STYLES:
        raise MsliceError(f"--style must be one of {', '.join(STYLES)}, got '{style}'")
    if not (math.isfinite(duration) and 0 < duration <= 36000):
        raise MsliceError(f"--duration must be more than 0 and at most 36000 s, got {duration:g}")
    points = view_points(camera, kin)
    shapely.prepare(floor)
    if not shapely.contains_xy(floor, *frame_to_floor(start.x, start.y, start.theta, points)[0].T).all():
        raise MsliceError(f"the calibration run's start ({start.x:g}, {start.y:g}) mm: the robot or the floor its "
                          "camera sees is outside the projected floor")
    rng = np.random.default_rng(seed)
    v_top = SPEED_SHARE * min(limits.max_speed, limits.max_wheel_speed)
    lever = max(abs(turn) for _, _, turn in limits.drives)
    w_top = SPEED_SHARE * min(limits.max_angular_speed, limits.max_wheel_speed / lever)
    pool = _commands(style, v_top, w_top, SPEED_SHARE * limits.max_wheel_speed, limits.drives)
    dt = 1.0 / sample_rate
    state = np.array([start.x, start.y, start.theta])
    now = np.zeros(2)
    pieces, commands, reached, t = [], [], [], 0.0
    order = _drawn(style, pool, rng)
    while t < duration:
        hold = float(rng.uniform(*HOLD))
        for tries in range(TRIES + 1):
            target = next(order) if tries < TRIES else np.array([0.0, math.copysign(w_top * SPEED_LEVELS[0], now[1] or 1.0)])
            blend = _blend_time(now, target, limits)
            span = _ticks(blend + hold, dt)
            v, w = _velocities(now, target, blend, span, dt)
            pose = _integrate(state, v, w, dt)
            if shapely.contains_xy(floor, *frame_to_floor(pose[:, 0], pose[:, 1], pose[:, 2], points).reshape(-1, 2).T).all():
                break
        else:
            raise MsliceError("no calibration command keeps the robot inside the projected floor where it stands; "
                              "start it nearer the middle (--at)")
        pieces.append((v[1:], w[1:], pose[1:]))
        commands.append(target)
        reached.append(t + blend)
        t += (len(v) - 1) * dt
        state, now = pose[-1], target
    # Come to rest.
    stop = np.zeros(2)
    blend = _blend_time(now, stop, limits)
    v, w = _velocities(now, stop, blend, _ticks(blend, dt), dt)
    pose = _integrate(state, v, w, dt)
    pieces.append((v[1:], w[1:], pose[1:]))
    v = np.concatenate([[0.0]] + [p[0] for p in pieces])
    w = np.concatenate([[0.0]] + [p[1] for p in pieces])
    pose = np.vstack([[[start.x, start.y, start.theta]]] + [p[2] for p in pieces])
    return CalibrationRun(style, np.array(commands), np.array(reached), _trajectory(pose, v, w, dt, start, kin))


def _commands(style: str, v_top: float, w_top: float, wheel: float, drives) -> np.ndarray:
    """The pool of commands (n, 2) a style draws from, each within the wheel speed."""
    levels = np.array(SPEED_LEVELS)
    if style == "paper":
        straight = np.array([[s * level * v_top, 0.0] for level in levels for s in (1.0, -1.0)])
        spin = np.array([[0.0, s * level * w_top] for level in levels for s in (1.0, -1.0)])
        return np.vstack([straight, spin])
    pool = np.array([[sv * a * v_top, sw * b * w_top] for a in levels for b in levels for sv in (1.0, -1.0)
                     for sw in (1.0, -1.0)])
    # Scale each down along its own direction where the wheels could not keep it.
    need = np.abs(drive_speeds(drives, pool[:, 0], np.zeros(len(pool)), pool[:, 1])).max(axis=0) / wheel
    return pool / np.maximum(need, 1.0)[:, None]


def _drawn(style: str, pool: np.ndarray, rng: np.random.Generator):
    """Commands in a seeded order, endlessly: a fresh shuffle of the pool each round (the paper's style: the
    straight runs first, then the spins)."""
    while True:
        if style == "paper":
            half = len(pool) // 2
            for part in (pool[:half], pool[half:]):
                yield from part[rng.permutation(len(part))]
        else:
            yield from pool[rng.permutation(len(pool))]


def _blend_time(now: np.ndarray, target: np.ndarray, limits: Limits) -> float:
    """The shortest quintic blend from ``now`` to ``target`` within the acceleration and jerk limits (with the
    run's margin)."""
    dv, dw = np.abs(target - now)
    share = SPEED_SHARE
    return max(BLEND_ACCEL * dv / (share * limits.max_accel), math.sqrt(BLEND_JERK * dv / (share * limits.max_jerk)),
               BLEND_ACCEL * dw / (share * limits.max_angular_accel),
               math.sqrt(BLEND_JERK * dw / (share * limits.max_angular_jerk)))


def _ticks(span: float, dt: float) -> int:
    return max(1, int(math.ceil(span / dt)))


def _velocities(now: np.ndarray, target: np.ndarray, blend: float, ticks: int, dt: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """v and omega at ticks 0..ticks (``dt`` apart) of a quintic blend of ``blend`` s from ``now`` to ``target``,
    then holding it."""
    share = np.clip(np.arange(ticks + 1) * dt / blend, 0.0, 1.0) if blend > 0 else np.ones(ticks + 1)
    s = share**3 * (10.0 - 15.0 * share + 6.0 * share**2)
    return now[0] + (target[0] - now[0]) * s, now[1] + (target[1] - now[1]) * s


def _integrate(state: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    """Poses (n, 3) at the ticks of velocities ``v``, ``w`` (n,) from ``state``: unicycle motion, integrated over
    INTEGRATION_STEPS sub-steps per tick with the velocities interpolated linearly between ticks."""
    n = len(v)
    pose = np.empty((n, 3))
    pose[0] = state
    share = (np.arange(INTEGRATION_STEPS) + 0.5) / INTEGRATION_STEPS
    vs = v[:-1, None] + (v[1:] - v[:-1])[:, None] * share[None, :]
    ws = w[:-1, None] + (w[1:] - w[:-1])[:, None] * share[None, :]
    h = dt / INTEGRATION_STEPS
    theta_steps = np.concatenate([[state[2]], state[2] + np.cumsum(ws.ravel() * h)])
    mid = 0.5 * (theta_steps[1:] + theta_steps[:-1])
    x = state[0] + np.concatenate([[0.0], np.cumsum(vs.ravel() * np.cos(mid) * h)])
    y = state[1] + np.concatenate([[0.0], np.cumsum(vs.ravel() * np.sin(mid) * h)])
    pose[1:, 0] = x[INTEGRATION_STEPS::INTEGRATION_STEPS]
    pose[1:, 1] = y[INTEGRATION_STEPS::INTEGRATION_STEPS]
    pose[1:, 2] = theta_steps[INTEGRATION_STEPS::INTEGRATION_STEPS]
    return pose


def _trajectory(pose: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float, start: Pose, kin: Kinematics) -> Trajectory:
    n = len(v)
    phi = np.full(n, start.phi)
    nozzle = kin.nozzle(pose[:, 0], pose[:, 1], pose[:, 2], phi)
    moving = np.where(np.abs(v) > SAME_POINT, MoveKind.TRAVEL, np.where(np.abs(w) > RATE_FLOOR, MoveKind.PIVOT, MoveKind.WAIT))
    return Trajectory(t=np.arange(n) * dt, x=pose[:, 0].copy(), y=pose[:, 1].copy(), theta=pose[:, 2].copy(), v=v,
                      v_side=np.zeros(n), omega=w, phi=phi, z=np.full(n, start.z), nozzle_x=nozzle[:, 0].copy(), nozzle_y=nozzle[:, 1].copy(),
                      feed=np.zeros(n), extruding=np.zeros(n, dtype=np.int8), layer=np.full(n, -1, dtype=np.int64),
                      motion=moving.astype(np.int8), move=np.zeros(n, dtype=np.int64))


def poses_at(run: Trajectory, t: np.ndarray) -> np.ndarray:
    """The base poses (n, 3) at times ``t`` within the run: from the tick before each, integrated as the run was
    (velocities linear between ticks), so that poses between ticks follow the drive's arcs, not chords."""
    t = np.clip(np.asarray(t, dtype=np.float64), run.t[0], run.t[-1])
    i = np.clip(np.searchsorted(run.t, t, side="right") - 1, 0, max(len(run.t) - 2, 0))
    span = np.maximum(run.t[np.minimum(i + 1, len(run.t) - 1)] - run.t[i], SPAN_FLOOR)
    elapsed = t - run.t[i]
    share = (np.arange(INTEGRATION_STEPS) + 0.5) / INTEGRATION_STEPS
    at = elapsed[:, None] * share[None, :] / span[:, None]
    nxt = np.minimum(i + 1, len(run.t) - 1)
    v = run.v[i, None] + (run.v[nxt] - run.v[i])[:, None] * at
    w = run.omega[i, None] + (run.omega[nxt] - run.omega[i])[:, None] * at
    h = (elapsed / INTEGRATION_STEPS)[:, None]
    turned = np.cumsum(w * h, axis=1)
    mid = run.theta[i, None] + turned - 0.5 * w * h
    x = run.x[i] + (v * np.cos(mid) * h).sum(axis=1)
    y = run.y[i] + (v * np.sin(mid) * h).sum(axis=1)
    return np.column_stack([x, y, run.theta[i] + turned[:, -1]])
