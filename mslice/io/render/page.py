"""The replay page of `mslice view`: one self-contained HTML file, its script and data inside it.

The page (``view_page.html`` and ``view_page.js`` beside this module) draws
on plain canvases; the data are the replay's arrays as base64 typed arrays
(little-endian) and its numbers as JSON, so that the page needs no server
and no network.
"""

from __future__ import annotations

import base64
import json
from importlib import resources
from typing import Sequence

import numpy as np

from ...motion.move import MoveKind
from ...projector.pattern import GLIDE, Stretch
from ...view import Replay, SimulatedReplay


def _packed(values: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(values, dtype=np.dtype(dtype).newbyteorder("<")).tobytes()).decode()


ROBOT_ARRAYS = (("t", "f8"), ("x", "f4"), ("y", "f4"), ("theta", "f4"), ("phi", "f4"), ("nozzle_x", "f4"),
                ("nozzle_y", "f4"), ("z", "f4"), ("feed", "f4"), ("speed", "f4"), ("layer", "i4"), ("motion", "u1"),
                ("extruding", "u1"))
"""Each robot's arrays and the typed array each is packed as (f8: Float64Array, f4: Float32Array, ...)."""


SIM_ARRAYS = (("t", "f8"), ("x", "f4"), ("y", "f4"), ("theta", "f4"), ("nozzle_x", "f4"), ("nozzle_y", "f4"),
              ("deviation", "f4"), ("extruding", "u1"), ("layer", "i4"))
"""A simulated run's arrays, as ROBOT_ARRAYS."""


def view_data(replay: Replay, title: str, colours, waits, junctions, check: dict,
              simulated: Sequence[SimulatedReplay] = (), simulation: dict | None = None,
              hand_overs: Sequence[dict] = (), pattern_offset: Sequence[float] = (0.0, 0.0),
              stretches: Sequence[Sequence[Stretch]] = ()) -> dict:
    """What the page reads: the replay's arrays packed, and the plan's waits, junctions and checker summary; where
    the job was simulated, each robot's simulated run and the simulation's summary; and, with several projectors,
    every hand-over of a pattern from one to another (job.json's ``pattern.hand_overs``)."""
    robots = []
    for k, (robot, colour) in enumerate(zip(replay.robots, colours)):
        packed = {name: {"type": dtype, "data": _packed(getattr(robot, name), dtype)} for name, dtype in ROBOT_ARRAYS}
        packed["runs"] = {"type": "f8", "data": _packed(robot.runs.ravel(), "f8")}
        entry = {"robot": robot.robot.number, "colour": "#%02x%02x%02x" % tuple(colour), "arrays": packed,
                 "stretches": [[s.start, s.end, *s.offset] for s in (stretches[k] if k < len(stretches) else ())]}
        if k < len(simulated):
            entry["sim"] = {name: {"type": dtype, "data": _packed(getattr(simulated[k], name), dtype)}
                            for name, dtype in SIM_ARRAYS}
        robots.append(entry)
    return {
        "format": "mslice.view", "version": 1, "title": title, "makespan": replay.makespan,
        "motions": [kind.label for kind in MoveKind], "safety": replay.safety, "base_radius": replay.base_radius, "reach": replay.reach,
        "arm_width": replay.arm_width, "pivot": list(replay.pivot), "dots": replay.dots.round(3).tolist(),
        "dot_size": replay.dot_size, "floor": replay.floor.round(3).tolist(),
        "pattern_offset": [float(v) for v in pattern_offset], "glide": GLIDE,
        "gap_t": {"type": "f8", "data": _packed(replay.gap_t, "f8")},
        "gaps": [{"pair": [r.number for r in pair], "data": {"type": "f4", "data": _packed(np.minimum(gap, 1e6), "f4")}}
                 for pair, gap in replay.gaps.items()],
        "robots": robots, "waits": waits, "junctions": junctions, "check": check, "simulation": simulation,
        "hand_overs": [{key: h[key] for key in ("robot", "t", "from", "to", "extruding")} for h in hand_overs],
    }


def view_page(data: dict) -> bytes:
    """The HTML page with ``data`` inside it."""
    folder = resources.files(__package__)
    page = (folder / "view_page.html").read_text(encoding="utf-8")
    script = (folder / "view_page.js").read_text(encoding="utf-8")
    text = json.dumps(data, separators=(",", ":"), sort_keys=True).replace("</", "<\\/")
    return (page.replace("/*SCRIPT*/", script.replace("</", "<\\/")).replace("/*DATA*/", text)).encode("utf-8")
