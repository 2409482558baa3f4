"""The ceiling projector: the floor-to-pixel homography, every robot's servo pattern on the shared clock, the
calibration pattern, and the frames of the video the projector plays (encoded by :mod:`mslice.io.render.video`)."""

from .calibration import CalibrationPattern, calibration_pattern, render_dots
from .frames import contact_sheet
from .homography import Homography, fit_homography, homography_for
from .pattern import (PatternParams, Track, base_pose_at, dot_layout, dots_on_floor, pattern_params, pattern_pose,
                      pattern_track, robot_colours)

__all__ = ["CalibrationPattern", "calibration_pattern", "render_dots", "Homography", "fit_homography",
           "homography_for", "PatternParams", "Track", "base_pose_at", "dot_layout", "dots_on_floor", "pattern_params",
           "pattern_pose", "pattern_track", "robot_colours", "contact_sheet"]
