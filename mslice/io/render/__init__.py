"""Rendering: pictures (preview: the slice and plan; field: a learned interaction matrix; simulation: what a
simulation predicts), the projector's video (encoded by ffmpeg) and the replay page."""
