"""Compile: sliced walls into a checked plan for one or several robots, and the pattern tracks of a plan.

homes (where robots start, what is refused first), times (loop time profiles,
the single-robot reference, the least work), placement (where the pattern is
drawn) -> compile (partition, moves, schedule, samples, check); patterns (a
stored plan's pattern tracks, checked).
"""

from .compile import Plan, RobotPlan, compile_plan, motion_settings
from .homes import home_pose, part_outline
from .patterns import Patterns, plan_patterns
from .placement import placements
from .times import least_work

__all__ = ["Plan", "RobotPlan", "compile_plan", "motion_settings", "home_pose", "part_outline", "Patterns",
           "plan_patterns", "placements", "least_work"]
