"""Replaying a plan: what `mslice view` draws, thinned from the schedules for display."""

from .replay import (Replay, RobotReplay, SimulatedReplay, kept_rows, motion_runs, replay, simulated_replay,
                     thinned_rows)

__all__ = ["Replay", "RobotReplay", "SimulatedReplay", "kept_rows", "motion_runs", "replay", "simulated_replay",
           "thinned_rows"]
