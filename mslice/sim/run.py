"""One robot's print, simulated: the controller in the loop with the world, tick by tick of its motor loop.

The robot starts on its schedule's first pose. Its clock is synced to the
projector's by the start marker, which the camera sees in the first frame
exposed after it appears: the clock is off by up to half a camera frame. At
each motor update the controller takes the newest frame that has arrived
(exposed ``camera.latency`` earlier) and commands the wheels; the world
drives them for one period. The arm, the lead screw and the extruder follow
the schedule at the robot's clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..constants import SAME_TIME
from ..camera.model import camera_for, dots_in_view
from ..motion.kinematics import TWIST, Kinematics, rim
from ..motion.timing import Trajectory
from ..profile import Profile
from ..progress import Progress, quiet
from ..projector.pattern import Track, base_pose_at, pattern_params, robot_colours
from ..robot.identity import RobotId
from ..robot.kinematics import kinematics_for
from .control import Controller, Interaction, Tracker, control_settings, flow_table
from .world import Projected, View, Wheels, drive, misregistrations, passes_filter, projected, wheels_for

BLOCK = 4096
"""Camera frames (and motor updates) whose random draws are made together."""


@dataclass(frozen=True, eq=False)
class SimRun:
    """One robot's simulated print, a row per motor update; every field an (n,) array.

    t (s, true time); x, y (mm), theta (rad): the true base pose; nozzle_x, nozzle_y (mm): the true nozzle; v, v_side
    (mm/s), omega (rad/s): the commanded twist; dots: dots tracked in the newest frame; in_view: dots of its pattern in
    that frame's view, tracked or dropped; error (px): their RMS error;
    state: TRACKING or LOST; extruding, layer, feed (mm/s of filament): what the schedule had the extruder do.
    """

    robot: RobotId
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    nozzle_x: np.ndarray
    nozzle_y: np.ndarray
    v: np.ndarray
    v_side: np.ndarray
    omega: np.ndarray
    dots: np.ndarray
    in_view: np.ndarray
    error: np.ndarray
    state: np.ndarray
    extruding: np.ndarray
    layer: np.ndarray
    feed: np.ndarray
    clock_offset: float
    stopped: bool = False
    """Whether the robot strayed ``sim.give_up`` from its plan and the run stopped there."""


def _at(schedule: Trajectory, t: np.ndarray, name: str) -> np.ndarray:
    return np.interp(t, schedule.t, getattr(schedule, name))


def _held(schedule: Trajectory, t: np.ndarray, name: str) -> np.ndarray:
    """A column that changes in steps (extruding, layer), held from the sample at or before each time."""
    index = np.clip(np.searchsorted(schedule.t, t, side="right") - 1, 0, len(schedule.t) - 1)
    return getattr(schedule, name)[index]


@dataclass(frozen=True, eq=False)
class _Robot:
    """One robot's side of the loop and what its world shows it."""

    shown: Projected
    view: View
    controller: Controller
    tracker: Tracker
    wheels: Wheels
    kinematics: Kinematics


def _robot(robot: RobotId, tracks: list[Track], profile: Profile, interaction: Interaction | None,
           mode: str | None, seed: int) -> _Robot:
    pattern = pattern_params(profile)
    count = len(tracks)
    colours = robot_colours(count, profile.projector.pattern_colours)
    others = [tracks[k] for k in range(count) if k != robot
              and passes_filter(colours[robot], colours[k], profile.sim.hue_window)]
    camera = camera_for(profile.camera)
    desired = dots_in_view(camera, pattern.dots)
    kin = kinematics_for(profile.robot)
    return _Robot(
        projected(tracks[robot], others, pattern.layout, pattern.tiles.homographies, pattern.dot_rendering,
                  pattern.frame_rate, misregistrations(pattern.tiles.homographies, pattern.resolution,
                                                       profile.sim.tile_offset, profile.sim.tile_rotation, seed)),
        View(camera, (profile.robot.base_radius, profile.robot.body_height), pattern.dots),
        Controller(control_settings(profile, kin, mode), desired, flow_table(camera, interaction)),
        Tracker(desired, profile.sim.track_gate), wheels_for(profile), kin)


MOVED = 0.01
"""mm. How far the pattern's place in the robot frame moves before the controller's wanted view of it is redrawn."""


def drawn_offsets(schedule: Trajectory, track: Track) -> np.ndarray | None:
    """Where the pattern track draws the pattern in the frame of the base's scheduled pose at each projector frame
    ((n, 2) offsets), as the robot's controller reads it off the track and its schedule; None where that place
    never changes (the plan's one placement, no stretches)."""
    x, y, theta = base_pose_at(schedule, track.t)
    dx, dy = track.x - x, track.y - y
    c, s = np.cos(theta), np.sin(theta)
    offsets = np.column_stack([c * dx + s * dy, -s * dx + c * dy])
    if np.ptp(offsets, axis=0).max() <= MOVED:
        return None
    return offsets


def motor_updates(duration: float, period: float) -> int:
    """How many motor updates a run of a ``duration`` s schedule takes, one each ``period`` s from 0."""
    return int(math.floor(duration / period)) + 1


def simulate_robot(robot: RobotId, schedules: list[Trajectory], tracks: list[Track], profile: Profile, *,
                   interaction: Interaction | None = None, mode: str | None = None, seed: int = 0,
                   progress: Progress = quiet) -> SimRun:
    """Simulate ``robot`` of a plan: ``schedules`` and pattern ``tracks`` of every robot, in order
    (the others' patterns matter only where its colour filter lets them through). A robot that strays
    ``sim.give_up`` from its plan has failed the print there: its run stops."""
    rng = np.random.default_rng([seed, robot.number])
    schedule = schedules[robot]
    r = _robot(robot, tracks, profile, interaction, mode, seed)
    frame_period, latency = 1.0 / profile.camera.frame_rate, profile.camera.latency
    phase = float(rng.uniform(0.0, frame_period))
    offset = float(rng.uniform(-0.5, 0.5)) * frame_period
    period = r.wheels.period
    ticks = motor_updates(schedule.duration, period)
    clock = np.arange(ticks) * period + offset
    planned = np.column_stack([_at(schedule, clock, name) for name in TWIST]).tolist()
    drives = r.kinematics.drives
    where = np.column_stack([_at(schedule, clock - offset, "x"), _at(schedule, clock - offset, "y")]).tolist()
    give_up = profile.sim.give_up ** 2
    xs, ys, ths, commands, dots, views, errors, states = [], [], [], [], [], [], [], []
    pose, rims = (float(schedule.x[0]), float(schedule.y[0]), float(schedule.theta[0])), (0.0,) * len(drives)
    count = r.shown.dots.shape[1]
    frame = tracked = in_view = 0
    layout = pattern_params(profile).layout
    wanted = drawn_offsets(schedule, tracks[robot])
    placed = None
    for k in range(ticks):
        if (pose[0] - where[k][0]) ** 2 + (pose[1] - where[k][1]) ** 2 > give_up:
            break
        xs.append(pose[0])
        ys.append(pose[1])
        ths.append(pose[2])
        seen = None
        while phase + frame * frame_period + latency <= k * period + SAME_TIME:
            row = frame % BLOCK
            if row == 0:
                noise = (rng.standard_normal((BLOCK, count, 2)) * profile.camera.pixel_noise).tolist()
                lost = (rng.uniform(size=(BLOCK, count)) < profile.camera.dropout).tolist()
            exposed = phase + frame * frame_period
            if wanted is not None:
                # The place of the frame the projector shows at the exposure, as the camera sees it, not one
                # between frames: a glide moves the pattern a frame's worth at a time.
                shown = min(r.shown.frame(exposed), len(wanted) - 1)
                here = (float(wanted[shown, 0]), float(wanted[shown, 1]))
                if placed is None or abs(here[0] - placed[0]) + abs(here[1] - placed[1]) > MOVED:
                    placed = here
                    r.controller.desired = r.tracker.desired = [
                        tuple(map(float, d)) for d in dots_in_view(r.view.camera, layout + np.asarray(here))]
            i = int(exposed / period)
            f, j = exposed / period - i, min(i + 1, k)
            past = (xs[i] + f * (xs[j] - xs[i]), ys[i] + f * (ys[j] - ys[i]), ths[i] + f * (ths[j] - ths[i]))
            blobs, in_view = r.view.blobs(past, r.shown.at(exposed), noise[row], lost[row], r.shown.own)
            seen = r.tracker.assign(blobs, exposed + offset)
            tracked = len(seen)
            frame += 1
        twist = r.controller.command(seen, planned[k])
        commands.append(twist)
        dots.append(tracked)
        views.append(in_view)
        errors.append(r.controller.error)
        states.append(r.controller.state)
        if k % BLOCK == 0:
            slips = (r.wheels.slip + rng.standard_normal((BLOCK, len(drives))) * r.wheels.slip_noise).tolist()
            progress(f"simulating {robot.name}", k, ticks)
        pose, rims = drive(pose, rims, tuple(r.wheels.quantised(rim(row, twist)) for row in drives), r.wheels,
                           slips[k % BLOCK])
    progress(f"simulating {robot.name}", ticks, ticks)
    n = len(xs)
    xs, ys, ths, commands, clock = np.array(xs), np.array(ys), np.array(ths), np.array(commands).reshape(-1, 3), clock[:n]
    nozzle = r.kinematics.nozzle(xs, ys, ths, _at(schedule, clock, "phi"))
    return SimRun(robot=robot, t=clock - offset, x=xs, y=ys, theta=ths, nozzle_x=nozzle[:, 0], nozzle_y=nozzle[:, 1],
                  v=commands[:, 0], v_side=commands[:, 1], omega=commands[:, 2], dots=np.array(dots, dtype=np.int64),
                  in_view=np.array(views, dtype=np.int64), error=np.array(errors),
                  state=np.array(states, dtype=np.int8), extruding=_held(schedule, clock, "extruding"),
                  layer=_held(schedule, clock, "layer"), feed=_at(schedule, clock, "feed"), clock_offset=offset,
                  stopped=n < ticks)
