"""Room scale: several projectors tiling the floor, each robot's pattern drawn whole by one of them and handed over
between them where they overlap."""

from __future__ import annotations

import csv
import json
import re
import shutil
import sys

import numpy as np
import pytest
from shapely.geometry import box

from mslice.profile import load_profile
from mslice.projector import pattern_params
from mslice.projector.tiles import Tiles, hand_overs, next_tiles

from conftest import EXAMPLES, FAST, invoke, extrude, probe_page, write_mesh

TWO_TILES = ("projector.tiles=[[[-1220, 910], [1220, 910], [1220, -910], [-1220, -910]], "
             "[[820, 910], [3260, 910], [3260, -910], [820, -910]]]")
"""Two of the prototype's projectors side by side, overlapping by 400 mm around x = 1020 mm."""


def tiles(count: int = 2) -> Tiles:
    """``count`` copies of the prototype's projector, 10 px of hand-over margin."""
    return Tiles(pattern_params(load_profile("prototype")).tiles.homographies * count, (800, 600), 10.0)


def test_one_tile_draws_every_frame_it_covers():
    reach = np.array([[-50.0], [-20.0], [-1.0]])
    assert tiles(1).assign(reach, np.zeros(3, dtype=bool)).tolist() == [0, 0, 0]


def test_a_hand_over_waits_for_the_robot_to_stop_extruding_within_the_overlap():
    # The pattern leaves tile 0 at frame 8; tile 1 holds it from frame 3 on, with room from frame 4.
    reach = np.column_stack([[-90, -80, -70, -60, -50, -40, -30, -20, 5, 20, 30],
                             [30, 10, 5, -5, -20, -30, -40, -50, -60, -70, -80]]).astype(float)
    extruding = np.array([1, 1, 1, 1, 1, 1, 0, 0, 1, 1, 1], dtype=bool)
    tile = tiles().assign(reach, extruding)
    assert tile.tolist() == [0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1]
    assert hand_overs(tile).tolist() == [6]
    # Extruding throughout: where the pattern is deepest inside both.
    tile = tiles().assign(reach, np.ones(11, dtype=bool))
    assert tile.tolist() == [0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1]


def test_a_hand_over_while_extruding_cross_fades_where_both_hold_the_pattern():
    reach = np.column_stack([[-90, -80, -70, -60, -50, -40, -30, -20, 5, 20, 30],
                             [30, 10, 5, -5, -20, -30, -40, -50, -60, -70, -80]]).astype(float)
    fading = Tiles(tiles().homographies, (800, 600), 10.0, fade=3)
    extruding = np.ones(11, dtype=bool)
    tile = fading.assign(reach, extruding)
    blend = fading.cross_fades(tile, reach, extruding)
    # Handed over at frame 5; tile 1 holds the pattern from frame 3 only, so the fade takes two frames, not three.
    assert blend.tolist() == pytest.approx([0, 0, 0, 1 / 3, 2 / 3, 0, 0, 0, 0, 0, 0])
    assert next_tiles(tile, blend).tolist() == [-1, -1, -1, 1, 1, -1, -1, -1, -1, -1, -1]
    # A hand-over that waits for an idle frame needs no fade.
    idle = np.array([1, 1, 1, 1, 1, 1, 0, 0, 1, 1, 1], dtype=bool)
    assert not fading.cross_fades(fading.assign(reach, idle), reach, idle).any()


def test_a_frame_no_tile_holds_whole_is_drawn_by_none():
    reach = np.column_stack([[-30, -10, 4, -10], [20, 8, 3, 40]]).astype(float)
    assert tiles().assign(reach, np.zeros(4, dtype=bool)).tolist() == [0, 0, -1, 0]


def test_the_room_profile_lights_four_and_a_half_by_three_and_a_half_metres():
    room = pattern_params(load_profile("room"))
    assert len(room.tiles) == 4
    x0, y0, x1, y1 = room.floor().bounds
    assert (x1 - x0, y1 - y0) == pytest.approx((4500.0, 3400.0), abs=0.01)
    # No hole where the four meet: the overlaps (380 mm across, 240 mm down) close every seam.
    assert room.floor().area == pytest.approx(4500.0 * 3400.0, rel=1e-6)
    assert len(load_profile("room").fleet.homes) == 6


@pytest.mark.parametrize("setting, says", [
    ("projector.tile_homographies=[[[1, 0, 0], [0, 1, 0], [0, 0, 1]]]", "tile_homographies has 1 matrices for 2 tiles"),
    ("projector.tiles=[[[0, 0], [10, 0], [10, 10]]]", "tiles[0] needs 4 corners, got 3"),
])
def test_a_wrong_tile_is_refused_in_one_line(tmp_path, setting, says):
    mesh = write_mesh(tmp_path / "box.stl", extrude(box(-100, -50, 100, 50), 1.0))
    options = ["--set", TWO_TILES] if "homographies" in setting else []
    result = invoke("slice", mesh, "-o", tmp_path / "box.job", "-q", *options, "--set", setting)
    assert result.exit_code == 1 and says in result.output and len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "box.job").exists()


@pytest.fixture(scope="module")
def seam_job(tmp_path_factory):
    """A 1.4 m x 0.3 m box, one layer, across the seam of two projectors, printed by one robot."""
    base = tmp_path_factory.mktemp("tiles")
    mesh = write_mesh(base / "seam.stl", extrude(box(300, -150, 1700, 150), 1.0))
    job = base / "seam.job"
    result = invoke("slice", mesh, "-o", job, "-q", "--no-previews", "--layer-height", "1", "--first-layer-height",
                    "1", "--at", "1020,0", "--set", TWO_TILES, "--set", "fleet.homes=[[-800, -500, 1.570796], [2800, 500, -1.570796]]",
                    *FAST)
    assert result.exit_code == 0, result.output
    result = invoke("split", job, "-q", "--no-previews")
    assert result.exit_code == 0, result.output
    return job


def test_a_pattern_crossing_a_seam_is_handed_over_whole(seam_job):
    result = invoke("check", seam_job)
    assert result.exit_code == 0 and "all invariants hold" in result.output, result.output
    with open(seam_job / "robot1.pattern.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0])[-2:] == ["tile", "blend"]
    tile = np.array([int(r["tile"]) for r in rows])
    x = np.array([float(r["x"]) for r in rows])
    assert set(tile) == {0, 1}
    # Every hand-over happens inside the 400 mm overlap, whole: one tile per frame by construction.
    for frame in hand_overs(tile):
        assert 820 < x[frame] < 1220


def test_the_pattern_files_come_one_per_projector(seam_job, tmp_path):
    result = invoke("pattern", seam_job, "-q")
    assert result.exit_code == 0, result.output
    job = json.loads((seam_job / "job.json").read_text())
    assert job["pattern"]["videos"] == ["pattern_tile1.mp4", "pattern_tile2.mp4"]
    # One contact sheet of the whole floor, both projectors' images on it.
    assert job["pattern"]["contact_sheet"] == "pattern_contact.png"
    assert (seam_job / "pattern_contact.png").read_bytes().startswith(b"\x89PNG")
    assert all((seam_job / name).stat().st_size > 0 for name in job["pattern"]["videos"])
    handed = job["pattern"]["hand_overs"]
    assert handed and all(h["robot"] == 1 and {h["from"], h["to"]} == {1, 2} for h in handed)
    # Those while the robot extrudes cross-fade over a second (5 frames at these 5 Hz); the others need none.
    assert all(h["cross_fade"] == (5 if h["extruding"] else 0) for h in handed)
    # Each comes within the span both projectors hold the pattern, inside the 400 mm overlap; one while extruding
    # only where the robot extrudes at every frame of that span (with the margin to spare), else at an idle one.
    with open(seam_job / "robot1.pattern.csv") as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["t"]) for r in rows])
    x = np.array([float(r["x"]) for r in rows])
    assert any(h["extruding"] for h in handed)
    for h in handed:
        start, end = h["shared"]
        assert start <= h["t"] <= end + 1e-6 and end - start < 60.0
        assert all(820 < float(np.interp(at, t, x)) < 1220 for at in (start, end))
        assert h["idle_frames"] == 0 or not h["extruding"]
    assert not (seam_job / "pattern.mp4").exists()


def test_the_replay_shows_each_hand_over_and_the_projector_drawing_each_pattern(seam_job, tmp_path):
    job = tmp_path / "seam.job"
    shutil.copytree(seam_job, job)
    assert invoke("pattern", job, "-q", "--no-video").exit_code == 0
    page = tmp_path / "replay.html"
    assert invoke("view", job, "-o", page, "-q").exit_code == 0
    text = page.read_text()
    data = json.loads(re.search(r'<script id="data" type="application/json">(.*?)</script>', text, re.S).group(1))
    handed = json.loads((job / "job.json").read_text())["pattern"]["hand_overs"]
    assert data["hand_overs"] == [{k: h[k] for k in ("robot", "t", "from", "to", "extruding")} for h in handed]
    with open(job / "robot1.pattern.csv") as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["t"]) for r in rows])
    tile = np.array([int(r["tile"]) for r in rows])
    # Halfway between hand-overs, and just after each: the page names the projector the track says draws.
    times = sorted({0.5 * (a["t"] + b["t"]) for a, b in zip(handed, handed[1:])} | {h["t"] + 0.5 for h in handed})
    probe = probe_page(page, "probe=" + ",".join(f"{at:.3f}" for at in times))
    assert probe["errors"] == []
    for seen, at in zip(probe["times"], times):
        frame = int(np.searchsorted(t, at, side="right")) - 1
        assert seen["drawn"][0]["projector"] == tile[frame] + 1, at


def test_a_hand_over_naming_no_robot_is_refused_in_one_line(seam_job, tmp_path):
    job = tmp_path / "seam.job"
    shutil.copytree(seam_job, job)
    assert invoke("pattern", job, "-q", "--no-video").exit_code == 0
    data = json.loads((job / "job.json").read_text())
    data["pattern"]["hand_overs"][0]["robot"] = 3
    (job / "job.json").write_text(json.dumps(data))
    result = invoke("view", job, "-q")
    assert result.exit_code == 1 and len(result.output.strip().splitlines()) == 1
    assert "pattern.hand_overs[0].robot is 3, outside 1 .. 1" in result.output
    assert not (job / "view.html").exists()


def test_a_track_naming_a_projector_the_profile_lacks_is_refused(seam_job, tmp_path):
    job = tmp_path / "bad.job"
    shutil.copytree(seam_job, job)
    lines = (job / "robot1.pattern.csv").read_text().splitlines()
    lines[5] = lines[5].rsplit(",", 2)[0] + ",7,0.0000"
    (job / "robot1.pattern.csv").write_text("\n".join(lines) + "\n")
    result = invoke("check", job)
    assert result.exit_code == 1
    assert "robot1.pattern.csv: line 6: tile 7: the profile has projectors 0 to 1" in result.output


def test_a_gap_between_tiles_the_robots_need_is_refused(tmp_path):
    mesh = write_mesh(tmp_path / "box.stl", extrude(box(300, -150, 1700, 150), 1.0))
    gap = ("projector.tiles=[[[-1220, 910], [1220, 910], [1220, -910], [-1220, -910]], "
           "[[1300, 910], [3740, 910], [3740, -910], [1300, -910]]]")
    result = invoke("slice", mesh, "-o", tmp_path / "box.job", "-q", "--no-previews", "--layer-height", "1",
                    "--first-layer-height", "1", "--at", "1260,0", "--set", gap, *FAST)
    assert result.exit_code == 1, result.output
    assert "the part reaches 40.0 mm between the projectors' images (near 1260.0" in result.output


def _survey(path, homography, rng, shift=(0.0, 0.0), marks=()):
    """Twelve lit pixels measured with 0.5 mm of tape error, and ``marks`` (floor points lit by this projector too),
    every floor reading moved by ``shift`` (a tape laid off)."""
    pixels = rng.uniform([20, 20], [780, 580], size=(12, 2))
    floor = homography.to_floor(pixels) + rng.normal(0.0, 0.5, (12, 2))
    rows = [(*f, *p) for f, p in zip(floor, pixels)] + [(*m, *homography.to_pixels(np.array([m]))[0]) for m in marks]
    path.write_text("x,y,u,v\n" + "".join(f"{x + shift[0]:.2f},{y + shift[1]:.2f},{u:.2f},{v:.2f}\n"
                                          for x, y, u, v in rows))
    return path


def test_projector_fit_checks_each_overlap_and_names_a_seam_five_millimetres_off(tmp_path):
    first, second = pattern_params(load_profile("room")).tiles.homographies[:2]
    marks = [(0.0, 800.0), (0.0, 1400.0)]
    rng = np.random.default_rng(0)
    one = _survey(tmp_path / "tile1.csv", first, rng, marks=marks)
    two = _survey(tmp_path / "tile2.csv", second, rng, marks=marks)
    off = _survey(tmp_path / "tile2-off.csv", second, rng, shift=(5.0, 0.0), marks=marks)
    result = invoke("projector", "fit", "-p", "room", "--points", one, "--points", two)
    assert result.exit_code == 0, result.output
    assert result.output.startswith("tile_homographies = [[[")
    assert "projectors 1 and 2: 0.69" in result.output and "2 mark(s) measured under both" in result.output
    apart = [float(m) for m in re.findall(r"drawn (\d+\.\d+) mm", result.output)]
    assert len(apart) == 2 and max(apart) < 0.6
    assert "warning" not in result.output
    result = invoke("projector", "fit", "-p", "room", "--points", one, "--points", off)
    apart = [float(m) for m in re.findall(r"drawn (\d+\.\d+) mm", result.output)]
    assert result.exit_code == 0 and min(apart) > 4.5 and max(apart) < 5.5
    warning = [line for line in result.output.splitlines() if line.startswith("mslice: warning:")]
    assert len(warning) == 1 and "projectors 1 and 2 disagree where their images overlap" in warning[0]
    assert "over the 0.3 px tolerance" in warning[0]


def test_the_simulation_shows_what_a_misregistered_projector_does_at_the_seam(seam_job):
    def simulated(*settings):
        result = invoke("simulate", seam_job, "-q", "--jobs", "1", *settings)
        assert result.exit_code == 0, result.output
        return json.loads((seam_job / "sim.json").read_text())

    exact = simulated("--set", "sim.tile_offset=0", "--set", "sim.tile_rotation=0")
    assert exact["seams"]["band"] == 100.0
    assert exact["seams"]["nozzle_near"]["p95"] < 0.3 and exact["seams"]["nozzle_elsewhere"]["p95"] < 0.3
    assert exact["walls"]["near_seams"]["stations"] > 0 and exact["walls"]["elsewhere"]["stations"] > 0
    # Each projector drawing 5 mm off at random: the robot follows its pattern there, and the walls show it.
    off = simulated("--set", "sim.tile_offset=5", "--set", "sim.tile_rotation=0")
    assert off["nozzle_deviation"]["p95"] > 10 * exact["nozzle_deviation"]["p95"]
    assert off["seams"]["nozzle_near"]["max"] > 2.0


def test_a_pattern_that_must_straddle_a_seam_is_refused_in_one_line(tmp_path):
    # Two projectors overlapping by 20 mm, less than the pattern's width: crossing the seam, the pattern lies in
    # neither whole.
    mesh = write_mesh(tmp_path / "seam.stl", extrude(box(-700, -150, 700, 150), 1.0))
    narrow = ("projector.tiles=[[[-1220, 910], [1220, 910], [1220, -910], [-1220, -910]], "
              "[[1200, 910], [3640, 910], [3640, -910], [1200, -910]]]")
    job = tmp_path / "narrow.job"
    assert invoke("slice", mesh, "-o", job, "-q", "--no-previews", "--layer-height", "1", "--first-layer-height", "1",
                  "--at", "1020,0", "--set", narrow, "--set",
                  "fleet.homes=[[-800, -500, 1.570796], [2800, 500, -1.570796]]", *FAST).exit_code == 0
    result = invoke("split", job, "-q", "--no-previews")
    assert result.exit_code == 1
    error = [line for line in result.output.splitlines() if "error" in line]
    assert len(error) == 1 and "invariant 7" in error[0] and "straddles a seam: none of the 2 projectors" in error[0]
    assert not (job / "robot1.schedule.csv").exists() and not (job / "robot1.pattern.csv").exists()


def test_four_robots_print_the_room_example_over_three_times_as_fast_as_one(tmp_path):
    # The pavilion of the README's room example (2.4 m x 1.2 m, across all four of the room's projectors), two
    # layers: the robots chase each other round its wall, each pattern handed between projectors as it goes.
    sys.path.insert(0, str(EXAMPLES))
    from make_examples import pavilion_outline, shell

    mesh = write_mesh(tmp_path / "pavilion.stl", shell(pavilion_outline().normalize(), 2.0))
    job = tmp_path / "pavilion.job"
    result = invoke("slice", mesh, "-p", "room", "-o", job, "-q", "--no-previews", "--layer-height", "1",
                    "--first-layer-height", "1", *FAST)
    assert result.exit_code == 0, result.output
    result = invoke("split", job, "-n", "4", "-q", "--no-previews")
    assert result.exit_code == 0, result.output
    plan = json.loads((job / "job.json").read_text())["plan"]
    assert plan["robot_count"] == 4 and plan["speedup"] >= 3.0
    tiles_used = set()
    for robot in range(1, 5):
        with open(job / f"robot{robot}.pattern.csv") as f:
            tiles_used |= {int(r["tile"]) for r in csv.DictReader(f)}
    assert tiles_used == {0, 1, 2, 3}
