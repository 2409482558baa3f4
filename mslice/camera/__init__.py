"""The robot's eye: its camera's lens and mount, where it sees the floor, the true interaction matrix, and frames
drawn from the model."""

from .model import Camera, behind_body, camera_for, dots_in_view, on_floor, sees, visible_dots
from .render import render_frame

__all__ = ["Camera", "behind_body", "camera_for", "dots_in_view", "on_floor", "sees", "visible_dots", "render_frame"]
