"""Replaying a plan: what `mslice view` draws, thinned from the schedules for display."""

from .replay import MOTIONS, Replay, RobotReplay, kept_rows, motion_runs, replay

__all__ = ["MOTIONS", "Replay", "RobotReplay", "kept_rows", "motion_runs", "replay"]
