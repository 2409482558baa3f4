"""`mslice slice` and `mslice profiles` end to end: files, numbers, refusals, determinism."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner
from shapely.geometry import LinearRing

from mslice.slicing import bead_area
from mslice.cli import main
from mslice.io import read_walls

from conftest import EXAMPLES

ROOT = EXAMPLES.parent


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def sword_job(tmp_path_factory):
    out = tmp_path_factory.mktemp("sword") / "sword.job"
    result = run("slice", EXAMPLES / "sword.stl", "-o", out, "-q")
    assert result.exit_code == 0, result.output
    return out


def test_sword_job_directory(sword_job):
    assert sorted(os.listdir(sword_job)) == ["job.json", "preview_angle.png", "preview_layer.png", "preview_top.png", "walls.gcode", "walls.json"]
    job = json.loads((sword_job / "job.json").read_text())
    assert job["format"] == "mslice.job" and job["version"] == 2
    assert job["source"]["file"] == "sword.stl"
    assert len(job["source"]["sha256"]) == 64
    assert job["layer_count"] == 50
    assert job["part"]["bounds"] == [[-400.0, -150.0, 0.0], [400.0, 150.0, 20.0]]
    assert job["profile"]["print"]["bead_width"] == 1.0
    # One 2 mm wall: wall 0 along the outside and along the hole, each half a bead in.
    first = job["layers"][0]
    assert first["loops"] == 2 and first["islands"] == 1
    walls, bead = read_walls(sword_job / "walls.json")
    outer = next(l for l in walls[0].loops if not l.hole)
    inner = next(l for l in walls[0].loops if l.hole)
    assert LinearRing(outer.points).is_ccw and not LinearRing(inner.points).is_ccw
    assert first["wall_length"] == pytest.approx(outer.length + inner.length, abs=1e-3)
    volume = sum(lw.length * bead_area(1.0, lw.layer.height) for lw in walls)
    assert job["totals"]["volume"] == pytest.approx(volume, rel=1e-6)
    assert job["totals"]["filament_length"] == pytest.approx(volume / (math.pi * 1.75**2 / 4), rel=1e-6)
    assert job["totals"]["mass"] == pytest.approx(volume * 1.24e-3, rel=1e-5)
    # Two beads fill the 2 mm wall of the model, less the rounded sides of each bead.
    rounded = bead_area(1.0, 0.4) / (1.0 * 0.4)
    assert job["totals"]["volume"] == pytest.approx(job["part"]["volume"] * rounded, rel=0.01)
    assert job["warnings"] == []
    assert np.array(job["placement"]) == pytest.approx(np.eye(4))


def parse_gcode(text: str):
    layers, extruded, moves = [], 0.0, []
    z = None
    for line in text.splitlines():
        if line.startswith(";LAYER:"):
            layers.append(int(line[7:]))
        m = re.match(r"G1 Z([-\d.]+)", line)
        if m:
            z = float(m.group(1))
        m = re.match(r"G1 X([-\d.]+) Y([-\d.]+) E([-\d.]+)", line)
        if m:
            extruded += float(m.group(3))
            moves.append((float(m.group(1)), float(m.group(2)), z))
    return layers, extruded, np.array(moves)


def test_walls_gcode_reads_back(sword_job):
    text = (sword_job / "walls.gcode").read_text()
    job = json.loads((sword_job / "job.json").read_text())
    layers, extruded, moves = parse_gcode(text)
    assert layers == list(range(50))
    assert extruded == pytest.approx(job["totals"]["filament_length"], rel=1e-5)
    assert moves[:, 2].min() == pytest.approx(0.4) and moves[:, 2].max() == pytest.approx(20.0)
    assert np.abs(moves[:, 0]).max() < 400 and np.abs(moves[:, 1]).max() < 150
    header = text[:2000]
    assert re.search(r"; estimated printing time \(normal mode\) = \d+h \d+m \d+s", header)
    seconds = int(re.search(r";TIME:(\d+)", header).group(1))
    # At least the wall length at print speed, plus the first layer at half speed.
    least = job["totals"]["wall_length"] / 20.0 + job["layers"][0]["wall_length"] / 20.0
    assert least <= seconds <= 1.3 * least
    assert job["totals"]["gantry_time_estimate"] == pytest.approx(seconds, abs=1)


def test_two_runs_give_identical_bytes(sword_job, tmp_path):
    again = tmp_path / "sword.job"
    assert run("slice", EXAMPLES / "sword.stl", "-o", again, "-q").exit_code == 0
    for name in os.listdir(sword_job):
        assert (sword_job / name).read_bytes() == (again / name).read_bytes(), name


def test_any_number_of_workers_gives_the_same_bytes(tmp_path):
    """Layers sliced and walled on one worker or on two (in pieces of consecutive layers): the same files, for a
    curved part of several islands and holes where every number counts, and the walls still within the part."""
    rings = trimesh.creation.torus(major_radius=60, minor_radius=20, major_sections=90, minor_sections=40)
    twin = rings.copy()
    twin.apply_translation([200, 0, 0])
    model = tmp_path / "rings.stl"
    trimesh.util.concatenate([rings, twin]).export(model)
    outputs = []
    for jobs in (1, 2):
        out = tmp_path / f"rings-{jobs}.job"
        result = run("slice", model, "-o", out, "-q", "--no-previews", "--jobs", jobs, "--seam", "nearest")
        assert result.exit_code == 0, result.output
        outputs.append({name: (out / name).read_bytes() for name in os.listdir(out)})
    assert outputs[0].keys() == outputs[1].keys() == {"job.json", "walls.json", "walls.gcode"}
    for name in outputs[0]:
        assert outputs[0][name] == outputs[1][name], name
    walls, _ = read_walls(tmp_path / "rings-2.job" / "walls.json")
    middle = walls[len(walls) // 2]
    assert len(walls) == 100
    assert len({loop.island for loop in middle.loops}) == 2
    assert sum(loop.hole for loop in middle.loops) == 4  # two walls round each ring's hole


def test_previews_drawn_on_workers_are_the_pictures_drawn_here(tmp_path):
    """The G-code, walls.json and the three previews are made side by side on workers: the same bytes as on one."""
    outputs = []
    for jobs in (1, 2):
        out = tmp_path / f"cuboid-{jobs}.job"
        result = run("slice", EXAMPLES / "cuboid.stl", "-o", out, "-q", "--jobs", jobs)
        assert result.exit_code == 0, result.output
        outputs.append({name: (out / name).read_bytes() for name in os.listdir(out)})
    assert outputs[0].keys() == {"job.json", "walls.json", "walls.gcode", "preview_top.png", "preview_angle.png",
                                 "preview_layer.png"}
    assert outputs[0] == outputs[1]
    assert all(outputs[0][name].startswith(b"\x89PNG") for name in outputs[0] if name.endswith(".png"))


def test_overrides_reach_the_walls(tmp_path):
    out = tmp_path / "c.job"
    result = run("slice", EXAMPLES / "cuboid.stl", "-o", out, "-q", "--layer-height", "0.3", "--first-layer-height", "0.5",
                 "--bead-width", "0.5", "--walls", "3", "--seam", "rear", "--no-previews")
    assert result.exit_code == 0, result.output
    job = json.loads((out / "job.json").read_text())
    assert sorted(os.listdir(out)) == ["job.json", "walls.gcode", "walls.json"]
    # 30 mm: first layer 0.5, then 0.3 mm layers whose middle is inside the part.
    assert job["layer_count"] == 1 + math.floor((30 - 0.5) / 0.3 + 0.5)
    assert job["layers"][1]["height"] == 0.3
    walls, _ = read_walls(out / "walls.json")
    # A 2 mm wall holds four 0.5 mm beads: two walls from each side; the third finds no room.
    assert len(walls[0].loops) == 4
    assert sorted((l.wall, l.hole) for l in walls[0].loops) == [(0, False), (0, True), (1, False), (1, True)]


def test_placement_options(tmp_path):
    out = tmp_path / "moved.job"
    result = run("slice", EXAMPLES / "cuboid.stl", "-o", out, "-q", "--at", "300,-200", "--rotate", "90", "--scale", "2", "--no-previews")
    assert result.exit_code == 0, result.output
    job = json.loads((out / "job.json").read_text())
    assert job["part"]["bounds"] == [[240.0, -300.0, 0.0], [360.0, -100.0, 60.0]]
    matrix = np.array(job["placement"])
    assert matrix[:3, :3] == pytest.approx(np.array([[0, -2, 0], [2, 0, 0], [0, 0, 2]]), abs=1e-12)
    assert matrix @ [50, 30, 0, 1] == pytest.approx([240, -100, 0, 1])


def test_thin_features_warn_with_layer_and_position(tmp_path):
    fin = trimesh.creation.box((10, 0.6, 2))
    fin.apply_translation([25, 0, 0])
    model = trimesh.boolean.union([trimesh.creation.box((40, 40, 2)), fin], engine="manifold")
    model.export(tmp_path / "fin.stl")
    result = run("slice", tmp_path / "fin.stl", "-o", tmp_path / "fin.job", "--no-previews")
    assert result.exit_code == 0
    # The part is centred on the floor: x from -25 to 25, the fin from 15 to 25.
    assert re.search(r"warning: layer 0 at \(2\d\.\d, 0\.0\) mm: a feature about 0.60 mm wide", result.stderr)
    job = json.loads((tmp_path / "fin.job" / "job.json").read_text())
    assert job["layer_count"] == 5
    assert len(job["warnings"]) == 5
    assert [w["layer"] for w in job["warnings"]] == [0, 1, 2, 3, 4]
    assert all(15 <= w["x"] <= 25 and w["y"] == 0.0 for w in job["warnings"])


BAD_INPUTS = {
    "empty.stl": (b"", "the file is empty"),
    "unknown.xyz": (b"1 2 3", "unknown mesh format '.xyz'"),
    "garbage.obj": (b"not a mesh\n", "holds no triangles"),
}


def binary_stl_variants(tmp_path):
    data = (EXAMPLES / "cuboid.stl").read_bytes()
    lying = bytearray(data)
    struct.pack_into("<I", lying, 80, 999)
    nan = bytearray(data)
    struct.pack_into("<f", nan, 84 + 12, float("nan"))
    files = {"truncated.stl": (data[:-7], "truncated or corrupt"), "lying.stl": (bytes(lying), "header says 999 triangles"),
             "nan.stl": (bytes(nan), "NaN or infinite coordinates")}
    box = trimesh.creation.box((10, 10, 10))
    # Two opposite sides and nothing else: no layer's cut closes (a box open only at the top slices as its walls).
    sides = np.abs(box.face_normals[:, 0]) > 0.9
    open_box = trimesh.Trimesh(box.vertices, box.faces[sides], process=False)
    files["open.stl"] = (open_box.export(file_type="stl"), "no layer of the mesh holds a closed outline")
    flat = trimesh.Trimesh([[0, 0, 0], [10, 0, 0], [0, 10, 0], [3, 3, 0]], [[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]], process=False)
    files["flat.stl"] = (flat.export(file_type="stl"), "encloses no volume")
    return files


def test_bad_inputs_fail_cleanly(tmp_path):
    cases = dict(BAD_INPUTS) | binary_stl_variants(tmp_path)
    for name, (content, message) in cases.items():
        work = tmp_path / name.replace(".", "_")
        work.mkdir()
        (work / name).write_bytes(content)
        result = CliRunner().invoke(main, ["slice", str(work / name), "-q"])
        assert result.exit_code == 1, name
        assert result.exception is None or isinstance(result.exception, SystemExit), name
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1, (name, lines)
        assert lines[0].startswith(f"mslice: error: {work / name}: ") and message in lines[0], (name, lines[0])
        assert sorted(os.listdir(work)) == [name], name


def test_missing_file_and_oversized_part(tmp_path):
    result = CliRunner().invoke(main, ["slice", str(tmp_path / "none.stl")])
    assert result.exit_code == 1 and "none.stl: no such file" in result.stderr
    result = CliRunner().invoke(main, ["slice", str(EXAMPLES / "sword.stl"), "--scale", "4", "-o", str(tmp_path / "big.job")])
    assert result.exit_code == 1
    assert "3200.0 x 1200.0 mm, larger than the projected floor (2440.0 x 1820.0 mm) by 760.0 mm" in result.stderr
    result = CliRunner().invoke(main, ["slice", str(EXAMPLES / "cuboid.stl"), "--rotate", "90,0,0", "--scale", "3", "-o", str(tmp_path / "tall.job")])
    assert result.exit_code == 1 and "180.0 mm tall, 30.0 mm more than the z travel of 150 mm" in result.stderr
    assert os.listdir(tmp_path) == []


def test_bad_profile_values_fail_before_anything_is_written(tmp_path):
    result = CliRunner().invoke(main, ["slice", str(EXAMPLES / "cuboid.stl"), "-o", str(tmp_path / "x.job"), "--set", "print.walls=0"])
    assert result.exit_code == 1
    assert result.stderr.strip() == "mslice: error: command line: [print] walls: 0 is below the least allowed, 1"
    profile = tmp_path / "p.toml"
    profile.write_text("[robot]\nmax_speed = 'fast'\n")
    result = CliRunner().invoke(main, ["slice", str(EXAMPLES / "cuboid.stl"), "-p", str(profile), "-o", str(tmp_path / "x.job")])
    assert result.exit_code == 1
    assert f"{profile}: [robot] max_speed: expected a finite number in mm/s, got 'fast'" in result.stderr
    assert sorted(os.listdir(tmp_path)) == ["p.toml"]


def test_refuses_to_replace_a_directory_that_is_not_a_job(tmp_path):
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.tex").write_text("keep me")
    result = CliRunner().invoke(main, ["slice", str(EXAMPLES / "cuboid.stl"), "-o", str(precious), "-q"])
    assert result.exit_code == 1 and "is not an mslice job directory" in result.stderr
    assert (precious / "thesis.tex").read_text() == "keep me"
    assert sorted(os.listdir(tmp_path)) == ["precious"]


def test_replaces_an_earlier_job(tmp_path):
    out = tmp_path / "c.job"
    assert run("slice", EXAMPLES / "cuboid.stl", "-o", out, "-q").exit_code == 0
    assert run("slice", EXAMPLES / "cuboid.stl", "-o", out, "-q", "--no-previews").exit_code == 0
    assert sorted(os.listdir(out)) == ["job.json", "walls.gcode", "walls.json"]
    assert sorted(os.listdir(tmp_path)) == ["c.job"]


def test_progress_on_stderr_and_quiet(tmp_path):
    loud = CliRunner().invoke(main, ["slice", str(EXAMPLES / "cuboid.stl"), "-o", str(tmp_path / "a.job"), "--no-previews"])
    assert "mslice: slicing (75)" in loud.stderr and "wrote" in loud.stderr
    assert loud.stdout == ""
    quiet = CliRunner().invoke(main, ["slice", str(EXAMPLES / "cuboid.stl"), "-o", str(tmp_path / "b.job"), "-q"])
    assert quiet.stderr == "" and quiet.stdout == ""


def test_profiles_commands():
    listing = run("profiles")
    assert listing.exit_code == 0
    assert re.search(r"^prototype\s+Reference prototype", listing.stdout, re.M)
    shown = run("profiles", "show", "fine", "--set", "print.walls=3")
    assert "bead_width = 0.45  # mm" in shown.stdout
    assert "walls = 3" in shown.stdout
    assert "max_angular_speed = 0.05  # rad/s" in shown.stdout
    missing = CliRunner().invoke(main, ["profiles", "show", "nope"])
    assert missing.exit_code == 1 and "nope: no such profile" in missing.stderr


def test_quick_start_in_a_real_process(tmp_path):
    """The README's first command, run as a person would: the console script on the bundled sword."""
    examples = tmp_path / "examples"
    examples.mkdir()
    shutil.copy(EXAMPLES / "sword.stl", examples / "sword.stl")
    script = Path(sys.executable).with_name("mslice")
    command = [str(script)] if script.exists() else [sys.executable, "-m", "mslice"]
    done = subprocess.run(command + ["slice", "examples/sword.stl"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "wrote examples/sword.job: 50 layers" in done.stderr
    assert (examples / "sword.job" / "walls.gcode").stat().st_size > 10_000


@pytest.fixture(scope="module")
def cuboid_plan(tmp_path_factory):
    out = tmp_path_factory.mktemp("cuboid") / "cuboid.job"
    assert run("slice", EXAMPLES / "cuboid.stl", "-o", out, "-q", "--layer-height", "1.0", "--first-layer-height", "1.0").exit_code == 0
    result = run("split", out, "--robots", "1", "-q")
    assert result.exit_code == 0, result.output
    return out


def test_split_writes_a_checked_plan(cuboid_plan):
    job = json.loads((cuboid_plan / "job.json").read_text())
    names = set(os.listdir(cuboid_plan))
    assert {"robot1.schedule.csv", "robot1.gcode", "robot1_layer.png", "robot1_timeline.png", "walls.json"} <= names
    assert job["plan"]["check"]["ok"] is True
    robot = job["robots"][0]
    # Two loops a layer (outside and hole), each arcing round its corners from outside, no pivots: three arcs a
    # loop, since the aligned seam sits on the fourth corner, where the loop starts and ends.
    assert job["layer_count"] == 30
    assert robot["arcs"] == 2 * 3 * 30 and robot["pivots"] == 0 and robot["overprints"] == 0
    assert robot["print_time"] == job["plan"]["makespan"] > 0
    # The outer loop runs half a bead inside the 100 x 60 outline, the hole loop half a bead outside the 96 x 56 hole.
    assert robot["print_length"] == pytest.approx(30 * (2 * (99 + 59) + 2 * (97 + 57)), rel=1e-9)
    for key in ("base_radius", "clearance", "arm_reach", "arm_pivot", "max_speed", "max_angular_speed", "max_accel",
                "phi_min", "phi_max"):
        assert key in job["profile"]["robot"]
    header = (cuboid_plan / "robot1.schedule.csv").read_text().splitlines()[0]
    assert header == "t,x,y,theta,v,omega,phi,z,nozzle_x,nozzle_y,feed,extruding,layer,motion"
    rows = (cuboid_plan / "robot1.schedule.csv").read_text().splitlines()[1:]
    assert len(rows) == robot["samples"]
    assert float(rows[1].split(",")[0]) == pytest.approx(1 / 50)
    gcode = (cuboid_plan / "robot1.gcode").read_text()
    assert ";BASE T=" in gcode and "M=arc" in gcode


def test_check_passes_on_disk_and_catches_tampering(cuboid_plan, tmp_path):
    result = run("check", cuboid_plan)
    assert result.exit_code == 0 and "all invariants hold" in result.stdout
    tampered = tmp_path / "tampered.job"
    shutil.copytree(cuboid_plan, tampered)
    path = tampered / "robot1.schedule.csv"
    lines = path.read_text().splitlines()
    fields = lines[len(lines) // 2].split(",")
    fields[4] = "99.0"  # base speed far above 25 mm/s
    lines[len(lines) // 2] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")
    result = CliRunner().invoke(main, ["check", str(tampered)])
    assert result.exit_code == 1
    assert "invariant 3 (limits) fails for robot 1" in result.stdout
    assert "failing samples" in result.stderr


def test_edge_passes_on_disk_are_checked_against_their_declared_gaps(cuboid_plan, tmp_path):
    job_dir = tmp_path / "edges.job"
    shutil.copytree(cuboid_plan, job_dir)
    result = run("split", job_dir, "--robots", "1", "-q", "--set", "print.edge_passes=3")
    assert result.exit_code == 0, result.output
    job = json.loads((job_dir / "job.json").read_text())
    single = json.loads((cuboid_plan / "job.json").read_text())
    # 30 layers in ten groups of three: corners turned once a group, the print well under half as long.
    assert job["robots"][0]["arcs"] == single["robots"][0]["arcs"] // 3
    assert job["plan"]["makespan"] < 0.5 * single["plan"]["makespan"]
    # Two loops of four joints, 0.75 bead each, on the two upper layers of every group.
    gaps = job["plan"]["edge_pass_gaps"]
    assert [g["layer"] for g in gaps] == [k for k in range(30) if k % 3]
    assert [g["left_out"] for g in gaps] == pytest.approx([2 * 4 * 0.75] * 20)
    assert run("check", job_dir).exit_code == 0
    # The pattern stage checks the plan with the same declared gaps.
    result = run("pattern", job_dir, "--no-video", "-q")
    assert result.exit_code == 0, result.output
    assert (job_dir / "pattern_contact.png").is_file()
    job = json.loads((job_dir / "job.json").read_text())
    # Undeclared gaps are missing material: invariant 5 fails on disk.
    job["plan"]["edge_pass_gaps"] = []
    (job_dir / "job.json").write_text(json.dumps(job))
    result = CliRunner().invoke(main, ["check", str(job_dir)])
    assert result.exit_code == 1 and "invariant 5 (feed proportional to nozzle speed)" in result.stdout


def test_edge_passes_refused_on_the_command_line_change_nothing(cuboid_plan):
    before = {name: (cuboid_plan / name).read_bytes() for name in os.listdir(cuboid_plan)}
    result = CliRunner().invoke(main, ["split", str(cuboid_plan), "--set", "print.edge_passes=2"])
    assert result.exit_code == 1
    # Refused where the profile is resolved, naming where the value came from.
    assert result.stderr.strip().splitlines() == [
        f"mslice: error: {cuboid_plan / 'job.json'} with command-line overrides: [print] edge_passes = 2: must be odd, "
        "so that an edge's last pass ends where the next edge starts"]
    assert {name: (cuboid_plan / name).read_bytes() for name in os.listdir(cuboid_plan)} == before


def test_split_refuses_bad_requests(cuboid_plan, tmp_path):
    result = CliRunner().invoke(main, ["split", str(cuboid_plan), "--robots", "0"])
    assert result.exit_code == 1 and "--robots must be at least 1" in result.stderr
    result = CliRunner().invoke(main, ["split", str(cuboid_plan), "--set", "print.bead_width=1.0"])
    assert result.exit_code == 1 and "shaped the walls; slice again" in result.stderr
    result = CliRunner().invoke(main, ["split", str(tmp_path)])
    assert result.exit_code == 1 and "not a job directory" in result.stderr
    # An arm too short for the corners of a part that needs pivots: refused, nothing changed.
    before = {name: (cuboid_plan / name).read_bytes() for name in os.listdir(cuboid_plan)}
    result = CliRunner().invoke(main, ["split", str(cuboid_plan), "--set", "robot.arm_reach=100", "--set", "robot.base_radius=60",
                                       "--set", "robot.clearance=50"])
    assert result.exit_code == 1
    assert {name: (cuboid_plan / name).read_bytes() for name in os.listdir(cuboid_plan)} == before


def test_split_refuses_damaged_job_files(tmp_path):
    out = tmp_path / "c.job"
    assert run("slice", EXAMPLES / "cuboid.stl", "-o", out, "-q", "--no-previews").exit_code == 0
    job = json.loads((out / "job.json").read_text())
    (out / "job.json").write_text(json.dumps(dict(job, version=99)))
    result = CliRunner().invoke(main, ["split", str(out)])
    assert result.exit_code == 1 and "job format version 99, this mslice reads 2" in result.stderr
    (out / "job.json").write_text(json.dumps(job))
    (out / "walls.json").write_text("{not json")
    result = CliRunner().invoke(main, ["split", str(out)])
    assert result.exit_code == 1 and "walls.json: changed since the model was sliced" in result.stderr
    result = CliRunner().invoke(main, ["check", str(out)])
    assert result.exit_code == 1


def test_pattern_video_and_contact_sheet(tmp_path):
    import imageio_ffmpeg
    import shapely

    ring = shapely.geometry.box(-50, -30, 50, 30).difference(shapely.geometry.box(-48, -28, 48, 28))
    trimesh.creation.extrude_polygon(ring, 0.4).export(tmp_path / "flat.stl")
    out = tmp_path / "flat.job"
    assert run("slice", tmp_path / "flat.stl", "-o", out, "-q", "--no-previews").exit_code == 0
    assert run("split", out, "-q", "--no-previews", "--set", "projector.frame_rate=2").exit_code == 0
    result = run("pattern", out, "-q")
    assert result.exit_code == 0, result.output
    job = json.loads((out / "job.json").read_text())
    frames = job["pattern"]["frames"]
    assert frames == math.floor(job["plan"]["makespan"] * 2 + 1e-9) + 1
    reader = imageio_ffmpeg.read_frames(str(out / "pattern.mp4"))
    meta = reader.__next__()
    assert tuple(meta["size"]) == (800, 600) and meta["fps"] == pytest.approx(2.0)
    decoded = [np.frombuffer(f, dtype=np.uint8).reshape(600, 800, 3) for f in reader]
    assert len(decoded) == frames
    # The start marker: frame 0 is lit white, the others black but for the dots.
    assert decoded[0].mean() > 200 and decoded[1].mean() < 10
    # The robot's dots in its colour near where its track puts the pattern centre (colours survive H.264 roughly).
    track = np.loadtxt(out / "robot1.pattern.csv", delimiter=",", skiprows=1)
    u, v = track[5, 5:7]
    patch = decoded[5][int(v) - 3:int(v) + 4, int(u) - 3:int(u) + 4].reshape(-1, 3).astype(int)
    colour = np.array(job["robots"][0]["pattern_colour"])
    assert np.abs(patch - colour).sum(axis=1).min() < 90
    assert (out / "pattern_contact.png").stat().st_size > 10_000
    # Same plan, same video, byte for byte.
    again = tmp_path / "again.job"
    shutil.copytree(out, again)
    (again / "pattern.mp4").unlink()
    assert run("pattern", again, "-q").exit_code == 0
    assert (again / "pattern.mp4").read_bytes() == (out / "pattern.mp4").read_bytes()


def test_an_internal_error_is_one_line_and_leaves_nothing(tmp_path, monkeypatch):
    import mslice.io.jobdir

    def broken(*args, **kwargs):
        raise ValueError("something inside went wrong")

    monkeypatch.setattr(mslice.io.jobdir, "job_files", broken)
    result = CliRunner().invoke(main, ["slice", str(EXAMPLES / "cuboid.stl"), "-o", str(tmp_path / "x.job"), "-q"])
    # Its own status, distinct from click's 2 for usage errors.
    assert result.exit_code == 70
    assert result.stderr.strip().splitlines() == [
        "mslice: internal error: ValueError: something inside went wrong (a bug in mslice; set MSLICE_DEBUG=1 "
        "for the traceback and please report it)"]
    assert os.listdir(tmp_path) == []


def test_pattern_and_calibration_refusals(tmp_path):
    out = tmp_path / "c.job"
    assert run("slice", EXAMPLES / "cuboid.stl", "-o", out, "-q", "--no-previews").exit_code == 0
    before = sorted(os.listdir(out))
    result = CliRunner().invoke(main, ["pattern", str(out)])
    assert result.exit_code == 1 and "holds no plan yet; make one with mslice split" in result.stderr
    assert sorted(os.listdir(out)) == before
    result = CliRunner().invoke(main, ["calib-pattern", "-o", str(tmp_path / "calib"), "--dots", "0"])
    assert result.exit_code == 1 and result.stderr.strip() == "mslice: error: --dots must be at least 1, got 0"
    assert not (tmp_path / "calib.png").exists() and not (tmp_path / "calib.csv").exists()


@pytest.fixture(scope="module")
def box_job(tmp_path_factory):
    """A 700 mm x 400 mm block, 1.2 mm tall in three layers, one wall: enough wall for two robots."""
    from conftest import extrude, write_mesh
    from shapely.geometry import box

    base = tmp_path_factory.mktemp("box")
    mesh = write_mesh(base / "box.stl", extrude(box(-350, -200, 350, 200), 1.2))
    out = base / "box.job"
    assert run("slice", mesh, "-o", out, "-q", "--layer-height", "0.4", "--walls", "1").exit_code == 0
    return out


def test_split_with_two_robots_writes_both_and_checks_clean(box_job, tmp_path):
    """On two workers (schedules sampled in pieces, files formatted block by block) and on one: the same files."""
    first, second = tmp_path / "a.job", tmp_path / "b.job"
    shutil.copytree(box_job, first)
    shutil.copytree(box_job, second)
    for job, jobs in ((first, "2"), (second, "1")):
        result = run("split", job, "--robots", "2", "-q", "--set", "robot.sample_rate=10", "--jobs", jobs)
        assert result.exit_code == 0, result.output
    names = sorted(os.listdir(first))
    assert names == sorted(os.listdir(second))
    for name in names:
        assert (first / name).read_bytes() == (second / name).read_bytes(), name
    job = json.loads((first / "job.json").read_text())
    plan = job["plan"]
    assert plan["robot_count"] == 2 and plan["check"]["ok"]
    assert {"robot2.schedule.csv", "robot2.gcode", "robot2.pattern.csv", "fleet_layer.png", "fleet_timeline.png",
            "separation.png"} <= set(names)
    assert plan["closest_approach"]["gap"] >= job["profile"]["fleet"]["safety_distance"]
    assert plan["speedup"] > 1.2
    assert plan["makespan"] >= plan["lower_bound"] - 1e-6
    # Two junctions per layer, each printed twice over two bead widths.
    assert len(plan["junctions"]) == 2 * job["layer_count"]
    assert all(j["overlap"] == pytest.approx(2.0) for j in plan["junctions"])
    assert run("check", first, "-q").exit_code == 0


def test_split_refuses_a_plan_no_way_of_which_passes_the_checker_and_writes_nothing(box_job, tmp_path, monkeypatch):
    """Every plan the checker sees fails (planted, at t = the call's number): the split tries the next way after
    each, then refuses in one line with the first refused plan's violation, says nothing of recovering, exits 1
    and leaves the job as it was."""
    from mslice.check.report import CheckReport, Violation
    from mslice.plan import compile as stages
    from mslice.robot import RobotId

    calls = []

    def refuse(*args, **kwargs):
        calls.append(1)
        return CheckReport((Violation(1, RobotId(0), float(len(calls)), 10.0, 20.0, 3.5, "mm", "planted"),), {1: 7}, 100)

    monkeypatch.setattr(stages, "check_plan", refuse)
    job = tmp_path / "box.job"
    shutil.copytree(box_job, job)
    before = {p.name: p.read_bytes() for p in job.iterdir()}
    # Robot 2's home far out (its pattern on the image), so that one robot to the island is a way too.
    result = CliRunner().invoke(main, ["split", str(job), "--robots", "2", "-j", "1", "--no-previews",
                                       "--homes", "-700,-450,180;1000,500,180", "--set", "robot.sample_rate=10"])
    assert result.exit_code == 1
    assert result.exception is None or isinstance(result.exception, SystemExit)
    lines = result.stderr.strip().splitlines()
    messages = [line for line in lines if line.startswith(("mslice: warning: ", "mslice: error: ", "mslice: recovered"))]
    assert not any(line.startswith("mslice: recovered") for line in messages)
    assert sum(line.startswith("mslice: error: ") for line in messages) == 1
    # Each refused plan is noted; the two-robot one first, the one robot to an island after it.
    assert len(calls) == 2 and len([m for m in messages if "the plan fails the checker" in m]) == 2
    assert messages[-1] == (f"mslice: error: {job}: refusing to write a plan that fails the checker: invariant 1 "
                            "(nozzle on the wall path) fails for robot 1 at t = 1.00 s, (10.0, 20.0) mm: planted by "
                            "3.5 mm (7 failing samples in all)")
    assert messages[0].startswith("mslice: warning: with up to 2 robots on an island, not in step: the plan fails the checker")
    assert {p.name: p.read_bytes() for p in job.iterdir()} == before


def test_split_refuses_bad_homes_and_leaves_the_job_alone(box_job, tmp_path):
    job = tmp_path / "box.job"
    shutil.copytree(box_job, job)
    before = {p.name: p.read_bytes() for p in job.iterdir()}
    result = CliRunner().invoke(main, ["split", str(job), "--robots", "2", "--homes", "0,0,0;700,450,0"])
    assert result.exit_code == 1
    assert result.output.strip().splitlines()[-1] == "mslice: error: [fleet] homes: robot 1's home (0.0, 0.0) mm lies inside the part"
    result = CliRunner().invoke(main, ["split", str(job), "--robots", "0"])
    assert result.exit_code == 1 and "--robots must be at least 1" in result.output
    assert {p.name: p.read_bytes() for p in job.iterdir()} == before


def test_a_split_ends_saying_its_makespan_against_its_lower_bound(two_robot_plan, tmp_path):
    job = tmp_path / "again.job"
    shutil.copytree(two_robot_plan, job)
    result = run("split", job, "--no-previews", "-n", 2)
    assert result.exit_code == 0, result.output
    plan = json.loads((job / "job.json").read_text())["plan"]
    line = result.output.strip().splitlines()[-1]
    ratio, bound = re.search(r", ([0-9.]+)x its lower bound ([0-9.]+) h, \d+ waits\), checker clean", line).groups()
    assert float(bound) == pytest.approx(plan["lower_bound"] / 3600, abs=0.006)
    assert float(ratio) == pytest.approx(plan["makespan"] / plan["lower_bound"], abs=0.006) and float(ratio) >= 1.0


def _ring_job(tmp_path, radius: float) -> Path:
    from conftest import extrude, write_mesh
    from shapely.geometry import Point

    ring = Point(0, 0).buffer(radius, quad_segs=64).difference(Point(0, 0).buffer(radius - 4, quad_segs=64))
    mesh = write_mesh(tmp_path / "ring.stl", extrude(ring, 0.4))
    job = tmp_path / "ring.job"
    assert run("slice", mesh, "-o", job, "-q", "--no-previews").exit_code == 0
    return job


def test_a_pattern_that_must_leave_the_floor_is_refused_before_scheduling(tmp_path):
    """A 0.8 m ring centred on the floor: printing its outer wall from outside, the base stands 598.5 mm from the
    centre and its pattern 310 mm further out, past the image's edge at 910 mm whatever the timing. With the
    pattern held where the profile puts it (pattern_search = 0), refused from the moves, naming the layer, the
    robot, the place and by how much, with nothing written."""
    job = _ring_job(tmp_path, 400.0)
    before = sorted(p.name for p in job.iterdir())
    result = run("split", job, "-q", "--no-previews", "--set", "projector.pattern_search=0")
    assert result.exit_code == 1
    message = result.output.strip().splitlines()[-1]
    assert re.search(r"layer 0: robot 1's pattern would leave the projected image by [0-9.]+ px at \(-?[0-9.]+, "
                     r"-?9[0-9][0-9]\.[0-9]\) mm, its base at .* whatever the timing \(the projector lights "
                     r"-1220\.\.1220 x -910\.\.910 mm", message), message
    assert "other places tried" not in message
    assert sorted(p.name for p in job.iterdir()) == before


def test_the_pattern_drawn_nearer_the_base_prints_the_ring_and_every_later_command_follows_it(tmp_path):
    """The same ring with the pattern free to move: drawn 30 mm nearer the base it stays on the image; split says
    so, job.json records it, and check, pattern and the simulated robot use it."""
    job = _ring_job(tmp_path, 400.0)
    result = run("split", job, "--no-previews")
    assert result.exit_code == 0, result.output
    assert "warning: the pattern drawn at (0, -280) mm from the base, not at the profile's (0, -310) mm: there, " \
           "layer 0: robot 1's pattern would leave the projected image" in result.output
    assert "recovered: the pattern drawn at (0, -280) mm from the base, scheduled" in result.output
    document = json.loads((job / "job.json").read_text())
    assert document["plan"]["pattern_offset"] == [0.0, -280.0]
    assert document["profile"]["projector"]["pattern_offset"] == [0.0, -310.0]
    track = np.loadtxt(job / "robot1.pattern.csv", delimiter=",", skiprows=1, usecols=(2, 3, 4), max_rows=1)
    schedule = np.loadtxt(job / "robot1.schedule.csv", delimiter=",", skiprows=1, usecols=(1, 2, 3), max_rows=1)
    x, y, theta = schedule
    assert track[:2] == pytest.approx([x + 280.0 * math.sin(theta), y - 280.0 * math.cos(theta)], abs=1e-3)
    assert run("check", job).exit_code == 0
    assert run("pattern", job, "--no-video", "-q").exit_code == 0
    # Put back at the profile's place, the plan's own pattern track no longer agrees with it.
    document["plan"]["pattern_offset"] = [0.0, -310.0]
    (job / "job.json").write_text(json.dumps(document))
    checked = run("check", job)
    assert checked.exit_code == 1, checked.output
    assert "invariant 7 (patterns on the shared clock, in the image, off the robots) fails for robot 1" in checked.output
    assert "pattern frame 0 is not where the schedule's pose puts it on the floor by 29.99 mm" in checked.output


def test_a_robot_the_homes_leave_out_gets_a_home_and_split_says_where(tmp_path):
    """Three robots on a 200 mm box with two homes given: the third starts and parks where mslice chose, and split
    names it in a warning before writing a clean plan."""
    from conftest import FAST, extrude, write_mesh
    from shapely.geometry import box

    mesh = write_mesh(tmp_path / "box.stl", extrude(box(-100, -100, 100, 100), 0.8))
    job = tmp_path / "box.job"
    assert run("slice", mesh, "-o", job, "-q", "--no-previews").exit_code == 0
    result = run("split", job, "--no-previews", "--robots", 3, "--homes", "-700,-450,180;700,450,0", *FAST)
    assert result.exit_code == 0, result.output
    assert ("warning: [fleet] homes gives 2 pose(s); the other robots start and park where mslice chose, clear of "
            "the part and of each other (robot 3: (880, -560) mm, 148 deg); --homes sets them") in result.output
    document = json.loads((job / "job.json").read_text())
    assert document["plan"]["robot_count"] == 3 and document["plan"]["check"]["ok"]
    schedule = np.loadtxt(job / "robot3.schedule.csv", delimiter=",", skiprows=1, usecols=(1, 2), max_rows=1)
    assert schedule == pytest.approx([880.0, -560.0], abs=1e-3)


def test_a_ring_no_placement_keeps_on_the_floor_is_refused_saying_what_was_tried(tmp_path):
    """A ring 0.9 m across: its outer wall's pattern is 50 mm past the image's edge, farther than the 30 mm the
    pattern may move here, and no place a stretch could draw it at (the camera looks outwards) keeps it on the
    image: refused, naming the profile's placement, the places a stretch tried, and how many other placements
    were tried."""
    job = _ring_job(tmp_path, 450.0)
    result = run("split", job, "-q", "--no-previews", "--set", "projector.pattern_search=30")
    assert result.exit_code == 1
    message = result.output.strip().splitlines()[-1]
    assert re.search(r"robot 1's pattern would leave the projected image by [0-9.]+ px at \(-?[0-9.]+, -?[0-9.]+\) "
                     r"mm and at every other place within 300 mm where the camera would see it \([0-9]+ tried\), "
                     r"its base at .*; of the 8 other places "
                     r"within 30 mm of it where the camera sees the whole pattern, 1 planned fail too, and 7 would put "
                     r"it off the image where those did$",
                     message), message


def test_split_plans_for_robots_running_late_and_check_holds_it_to_that(two_robot_plan, tmp_path):
    """With fleet.lag_margin = 30 s, split plans the box so that the check with any robot 30 s late passes (the
    default plan, with 2 s, fails it: the next test), and `mslice check` checks the plan's own margin unless told
    otherwise."""
    job = tmp_path / "late.job"
    shutil.copytree(two_robot_plan, job)
    assert run("split", job, "-q", "--no-previews", "-n", 2, "--set", "fleet.lag_margin=30").exit_code == 0
    checked = run("check", job)
    assert checked.exit_code == 0 and "with any robot up to 30 s late" in checked.stdout
    assert run("check", job, "--lag", 0).stdout.rstrip().endswith("robot(s)")


def test_check_with_robots_running_late(two_robot_plan):
    """The plan holds with either robot 2 s late; with 30 s the robots could meet (separation), and with 120 s
    robot 2 could lay its second layer where robot 1 had not yet laid the first (layer order, invariant 8)."""
    on_time = run("check", two_robot_plan, "--lag", 2)
    assert on_time.exit_code == 0 and "with any robot up to 2 s late" in on_time.stdout
    meet = run("check", two_robot_plan, "--lag", 30)
    assert meet.exit_code == 1
    assert re.search(r"^invariant 6 .* when one runs up to 30 s behind the other by [0-9.]+ mm$", meet.stdout, re.M)
    assert not re.search(r"^invariant [^6]", meet.stdout, re.M)
    early = run("check", two_robot_plan, "--lag", 120)
    assert re.search(r"^invariant 8 .* lays a bead over robot \d's of the layer below less than 120 s after it", early.stdout,
                     re.M)
    assert run("check", two_robot_plan, "--lag", -1).exit_code == 2


def test_a_comb_whose_arm_would_wind_past_its_range_is_refused_saying_by_how_much(tmp_path):
    """The comb of examples/make_examples.py: in each of its two channels the base turns round while the wall turns
    the other way, so the arm winds 12.15 rad relative to the base over the loop. Its range spans 12.57 rad, but no
    whole turn of the arm fits the winding inside it: refused in one line with both numbers, nothing written."""
    from conftest import write_mesh

    sys.path.insert(0, str(EXAMPLES))
    from make_examples import PARTS, shell

    job = tmp_path / "comb.job"
    mesh = write_mesh(tmp_path / "comb.stl", shell(PARTS["comb"], 1.0))
    assert run("slice", mesh, "-o", job, "-q", "--no-previews", "--layer-height", "1",
               "--first-layer-height", "1").exit_code == 0
    result = CliRunner().invoke(main, ["split", str(job), "-q", "--no-previews"])
    assert result.exit_code == 1
    line = result.output.strip()
    assert "\n" not in line
    match = re.search(r"layer 0 at \(.+\) mm: the arm would turn from (-?[\d.]+) to (-?[\d.]+) rad printing this loop, "
                      r"outside phi_min..phi_max \(-6.28318..6.28318\): a span of ([\d.]+) rad, which the range's "
                      r"12.57 holds at no whole turn of the arm$", line)
    assert match, line
    low, high, span = map(float, match.groups())
    assert span == pytest.approx(high - low, abs=0.01) and 12.0 < span < 12.57
    assert sorted(os.listdir(job)) == ["job.json", "walls.gcode", "walls.json"]
