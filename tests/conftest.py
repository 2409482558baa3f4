"""Canned shapes for the tests: polygons extruded into solids and written as mesh files."""

from __future__ import annotations

import html
import json
import math
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import shapely
import trimesh
from hypothesis import strategies as st
from shapely.geometry import Polygon, box

from mslice.slicing import place, repair
from mslice.profile import load_profile
from mslice.slicing import slice_solid

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

FAST = ["--set", "robot.sample_rate=10", "--set", "projector.frame_rate=5", "--set", "robot.max_angular_speed=0.5",
        "--set", "robot.max_angular_accel=1", "--set", "robot.max_angular_jerk=5"]
"""A quick plan: few rows, few frames, corners turned fast."""


BACK_CAMERA = {"camera.mount": [-100.0, 0.0, 205.0], "camera.mount_angles": [math.pi, 0.82, 0.0],
               "projector.pattern_offset": [-310.0, 0.0]}
"""Profile overrides for a camera at the back of the base looking backwards, at a pattern 230 to 350 mm behind it."""


PROGRESS = re.compile(r"^mslice: [a-z ]+( \(\d+\))?$")
"""A progress line on stderr (a stage's name, maybe with its count)."""




def extrude(shape, height: float) -> trimesh.Trimesh:
    """A prism of ``height`` over a polygon or each polygon of a multipolygon."""
    parts = [trimesh.creation.extrude_polygon(p, height) for p in getattr(shape, "geoms", [shape])]
    return trimesh.util.concatenate(parts) if len(parts) > 1 else parts[0]


def l_shape() -> Polygon:
    return Polygon([(0, 0), (60, 0), (60, 20), (20, 20), (20, 50), (0, 50)])


def square_with_hole_and_island() -> shapely.MultiPolygon:
    """A 100 mm square with a 60 mm square hole, and a 20 mm square island inside the hole."""
    frame = box(-50, -50, 50, 50).difference(box(-30, -30, 30, 30))
    return shapely.MultiPolygon([frame, box(-10, -10, 10, 10)])


def solid_of(mesh: trimesh.Trimesh, floor=None, z_travel: float = 1000.0):
    floor = floor or box(-5000, -5000, 5000, 5000)
    return place(repair(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)), floor=floor, z_travel=z_travel)


def layers_of(mesh: trimesh.Trimesh, layer_height=0.4, first_layer_height=0.4, tolerance=0.0):
    layers, _ = slice_solid(solid_of(mesh), layer_height=layer_height, first_layer_height=first_layer_height,
                            simplify_tolerance=tolerance)
    return layers


def write_mesh(path: Path, mesh: trimesh.Trimesh) -> Path:
    mesh.export(path)
    return path


def invoke(*args):
    """Run the command line in this process, every argument as text."""
    from click.testing import CliRunner

    from mslice.cli import main

    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture
def prototype():
    return load_profile("prototype")


@st.composite
def star_parts(draw, smallest: float, largest: float):
    """Random star-shaped parts, their corners between ``smallest`` and ``largest`` mm from the centre."""
    n = draw(st.integers(4, 9))
    gaps = np.array(draw(st.lists(st.floats(1.0, 3.0), min_size=n, max_size=n)))
    angles = 2 * math.pi * np.cumsum(gaps) / gaps.sum()
    radii = np.array(draw(st.lists(st.floats(smallest, largest), min_size=n, max_size=n)))
    return Polygon(np.round(np.column_stack([radii * np.cos(angles), radii * np.sin(angles)]), 3))


@pytest.fixture(scope="session")
def tiny_plan(tmp_path_factory):
    """A 60 mm x 40 mm box, two layers of one wall, planned for one robot: a job directory checked in a tenth of a
    second."""
    base = tmp_path_factory.mktemp("tiny")
    mesh = write_mesh(base / "tiny.stl", extrude(box(-30, -20, 30, 20), 0.8))
    job = base / "tiny.job"
    assert invoke("slice", mesh, "-o", job, "-q", "--walls", "1", "--no-previews").exit_code == 0
    result = invoke("split", job, "-q", "--no-previews", "--homes", "-330,0,0", *FAST)
    assert result.exit_code == 0, result.output
    assert invoke("check", job, "-q").exit_code == 0
    return job


@pytest.fixture(scope="session")
def two_robot_plan(tmp_path_factory):
    """A 200 mm x 120 mm box, one wall of two layers, planned for two robots that share each loop: a job directory
    made in two seconds. Tests that change it work on a copy."""
    base = tmp_path_factory.mktemp("two-robots")
    mesh = write_mesh(base / "box.stl", extrude(box(-100, -60, 100, 60), 0.8))
    job = base / "box.job"
    assert invoke("slice", mesh, "-o", job, "-q", "--walls", "1", "--no-previews", *FAST).exit_code == 0
    result = invoke("split", job, "-q", "--no-previews", "-n", 2)
    assert result.exit_code == 0, result.output
    return job


def chromium():
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found is None:
        if os.environ.get("MSLICE_REQUIRE_BROWSER"):
            pytest.fail("Chromium is not installed (apt-get install chromium)")
        pytest.skip("Chromium is not installed (apt-get install chromium)")
    return found


def probe_page(page, query: str) -> dict:
    """Open ``page`` in headless Chromium with ``query`` and read what the page says it drew."""
    result = subprocess.run([chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--dump-dom",
                             "--virtual-time-budget=20000", f"file://{page}?{query}"],
                            capture_output=True, text=True, timeout=120)
    found = re.search(r'<pre id="probe">(.*?)</pre>', result.stdout, re.S)
    assert found, result.stderr[-2000:]
    return json.loads(html.unescape(found.group(1)))
