"""A floor survey: the measured floor positions of projector pixels, the CSV a person writes for
``mslice projector fit --points`` (docs/projector.md), read with the care of mslice's own files."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .schedules import csv_finite, csv_numbers, csv_rows, first_bad

SURVEY_NAMES = ("x", "y", "u", "v")
"""The survey's columns: a floor point (mm) and the pixel the projector lit there (px)."""


def read_survey(path: Path, resolution: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The survey's floor points (n, 2, mm) and pixels (n, 2, px): the header exactly ``x,y,u,v``, every value a
    finite number, every pixel inside the ``resolution`` image; lines may end in LF or CR LF (a person writes it,
    often with a spreadsheet). A refusal names the file and the line."""
    rows = csv_rows(path, SURVEY_NAMES, "floor survey", crlf=True)
    numbers = csv_numbers(path, rows, SURVEY_NAMES, len(SURVEY_NAMES))
    csv_finite(path, numbers, SURVEY_NAMES)
    width, height = resolution
    u, v = numbers[:, 2], numbers[:, 3]
    first_bad(path, (u < 0) | (u > width) | (v < 0) | (v > height),
              lambda i: f"pixel ({u[i]:g}, {v[i]:g}) is outside the {width} x {height} image")
    return numbers[:, :2].copy(), numbers[:, 2:].copy()
