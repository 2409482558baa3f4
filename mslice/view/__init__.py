"""Replaying a plan: what `mslice view` draws, thinned from the schedules for display."""

from .replay import Replay, RobotReplay, kept_rows, motion_runs, replay

__all__ = ["Replay", "RobotReplay", "kept_rows", "motion_runs", "replay"]
