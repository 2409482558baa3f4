"""The job directory: what it holds after each command (:mod:`mslice.io.readback` reads it back).

What the commands write (docs/job-format.md, docs/plan-format.md):

- ``job.json``: what was made, from what, with which resolved profile
  (:mod:`mslice.io.formats.job`).
- ``walls.json``: every layer's outline and wall loops, so that later stages
  (``mslice split``) work from the sliced walls without slicing again.
- per robot the schedule, pattern track and G-code, and the pictures.

Only the io modules know what the files look like; :mod:`mslice.io.files`
writes them whole or not at all.
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import shapely

from .. import __version__
from ..check.separation import closest_approach, pair_gaps
from ..errors import MsliceError
from ..motion.timing import Trajectory
from ..plan.compile import Plan, RobotPlan
from ..plan.patterns import Patterns
from ..pool import side_by_side
from ..profile import Profile
from ..progress import Progress, quiet
from ..projector.calibration import CalibrationPattern, render_dots
from ..projector.frames import contact_sheet, floor_contact_sheet
from ..projector.pattern import robot_colours
from ..sim.simulate import Simulation
from ..slicing.job import SliceJob
from ..slicing.walls import LayerWalls
from .files import Content, dumps_json, plain_name
from .formats.csvtext import row_groups, shortest
from .formats.gcode import robot_gcode, walls_gcode
from .formats.job import FORMAT_VERSION, WALLS_FORMAT, fleet_summary, job_report, profile_entry, robot_summary
from .formats.schedules import profile_twist, schedule_csv, track_csv
from .formats.simulation import SIM_FORMAT, sim_csv
from .render.video import video_writer


def walls_document(walls: Sequence[LayerWalls], bead_width: float) -> bytes:
    """``walls.json``: outlines and loops of every layer, coordinates in mm to 1 nm, one compact line a layer (the
    numbers formatted by numpy in one pass: a million-triangle part has millions of them)."""
    islands = [[[shapely.get_coordinates(ring)[:-1] for ring in [p.exterior, *p.interiors]] for p in lw.layer.outline.geoms]
               for lw in walls]
    texts = iter(_points([points for lw, layer in zip(walls, islands)
                          for points in [ring for island in layer for ring in island] + [l.points for l in lw.loops]]))
    lines = []
    for lw, layer_islands in zip(walls, islands):
        outline = ",".join("[" + ",".join(next(texts) for _ in island) + "]" for island in layer_islands)
        loops = ",".join(f'{{"hole":{json.dumps(l.hole)},"island":{l.island},"length":{_number(l.length)},'
                         f'"points":{next(texts)},"wall":{l.wall}}}' for l in lw.loops)
        lines.append(f'{{"height":{_number(lw.layer.height)},"index":{lw.layer.index},"loops":[{loops}],'
                     f'"outline":[{outline}],"z":{_number(lw.layer.z)}}}')
    head = {"format": WALLS_FORMAT, "version": FORMAT_VERSION, "units": "mm", "bead_width": bead_width}
    text = json.dumps(head, sort_keys=True)[:-1] + ', "layers": [\n' + ",\n".join(lines) + "\n]}\n"
    return text.encode("ascii")


def _number(value: float) -> str:
    """A value rounded to 1 nm, as JSON writes it."""
    return json.dumps(round(float(value), 6) + 0.0, allow_nan=False)


def _points(rings: Sequence[np.ndarray]) -> list[str]:
    """Each array of points as a JSON list of [x, y], rounded to 1 nm."""
    if not rings:
        return []
    points = np.concatenate([np.asarray(ring, dtype=np.float64).reshape(-1, 2) for ring in rings])
    if not np.isfinite(points).all():
        raise ValueError("a wall point is not a finite number")
    texts = row_groups([b"[", shortest(points[:, 0], 6), b",", shortest(points[:, 1], 6), b"],"], [len(r) for r in rings])
    return ["[" + text[:-1].decode("ascii") + "]" for text in texts]


def previous_files(jobdir: Path) -> list[str]:
    """The files an earlier job in ``jobdir`` lists (none where there is no readable job.json): the ones a new job
    written there supersedes."""
    try:
        files = json.loads((Path(jobdir) / "job.json").read_text(encoding="utf-8")).get("files", [])
    except (OSError, UnicodeDecodeError, ValueError, AttributeError):
        return []
    return [name for name in files if plain_name(name)] if isinstance(files, list) else []


def job_files(job: SliceJob, *, previews: bool = True, preview_layer: int | None = None,
              progress: Progress = quiet, jobs: int = 1) -> dict[str, bytes]:
    """The files of the job directory, by name: the G-code, walls.json and the previews made side by side on up to
    ``jobs`` processes."""
    p = job.profile.print
    progress("writing G-code", 0, 1)
    works = [functools.partial(walls_gcode, job.walls, job.profile, source_name=job.source_name,
                               source_sha256=job.source_sha256),
             functools.partial(walls_document, job.walls, p.bead_width)]
    pictures = []
    if previews and job.walls:
        from .render import preview  # matplotlib loads (0.4 s) only where pictures are drawn, before the workers fork

        title = job.source_name
        index = _preview_index(job.walls, preview_layer)
        pictures = [("preview_top.png", functools.partial(preview.top_view, job.walls, title)),
                    ("preview_angle.png", functools.partial(preview.angle_view, job.walls, title)),
                    ("preview_layer.png", functools.partial(preview.layer_view, job.walls[index], p.bead_width, title))]
    with side_by_side(works + [draw for _, draw in pictures], jobs) as made:
        (gcode, stats), walls = made[0](), made[1]()
        files = {"walls.json": walls, "walls.gcode": gcode.encode("ascii")}
        for k, (name, _) in enumerate(pictures):
            progress("drawing previews", k, len(pictures))
            files[name] = made[len(works) + k]()
        if pictures:
            progress("drawing previews", len(pictures), len(pictures))
    files["job.json"] = dumps_json(job_report(job, stats, sorted(files), hashlib.sha256(walls).hexdigest()))
    return files


def _preview_index(walls, preview_layer: int | None) -> int:
    """The position of the layer the previews draw: ``preview_layer``, or the middle one."""
    index = len(walls) // 2 if preview_layer is None else preview_layer
    if not 0 <= index < len(walls):
        raise MsliceError(f"preview layer {index} does not exist: the job has layers 0 to {len(walls) - 1}")
    return index


def plan_job_files(job: dict, walls, plan: Plan, profile: Profile, slice_files: dict[str, bytes], *,
                   previews: bool = True, preview_layer: int | None = None, jobs: int = 1) -> dict[str, Content]:
    """The job directory after ``mslice split``: the slice's files, each robot's files, and job.json updated. The
    G-code, the gaps between robots and the pictures are made side by side on up to ``jobs`` processes (the CSV
    files are formatted on them as they are written)."""
    files: dict[str, Content] = {name: data for name, data in slice_files.items() if name != "job.json"}
    index = _preview_index(walls, preview_layer)
    title = job["source"]["file"]
    colours = robot_colours(len(plan.robots), profile.projector.pattern_colours)
    if previews:
        from .render import preview  # matplotlib loads before the workers fork, once
    works: dict[str, Callable[[], Any]] = {}
    robots = [_robot_files(files, works, robot, colour, walls[index] if previews else None, profile, title, jobs)
              for robot, colour in zip(plan.robots, colours)]
    if previews:
        trajectories = [r.trajectory for r in plan.robots]
        works["fleet_layer.png"] = functools.partial(preview.fleet_layer_view, trajectories, walls[index],
                                                     plan.partition.junctions, colours, title)
        works["fleet_timeline.png"] = functools.partial(preview.fleet_timeline, trajectories, title)
    works[GAPS] = functools.partial(_gaps, plan, title if previews else None)
    with side_by_side(list(works.values()), jobs) as made:
        files.update({name: result() for name, result in zip(works, made)})
    closest, picture = files.pop(GAPS)
    if picture is not None:
        files["separation.png"] = picture
    fleet = fleet_summary(plan, closest)
    fleet["previews"] = sorted(name for name in ("fleet_layer.png", "fleet_timeline.png", "separation.png") if name in files)
    updated = dict(job)
    updated.pop("simulation", None)
    updated["slice_files"] = job.get("slice_files", job.get("files", []))
    updated["profile"] = profile_entry(profile)
    updated["robots"] = robots
    updated["plan"] = {
        "robot_count": len(plan.robots),
        "makespan": round(plan.makespan, 3),
        **fleet,
        "sample_rate": profile.robot.sample_rate,
        "frame_rate": profile.projector.frame_rate,
        "pattern_offset": [float(v) for v in plan.pattern.offset],
        "pattern_stretches": [[{"from": s.start, "to": s.end, "offset": [float(v) for v in s.offset]}
                               for s in plan.pattern.robot_stretches(robot)] for robot in range(len(plan.robots))],
        "check": plan.report.summary(),
    }
    updated["files"] = sorted(set(files) | {"job.json"})
    files["job.json"] = dumps_json(updated)
    return files


GAPS = "gaps between robots"
"""The work of :func:`plan_job_files` that finds the gaps between robots (not a file)."""


def _robot_files(files: dict, works: dict, robot: RobotPlan, colour, lw: LayerWalls | None, profile: Profile,
                 title: str, jobs: int) -> dict:
    """Add one robot's schedule and pattern track to ``files``, and the works that make its G-code and (given the
    layer ``lw`` to draw) previews to ``works``; its entry in job.json."""
    name = f"robot{robot.robot.number}"
    entry = {"robot": robot.robot.number, "schedule": f"{name}.schedule.csv", "gcode": f"{name}.gcode",
             "pattern": f"{name}.pattern.csv", "pattern_colour": list(colour),
             **robot_summary(robot, profile)}
    files[entry["schedule"]] = schedule_csv(robot.trajectory, profile_twist(profile), jobs)
    files[entry["pattern"]] = track_csv(robot.track, len(profile.projector.tiles) or 1, jobs)
    works[entry["gcode"]] = functools.partial(_gcode_bytes, robot, profile, title)
    if lw is not None:
        from .render import preview

        entry["previews"] = [f"{name}_layer.png", f"{name}_timeline.png"]
        works[entry["previews"][0]] = functools.partial(preview.robot_layer_view, robot.trajectory, lw, robot.robot,
                                                        title)
        works[entry["previews"][1]] = functools.partial(preview.robot_timeline, robot.trajectory, lw.layer.index,
                                                        robot.robot, title)
    return entry


def _gcode_bytes(robot: RobotPlan, profile: Profile, title: str) -> bytes:
    return robot_gcode(robot, profile, source_name=title).encode("ascii")


def _gaps(plan: Plan, title: str | None) -> tuple[dict | None, bytes | None]:
    """The closest approach of any two robots, and (given a ``title``) the picture of every pair's gap over the
    print: from one look at the gaps."""
    pairs = {(a.robot, b.robot): pair_gaps(a.trajectory, b.trajectory, plan.params.kinematics)
             for i, a in enumerate(plan.robots) for b in plan.robots[i + 1:]}
    closest = closest_approach([r.trajectory for r in plan.robots], pairs)
    if title is None or len(plan.robots) < 2:
        return closest, None
    from .render import preview

    return closest, preview.separation_view(pairs, plan.params.safety_distance, title)


def pattern_job_files(job: dict, patterns: Patterns, *, video: bool, progress: Progress = quiet,
                      jobs: int = 1) -> dict[str, Content]:
    """The files ``mslice pattern`` writes into a planned job: every robot's pattern track, the contact sheet, the
    video if asked for, and job.json updated (``job`` is changed to match)."""
    pattern = patterns.pattern
    files: dict[str, Content] = {}
    tiles = pattern.tiles.homographies
    for entry, track, colour in zip(job["robots"], patterns.tracks, patterns.colours):
        files[entry["pattern"]] = track_csv(track, len(tiles), jobs)
        entry["pattern_colour"] = list(colour)
    radius = pattern.dot_radius_px
    if len(tiles) > 1:
        files["pattern_contact.png"] = floor_contact_sheet(patterns.tracks, pattern.layout,
                                                           pattern.tiles.images_on_floor(), patterns.colours,
                                                           pattern.dot_size)
    else:
        files["pattern_contact.png"] = contact_sheet(patterns.tracks, pattern.layout, tiles[0], patterns.colours,
                                                     pattern.resolution, radius, rendering=pattern.dot_rendering)
    videos = []
    for k, homography in enumerate(tiles):
        suffix = f"_tile{k + 1}" if len(tiles) > 1 else ""
        if video:
            videos.append(f"pattern{suffix}.mp4")
            files[videos[-1]] = video_writer(patterns.tracks, pattern.layout, homography, patterns.colours,
                                             pattern.resolution, patterns.frame_rate, radius, progress,
                                             pattern.dot_rendering, jobs, tile=k)
    job["files"] = sorted(set(job.get("files", [])) | set(files))
    job["pattern"] = {"frames": patterns.frames, "frame_rate": patterns.frame_rate,
                      "resolution": list(pattern.resolution), "video": videos[0] if len(tiles) == 1 and video else None,
                      "contact_sheet": "pattern_contact.png", "start_marker": "frame 0 lit white"}
    if len(tiles) > 1:
        job["pattern"].update({"videos": videos, "hand_overs": list(patterns.hand_overs)})
    files["job.json"] = dumps_json(job)
    return files


def calibration_files(pattern: CalibrationPattern, resolution: tuple[int, int]) -> tuple[bytes, bytes]:
    """The calibration pattern as ``PREFIX.csv`` (where every dot is, on the floor and in pixels, and its colour)
    and ``PREFIX.png`` (the image to project)."""
    from matplotlib.image import imsave

    buffer = io.BytesIO()
    imsave(buffer, render_dots(pattern, resolution), format="png", metadata={"Software": "mslice"})
    lines = ["dot,floor_x,floor_y,pixel_x,pixel_y,red,green,blue"]
    lines += [f"{i},{fx:.4f},{fy:.4f},{u:.4f},{v:.4f},{r},{g},{b}"
              for i, ((fx, fy), (u, v), (r, g, b)) in enumerate(zip(pattern.floor, pattern.pixels, pattern.colours.tolist()))]
    return ("\n".join(lines) + "\n").encode("ascii"), buffer.getvalue()
def sim_job_files(job: dict, sim: Simulation, schedules: Sequence[Trajectory], walls: Sequence[LayerWalls],
                  settings: dict, model: str | None, colours, twist: Sequence[str], jobs: int = 1) -> dict[str, Content]:
    """The files ``mslice simulate`` writes into a planned job, and job.json updated (``job`` is changed to
    match). ``settings``: the profile sections the world ran with; ``model``: the interaction model's file;
    ``twist``: the robot kind's twist components; ``jobs``: processes that format the runs' CSV files."""
    from .render import simulation as simulation_pictures  # matplotlib loads only where pictures are drawn

    files: dict[str, Content] = {}
    names = []
    for entry, run, deviation in zip(job["robots"], sim.runs, sim.deviations):
        name = f"robot{entry['robot']}.sim.csv"
        files[name] = sim_csv(run, deviation, twist, jobs)
        names.append(name)
    title = job["source"]["file"]
    files["sim_error.png"] = simulation_pictures.error_picture(sim, schedules, title, colours)
    worst = simulation_pictures.worst_deviation(sim)
    if worst is not None:
        files["sim_layer.png"] = simulation_pictures.layer_picture(sim, walls, worst["layer"], title)
        files["sim_worst.png"] = simulation_pictures.worst_picture(sim, schedules, worst, title, colours)
    pictures = sorted(n for n in ("sim_error.png", "sim_layer.png", "sim_worst.png") if n in files)
    document = {"format": SIM_FORMAT, "version": 1, "mslice_version": __version__, "job": title,
                "interaction": model or "camera", "settings": settings, **sim.report,
                "files": {"runs": names, "pictures": pictures}}
    files["sim.json"] = dumps_json(document)
    job["simulation"] = {"report": "sim.json", "mode": sim.report["mode"], "seed": sim.report["seed"],
                         "runs": names, "pictures": pictures}
    job["files"] = sorted(set(job.get("files", [])) | set(files) | {"job.json"})
    files["job.json"] = dumps_json(job)
    return files


