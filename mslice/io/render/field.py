"""The picture of a learned interaction matrix (``mslice lbvs show``)."""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ...constants import SPAN_FLOOR
from ...lbvs.learn import truth_errors_at
from .preview import png

ARROWS = (17, 13)
"""Arrows across and down the image."""


def field_picture(model, fit: str | None, camera) -> bytes:
    """The two columns of ``L_e`` as arrows over the image (the flow of a unit of motion, scaled by the
    recording's typical motion per frame), and where ``camera`` is known, the error against its true matrix."""
    width, height = model.resolution
    u, v = np.meshgrid(np.linspace(0.5, ARROWS[0] - 0.5, ARROWS[0]) / ARROWS[0] * width,
                       np.linspace(0.5, ARROWS[1] - 0.5, ARROWS[1]) / ARROWS[1] * height)
    pixels = np.column_stack([u.ravel(), v.ravel()])
    learned = model.matrices(pixels, fit) * model.mlp.scales.w_scale[None, None, :]
    panels = 3 if camera is not None else 2
    figure = Figure(figsize=(5.2 * panels, 4.4), dpi=100)
    FigureCanvasAgg(figure)
    true = camera.interaction(pixels) * model.mlp.scales.w_scale[None, None, :] if camera is not None else None
    name = fit or model.default
    spacing = min(width / ARROWS[0], height / ARROWS[1])
    for column, title in ((0, "v: flow of the typical distance per frame"), (1, "omega: flow of the typical turn")):
        ax = figure.add_subplot(1, panels, column + 1)
        # One scale for the learned and the true arrows: the longest of either 0.9 of the spacing.
        lengths = np.linalg.norm(learned[:, :, column], axis=1)
        if true is not None:
            lengths = np.concatenate([lengths, np.linalg.norm(true[:, :, column], axis=1)])
        scale = max(float(np.nanmax(lengths, initial=0.0)), SPAN_FLOOR) / (0.9 * spacing)
        arrows = dict(angles="xy", scale_units="xy", scale=scale)
        ax.quiver(pixels[:, 0], pixels[:, 1], learned[:, 0, column], learned[:, 1, column], color="tab:blue",
                  label=f"learned ({name})", **arrows)
        if true is not None:
            ax.quiver(pixels[:, 0], pixels[:, 1], true[:, 0, column], true[:, 1, column], color="tab:red", alpha=0.5,
                      label="camera model", **arrows)
            ax.legend(loc="lower right", fontsize=7)
        _image_axes(ax, width, height, title)
    if camera is not None:
        ax = figure.add_subplot(1, panels, 3)
        grid, error, summary = truth_errors_at(model, camera, fit)
        shown = ax.scatter(grid[:, 0], grid[:, 1], c=100 * error, cmap="viridis", s=18, vmin=0.0)
        figure.colorbar(shown, ax=ax, label="relative error of L_e (%)")
        _image_axes(ax, width, height, f"error: median {100 * summary['median']:.2f} %, "
                                       f"90th percentile {100 * summary['p90']:.2f} %")
    figure.suptitle(f"L_e of {model.camera}", fontsize=10)
    figure.tight_layout()
    return png(figure)


def _image_axes(ax, width: int, height: int, title: str) -> None:
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.set_title(title, fontsize=9)
