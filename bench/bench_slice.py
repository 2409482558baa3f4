"""Slicing speed, memory and wall accuracy: mslice beside PrusaSlicer and CuraEngine.

    python bench/bench_slice.py [--keep DIR] [--skip-peers] [--rounds 3]

Makes a ~1M-triangle torus (280 mm across, 80 mm tall: 200 layers of 0.4 mm)
and takes the bundled examples, then slices each with mslice and, in the same
run on the same files, with PrusaSlicer (classic perimeters) and CuraEngine,
all set to 0.4 mm layers, two walls of 0.9 mm beads, no infill, no top or
bottom layers, no skirt (profile `peer-compare`). Installs
the peers from Debian if they are missing (needs root).

Each slicer runs ``--rounds`` times, the three in turn, so that a noisy
machine's load falls on all of them alike. Prints per mesh: the median wall
time and the largest peak memory of each slicer, the ratio
mslice/peer, and the Hausdorff distance between mslice's wall loops and
PrusaSlicer's perimeters per layer (median and worst over layers). Targets:
on the 1M-triangle mesh mslice no slower than the faster peer; walls within
0.1 mm of PrusaSlicer's (median over layers) and 0.2 mm at worst.
mslice runs with --no-previews, so that every slicer writes its toolpaths
and nothing else.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

from measure import finish, measure, scratch  # noqa: E402  (bench/measure.py, beside this script)

ROOT = Path(__file__).resolve().parent.parent

LAYER, BEAD, NOZZLE, FILAMENT = 0.4, 0.9, 0.8, 1.75
CURA_DEFINITION = Path("/usr/share/cura/resources/definitions/fdmprinter.def.json")


def ensure_peers() -> None:
    if shutil.which("prusa-slicer") and shutil.which("CuraEngine") and CURA_DEFINITION.exists():
        return
    print("installing prusa-slicer, cura-engine and cura from Debian ...", file=sys.stderr)
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    subprocess.run(["apt-get", "update", "-qq"], check=True, env=env)
    subprocess.run(["apt-get", "install", "-y", "-qq", "prusa-slicer", "cura-engine", "cura"], check=True, env=env,
                   stdout=subprocess.DEVNULL)


def mslice_command(mesh: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "mslice", "slice", str(mesh), "-p", "peer-compare", "-o", str(out), "--no-previews", "-q"]


def prusa_command(mesh: Path, out: Path) -> list[str]:
    return [
        "prusa-slicer", "--export-gcode", "--loglevel", "1", "--dont-arrange",
        "--bed-shape", "-1500x-1500,1500x-1500,1500x1500,-1500x1500", "--max-print-height", "1000",
        "--gcode-flavor", "marlin2", "--filament-diameter", str(FILAMENT),
        "--layer-height", str(LAYER), "--first-layer-height", str(LAYER), "--nozzle-diameter", str(NOZZLE),
        "--extrusion-width", str(BEAD), "--first-layer-extrusion-width", str(BEAD),
        "--perimeter-extrusion-width", str(BEAD), "--external-perimeter-extrusion-width", str(BEAD),
        "--perimeters", "2", "--perimeter-generator", "classic",
        "--fill-density", "0%", "--top-solid-layers", "0", "--bottom-solid-layers", "0", "--solid-infill-below-area", "0",
        "--no-extra-perimeters", "--no-thin-walls", "--no-gap-fill-enabled", "--no-overhangs",
        "--skirts", "0", "--brim-width", "0", "--no-support-material",
        "--output", str(out), str(mesh),
    ]


def cura_command(mesh: Path, out: Path) -> list[str]:
    both = {"machine_nozzle_size": NOZZLE, "material_diameter": FILAMENT}
    settings = {
        "machine_center_is_zero": "true", "machine_width": 3000, "machine_depth": 3000, "machine_height": 1000,
        "layer_height": LAYER, "layer_height_0": LAYER, "line_width": BEAD, "wall_line_width": BEAD,
        "wall_line_width_0": BEAD, "wall_line_width_x": BEAD, "wall_line_count": 2, "wall_thickness": 2 * BEAD,
        "infill_sparse_density": 0, "infill_line_distance": 0, "top_layers": 0, "bottom_layers": 0,
        "initial_bottom_layers": 0, "top_bottom_thickness": 0, "adhesion_type": "none", "skirt_line_count": 0,
        "support_enable": "false", "fill_perimeter_gaps": "nowhere", "relative_extrusion": "false",
        "machine_gcode_flavor": "RepRap (Marlin/Sprinter)", **both,
    }
    command = ["CuraEngine", "slice", "-j", str(CURA_DEFINITION)]
    for key, value in settings.items():
        command += ["-s", f"{key}={value}"]
    command.append("-e0")
    for key, value in both.items():
        command += ["-s", f"{key}={value}"]
    return command + ["-l", str(mesh), "-o", str(out)]


def prusa_perimeters(gcode: Path) -> dict:
    """Extruding polylines per layer z from PrusaSlicer's G-code (absolute or relative E)."""
    import numpy as np

    layers: dict = {}
    x = y = z = e = 0.0
    relative = False
    path: list[tuple[float, float]] = []

    def flush():
        if len(path) >= 2:
            layers.setdefault(round(z, 3), []).append(np.array(path))
        path.clear()

    for line in gcode.read_text().splitlines():
        code = line.split(";", 1)[0].strip()
        if not code:
            continue
        if code.startswith("M83"):
            relative = True
        elif code.startswith("M82"):
            relative = False
        elif code.startswith("G92"):
            m = re.search(r"E([-\d.]+)", code)
            if m:
                e = float(m.group(1))
        elif code.startswith(("G0", "G1")):
            words = dict((w[0], float(w[1:])) for w in code.split()[1:] if w[0] in "XYZEF")
            nx, ny = words.get("X", x), words.get("Y", y)
            if "Z" in words and words["Z"] != z:
                flush()
                z = words["Z"]
            de = 0.0
            if "E" in words:
                de = words["E"] if relative else words["E"] - e
                e = e + words["E"] if relative else words["E"]
            if de > 1e-9 and (nx, ny) != (x, y):
                if not path:
                    path.append((x, y))
                path.append((nx, ny))
            elif (nx, ny) != (x, y):
                flush()
            x, y = nx, ny
    flush()
    return layers


def hausdorff_by_layer(job: Path, prusa_gcode: Path) -> list[float]:
    import shapely

    from mslice.io import read_walls

    walls, _ = read_walls(job / "walls.json")
    theirs = prusa_perimeters(prusa_gcode)
    distances = []
    for lw in walls:
        key = round(lw.layer.z, 3)
        if key not in theirs or not lw.loops:
            continue
        ours = shapely.MultiLineString([list(map(tuple, l.points)) + [tuple(l.points[0])] for l in lw.loops])
        other = shapely.MultiLineString(theirs[key])
        distances.append(shapely.hausdorff_distance(ours, other, densify=0.05))
    return distances


def make_torus(path: Path) -> None:
    """The ~1M-triangle torus, written by a child process so that this one stays small."""
    code = (
        "import sys, trimesh; t = trimesh.creation.torus(major_radius=100, minor_radius=40, "
        "major_sections=1000, minor_sections=500); t.apply_translation([0, 0, 40]); t.export(sys.argv[1])"
    )
    subprocess.run([sys.executable, "-c", code, str(path)], check=True)


def triangles(stl: Path) -> int:
    with stl.open("rb") as f:
        return int.from_bytes(f.read(84)[80:84], "little")


def make_meshes(work: Path) -> list[tuple[str, Path]]:
    torus_path = work / "torus-1m.stl"
    make_torus(torus_path)
    return [("torus 1M", torus_path)] + [(name, ROOT / "examples" / f"{name}.stl") for name in ("cuboid", "sword")]


def main() -> int:
    sys.path.insert(0, str(ROOT))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keep", type=Path, help="keep the meshes and outputs in this directory")
    parser.add_argument("--skip-peers", action="store_true", help="time mslice alone")
    parser.add_argument("--rounds", type=int, default=3, help="runs of each slicer, alternating (the median counts)")
    args = parser.parse_args()
    if not args.skip_peers:
        ensure_peers()
    work = scratch(args.keep, "slice")
    rows, verdicts = [], []
    for name, mesh in make_meshes(work):
        stem = mesh.stem
        job = work / f"{stem}.job"
        commands = {"mslice": mslice_command(mesh, job)}
        if not args.skip_peers:
            commands["prusa"] = prusa_command(mesh, work / f"{stem}.prusa.gcode")
            commands["cura"] = cura_command(mesh, work / f"{stem}.cura.gcode")
        runs: dict[str, list] = {slicer: [] for slicer in commands}
        for _ in range(args.rounds):  # alternately, so that the machine's load falls on every slicer alike
            for slicer, command in commands.items():
                runs[slicer].append(measure(command, work / f"{stem}.{slicer}.log"))
        layers = json.loads((job / "job.json").read_text())["layer_count"]
        row = {"mesh": name, "triangles": triangles(mesh), "layers": layers, "job": job}
        for slicer, measured in runs.items():
            row[slicer] = (statistics.median(t for t, _ in measured), max(m for _, m in measured))
        rows.append(row)
    for row in rows:
        if "prusa" in row:
            h = sorted(hausdorff_by_layer(row["job"], work / f"{row['job'].stem}.prusa.gcode"))
            row["hausdorff"] = (h[len(h) // 2], h[-1], len(h)) if h else (float("nan"), float("nan"), 0)

    print(f"\nmeasured on {os.cpu_count()} cores; median wall time (s) of {args.rounds} alternating runs and peak memory (MB) per slicer\n")
    header = "| mesh | triangles | layers | mslice s | mslice MB | Prusa s | Prusa MB | Cura s | Cura MB | mslice/Prusa | mslice/Cura | Hausdorff median | Hausdorff max |"
    print(header)
    print("|" + "---|" * (header.count("|") - 1))
    for r in rows:
        ms, mm = r["mslice"]
        if "prusa" in r:
            ps, pm = r["prusa"]
            cs, cm = r["cura"]
            hm, hx, _ = r["hausdorff"]
            print(f"| {r['mesh']} | {r['triangles']} | {r['layers']} | {ms:.2f} | {mm:.0f} | {ps:.2f} | {pm:.0f} | {cs:.2f} | {cm:.0f} | "
                  f"{ms / ps:.2f} | {ms / cs:.2f} | {hm:.3f} | {hx:.3f} |")
        else:
            print(f"| {r['mesh']} | {r['triangles']} | {r['layers']} | {ms:.2f} | {mm:.0f} | - | - | - | - | - | - | - | - |")
    big = rows[0]
    if "prusa" in big:
        fastest = min(big["prusa"][0], big["cura"][0])
        verdicts.append(("speed: mslice no slower than the faster peer on the 1M mesh",
                         big["mslice"][0] <= fastest, f"{big['mslice'][0]:.2f} s vs {fastest:.2f} s"))
        for r in rows:
            hm, hx, n = r["hausdorff"]
            verdicts.append((f"walls vs PrusaSlicer on {r['mesh']}: median <= 0.1 mm, worst <= 0.2 mm ({n} layers)",
                             hm <= 0.1 and hx <= 0.2, f"{hm:.3f} / {hx:.3f} mm"))
    return finish(verdicts, work, args.keep)


if __name__ == "__main__":
    sys.exit(main())
