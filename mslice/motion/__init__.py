"""One robot's motion: from the paths it prints to timed moves on the shared clock.

move (what every move answers) <- moves (the primitives) <- lines, arcs, corners (pieces of a
path) <- loops (a whole path, and reaching it); travel (between paths, through
free floor); edgepass (edges printed over several layers); footprint (the
floor printed so far); timing (jerk-limited speed planning and sampling).
"""

from .edgepass import PassLayer, edge_pass_moves, pass_groups
from .footprint import Footprint, material_outline
from .loops import EXIT_TURN, loop_moves, reach_and_print
from .move import Move, MoveKind, Pose, entry_pose, pose_after, pose_at
from .moves import ArcAround, ArmTurn, Drive, Lift, Pivot, PrintArc, PrintLine, Wait
from .path import Path, PrintSettingsForMotion, whole
from .timing import (Limits, TimedMoves, Trajectory, plan_profile, profile_key, rest_to_rest, sample, state_at, time_all,
                     time_moves)
from .travel import free_path, park_moves, travel_moves

__all__ = ["PassLayer", "edge_pass_moves", "pass_groups", "Footprint", "material_outline", "EXIT_TURN", "loop_moves",
           "reach_and_print", "ArcAround", "ArmTurn", "Drive", "Lift", "Move", "MoveKind", "Pivot", "Pose", "PrintArc",
           "PrintLine", "Wait", "entry_pose", "pose_after", "pose_at", "Path", "PrintSettingsForMotion", "whole",
           "Limits", "TimedMoves", "Trajectory", "plan_profile", "profile_key", "rest_to_rest", "sample", "state_at", "time_all", "time_moves",
           "free_path", "park_moves", "travel_moves"]
