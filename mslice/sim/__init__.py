"""Closed-loop simulation of a plan: the robot's controller, the world it prints in, and what it predicts."""

from .control import Controller, Tracker, control_settings, flow_table
from .run import SimRun, simulate_robot
from .simulate import Simulation, simulate_plan

__all__ = ["Controller", "Tracker", "control_settings", "flow_table", "SimRun", "simulate_robot", "Simulation",
           "simulate_plan"]
