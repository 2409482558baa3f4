"""The robot: kinematics and shapes."""
