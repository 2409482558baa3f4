"""The projector: homography, servo patterns, video."""
