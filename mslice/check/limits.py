"""Invariants 3 and 4: every limit holds, and the base moves sideways only as its drives can.

The limits: base speed, turn rate, accelerations, jerks, wheel speeds, arm
range, rate and acceleration, z range and speed, each from the samples by
finite differences that allow for the precision the schedule is written with.
"""

from __future__ import annotations

import numpy as np

from ..constants import CHECK_FLOOR, CHECK_SLACK, SIDEWAYS_SLACK
from ..motion.kinematics import Kinematics, drive_speeds, twist_columns
from ..motion.timing import Trajectory
from ..robot.identity import RobotId
from .report import CheckParams, Collector


def _rate(values, t):
    """Finite differences of ``values`` over sample times ``t``, and the time steps."""
    dt = np.diff(t)
    return np.diff(values) / np.where(dt > 0, dt, np.inf), dt


def check_limits(out: Collector, robot: RobotId, traj: Trajectory, params: CheckParams) -> None:
    """Invariant 3: every limit of the base, the wheels, the arm and the z axis, from the samples."""
    lim, kin = params.limits, params.kinematics
    eps = CHECK_SLACK
    t = traj.t
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    res = params.resolution

    def slack(column, order):
        """How much rounding a column to its written precision can add to its order-th finite difference."""
        return 2.0**order * res.get(column, 0.0) / dt**order

    def over(values, limit, unit, what, rows=None, allowance=0.0):
        values = np.abs(values)
        mask = values > limit * (1 + eps) + allowance + CHECK_FLOOR
        full, excess = np.zeros(len(t), dtype=bool), np.zeros(len(t))
        index = np.arange(len(values)) if rows is None else rows
        full[index] = mask
        excess[index] = values - limit
        out.add(3, robot, traj, full, excess, unit, what)

    over(np.hypot(traj.v, traj.v_side), lim.max_speed, "mm/s", "base speed above max_speed")
    over(traj.omega, lim.max_angular_speed, "rad/s", "turn rate above max_angular_speed")
    wheels = drive_speeds(kin.drives, traj.v, traj.v_side, traj.omega)
    over(np.abs(wheels).max(axis=0), lim.max_wheel_speed, "mm/s", "wheel speed above max_wheel_speed")
    rows = np.arange(len(t) - 1)
    (accel, _), (side_accel, _) = _rate(traj.v, t), _rate(traj.v_side, t)
    over(np.hypot(accel, side_accel), lim.max_accel, "mm/s^2", "base acceleration above max_accel", rows, slack("v", 1))
    angular_accel, _ = _rate(traj.omega, t)
    over(angular_accel, lim.max_angular_accel, "rad/s^2", "angular acceleration above max_angular_accel", rows,
         slack("omega", 1))
    arm_rate, _ = _rate(traj.phi, t)
    over(arm_rate, lim.max_arm_rate, "rad/s", "arm rate above max_arm_rate", rows, slack("phi", 1))
    z_rate, _ = _rate(traj.z, t)
    over(z_rate, lim.max_z_speed, "mm/s", "z speed above max_z_speed", rows, slack("z", 1))
    if len(t) > 2:
        mid = 0.5 * (t[1:] + t[:-1])
        rows2 = np.arange(1, len(t) - 1)
        jerk = np.hypot(_rate(accel, mid)[0], _rate(side_accel, mid)[0])
        over(jerk, lim.max_jerk, "mm/s^3", "base jerk above max_jerk", rows2, slack("v", 2))
        angular_jerk, _ = _rate(angular_accel, mid)
        over(angular_jerk, lim.max_angular_jerk, "rad/s^3", "angular jerk above max_angular_jerk", rows2, slack("omega", 2))
        arm_accel, _ = _rate(arm_rate, mid)
        over(arm_accel, lim.max_arm_accel, "rad/s^2", "arm acceleration above max_arm_accel", rows2, slack("phi", 2))
    low, high = kin.phi_min, kin.phi_max
    out.add(3, robot, traj, (traj.phi < low - eps) | (traj.phi > high + eps),
            np.maximum(low - traj.phi, traj.phi - high), "rad", "arm angle outside phi_min..phi_max")
    out.add(3, robot, traj, (traj.z < -eps) | (traj.z > params.z_travel + eps),
            np.maximum(-traj.z, traj.z - params.z_travel), "mm", "nozzle height outside the z travel")


def check_sideways(out: Collector, robot: RobotId, traj: Trajectory, kin: Kinematics) -> None:
    """Invariant 4: the base moves across its heading only as its drives can: not at all where none makes a
    sideways twist (a differential drive), else at the schedule's ``v_side``."""
    if len(traj.t) < 2:
        return
    step_x, step_y = np.diff(traj.x), np.diff(traj.y)
    heading = 0.5 * (traj.theta[1:] + traj.theta[:-1])
    dt = np.diff(traj.t)
    lateral = (-np.sin(heading) * step_x + np.cos(heading) * step_y) / np.where(dt > 0, dt, np.inf)
    if "v_side" in twist_columns(kin):
        lateral -= 0.5 * (traj.v_side[1:] + traj.v_side[:-1])
    mask = np.zeros(len(traj.t), dtype=bool)
    mask[:-1] = np.abs(lateral) > SIDEWAYS_SLACK
    excess = np.zeros(len(traj.t))
    excess[:-1] = np.abs(lateral)
    out.add(4, robot, traj, mask, excess, "mm/s", "base moving across its heading other than its drives make it")

