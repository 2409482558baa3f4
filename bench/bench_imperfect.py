"""Imperfect meshes, as real CAD exports are: mslice's walls beside PrusaSlicer's on the same files.

    python bench/bench_imperfect.py [--keep DIR]

Builds 100 mm parts with the faults real files carry (a face missing, a fin on
an edge shared by three triangles, two bodies touching along an edge, a crack
in a side, every triangle doubled, T-junctions, a few small holes), meshes
open by more than `print.gap_closing` at some layers (a ring with a slot at
its foot, as an exported bearing; vertices on the cutting planes) and meshes
where a loop is easily lost or invented (a body exported inside out beside
the part; a cavity modelled as an inward-facing body), and the same parts
without the fault; slices each with mslice (profile `peer-compare`) and with
PrusaSlicer (classic perimeters, the same beads and layers; see
bench_slice.py). Per mesh, layer by layer: how far each slicer's walls on the
faulty mesh are from its own walls on the clean part (Hausdorff distance),
how far mslice's are from PrusaSlicer's, and whether the two print the same
number of loops enclosing the same area. Targets: wherever PrusaSlicer
prints the part, mslice prints it too, with walls within 0.1 mm of the clean
part's (median over layers) and 0.2 mm at worst; and on every layer both
print, the same number of loops as PrusaSlicer, enclosing areas within
AREA_TOLERANCE of its. Installs PrusaSlicer from Debian if missing (needs
root).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import shapely
import trimesh

from bench_slice import ensure_peers, mslice_command, prusa_command, prusa_perimeters  # noqa: E402
from measure import finish, scratch  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def box(size=(100.0, 60.0, 20.0), at=(0.0, 0.0, 10.0), subdivisions: int = 0) -> trimesh.Trimesh:
    mesh = trimesh.creation.box(size, transform=trimesh.transformations.translation_matrix(at))
    for _ in range(subdivisions):
        mesh = mesh.subdivide()
    return mesh


def arrays(mesh: trimesh.Trimesh):
    return np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)


def open_top():
    v, f = arrays(box())
    return v, f[np.asarray(box().face_normals)[:, 2] < 0.9]


def fin():
    v, f = arrays(box())
    corner = [int(np.flatnonzero(np.all(np.isclose(v, p), axis=1))[0]) for p in ([-50, -30, 0], [-50, -30, 20])]
    return np.vstack([v, [[-70.0, -50.0, 10.0]]]), np.vstack([f, [[corner[0], corner[1], len(v)]]])


def touching():
    mesh = trimesh.util.concatenate([box((50, 30, 20), (-25, -15, 10)), box((50, 30, 20), (25, 15, 10))])
    mesh.merge_vertices()
    return arrays(mesh)


def crack():
    """The +x side cut apart along its diagonal, one half moved 0.3 mm sideways, and a fin so that repair cannot
    close the surface first."""
    mesh = box()
    v, f = arrays(mesh)
    side = np.flatnonzero(np.asarray(mesh.face_normals)[:, 0] > 0.9)
    shared = sorted(set(f[side[0]]) & set(f[side[1]]))
    vertices, moved = list(v), {}
    for k in shared:
        moved[k] = len(vertices)
        vertices.append(v[k] + [0.0, 0.3 if v[k, 1] > 0 else -0.3, 0.0])
    faces = f.copy()
    faces[side[1]] = [moved.get(k, k) for k in f[side[1]]]
    vertices = np.array(vertices)
    corner = [int(np.flatnonzero(np.all(np.isclose(v, p), axis=1))[0]) for p in ([-50, -30, 0], [-50, -30, 20])]
    return np.vstack([vertices, [[-70.0, -50.0, 10.0]]]), np.vstack([faces, [[corner[0], corner[1], len(vertices)]]])


def doubled():
    v, f = arrays(box())
    return v, np.vstack([f, f[:, ::-1]])


def t_junctions():
    """The top face split at the middle of its long edges, the sides beside it not: three-way T-junctions."""
    mesh = box(subdivisions=0)
    v, f = arrays(mesh)
    top = np.flatnonzero(np.asarray(mesh.face_normals)[:, 2] > 0.9)
    keep = np.delete(f, top, axis=0)
    extra = np.array([[0.0, 30.0, 20.0], [0.0, -30.0, 20.0]])
    vertices = np.vstack([v, extra])
    corners = {tuple(p): k for k, p in enumerate(v.tolist())}
    a, b, c, d = (corners[p] for p in ((-50.0, -30.0, 20.0), (50.0, -30.0, 20.0), (50.0, 30.0, 20.0), (-50.0, 30.0, 20.0)))
    n, s = len(v), len(v) + 1
    quads = [[a, s, n], [a, n, d], [s, b, c], [s, c, n]]
    return vertices, np.vstack([keep, quads])


def small_holes():
    v, f = arrays(box(subdivisions=3))
    return v, np.delete(f, [7, 150, 301, 600], axis=0)


def one_box():
    return arrays(box())


LOST = 0.2
"""mm. A layer where PrusaSlicer's walls on the faulty mesh are farther than this from its walls on the clean part
is one it sliced wrongly (a loop lost or invented): mslice is not compared with it there, and the table says how
many such layers there are."""

AREA_TOLERANCE = 0.01
"""Largest relative difference of the area a layer's loops enclose, mslice against PrusaSlicer: both lay the same
beads, so their loops differ only by how each rounds corners and joins seams."""


def ring(slot: float = 0.0, height: float = 8.0, fin: bool = False) -> trimesh.Trimesh:
    """A ring 40 to 60 mm in radius (a bearing's outer race); its outer wall without a slot ``slot`` wide and 2 mm
    high at its foot, and a fin on its inner wall so that repair cannot close the surface first."""
    mesh = trimesh.creation.annulus(40, 60, height, sections=256)
    mesh.apply_translation((0, 0, height / 2))
    for _ in range(3):
        mesh = mesh.subdivide()
    c = mesh.triangles_center
    cut = (np.hypot(c[:, 0], c[:, 1]) > 59.5) & (np.abs(c[:, 1]) < slot / 2) & (c[:, 0] > 0) & (c[:, 2] < 2.0)
    v, f = arrays(mesh)
    f = f[~cut]
    if fin:
        inner = int(np.argmin(np.abs(np.hypot(v[:, 0], v[:, 1]) - 40) + np.abs(v[:, 2] - 4) + np.abs(v[:, 1])))
        other = next(k for k in next(face for face in f if inner in face) if k != inner)
        v, f = np.vstack([v, [[0.0, 0.0, 4.0]]]), np.vstack([f, [[inner, other, len(v)]]])
    return trimesh.Trimesh(v, f, process=False)


def slotted(slot: float):
    return lambda: arrays(ring(slot, fin=True))


def clean_ring():
    return arrays(ring())


def stacked_box(heights: np.ndarray) -> trimesh.Trimesh:
    """The 100 x 60 mm box with a row of vertices round its sides at each of ``heights`` (the first and last its
    bottom and top)."""
    corners = np.array([[-50.0, -30.0], [50.0, -30.0], [50.0, 30.0], [-50.0, 30.0]])
    vertices = np.array([[x, y, z] for z in heights for x, y in corners])
    faces = []
    for row in range(len(heights) - 1):
        for k in range(4):
            a, b = 4 * row + k, 4 * row + (k + 1) % 4
            faces += [[a, b, b + 4], [a, b + 4, a + 4]]
    top = 4 * (len(heights) - 1)
    faces += [[0, 2, 1], [0, 3, 2], [top, top + 1, top + 2], [top, top + 2, top + 3]]
    return trimesh.Trimesh(vertices, np.array(faces), process=False)


def on_the_planes():
    """The box with a vertex on every layer's cutting plane (rows 0.4 mm apart from 0.2 mm up: the mid-heights of
    0.4 mm layers), and a fin so that it is sliced section by section."""
    v, f = arrays(stacked_box(np.concatenate([[0.0], np.arange(0.2, 20.0, 0.4), [20.0]])))
    corner = [int(np.flatnonzero(np.all(np.isclose(v, p), axis=1))[0]) for p in ([-50, -30, 0], [-50, -30, 0.2])]
    return np.vstack([v, [[-70.0, -50.0, 0.1]]]), np.vstack([f, [[corner[0], corner[1], len(v)]]])


def inside_out_beside():
    """The box, and beside it a 30 x 20 x 10 mm block whose triangles all face inwards."""
    block = box((30.0, 20.0, 10.0), (75.0, 0.0, 5.0))
    block.invert()
    return arrays(trimesh.util.concatenate([box(), block]))


def block_beside():
    return arrays(trimesh.util.concatenate([box(), box((30.0, 20.0, 10.0), (75.0, 0.0, 5.0))]))


def cavity():
    """The box with a 40 x 20 x 10 mm hollow inside it, modelled as an inward-facing body (its floor and ceiling off
    the cutting planes: a face lying in one goes to the side above in mslice, below in PrusaSlicer)."""
    hollow = box((40.0, 20.0, 10.0), (0.0, 0.0, 10.1))
    hollow.invert()
    return arrays(trimesh.util.concatenate([box(), hollow]))


def two_boxes():
    return arrays(trimesh.util.concatenate([box((50, 30, 20), (-25, -15, 10)), box((50, 30, 20), (25, 15, 10))]))


MESHES = {"open top": (open_top, one_box), "fin (non-manifold edge)": (fin, one_box),
          "bodies touching along an edge": (touching, two_boxes), "0.3 mm crack and a fin": (crack, one_box),
          "every triangle doubled": (doubled, one_box), "T-junctions": (t_junctions, one_box),
          "four small holes": (small_holes, one_box),
          "ring, 1.5 mm slot at its foot, a fin": (slotted(1.5), clean_ring),
          "ring, 4 mm slot at its foot, a fin": (slotted(4.0), clean_ring),
          "a vertex on every cutting plane, a fin": (on_the_planes, one_box),
          "a block beside it exported inside out": (inside_out_beside, block_beside),
          "a cavity modelled as an inward body": (cavity, cavity)}
"""Each faulty mesh, and the clean part it stands for."""


def write(path: Path, vertices, faces) -> Path:
    trimesh.Trimesh(vertices, faces, process=False).export(path)
    return path


def ours(job: Path) -> dict:
    """mslice's wall loops per layer height (mm, to 1 um), as shapely lines, in the mesh file's own coordinates
    (PrusaSlicer keeps them; mslice centres the part on the floor, and job.json says by how much)."""
    from mslice.io import read_walls

    walls, _ = read_walls(job / "walls.json")
    placement = np.array(json.loads((job / "job.json").read_text())["placement"])
    shift = placement[:2, 3]
    return {round(lw.layer.z, 3): shapely.MultiLineString([np.vstack([l.points, l.points[:1]]) - shift for l in lw.loops])
            for lw in walls if lw.loops}


def theirs(gcode: Path) -> dict:
    """PrusaSlicer's perimeters per layer height, as shapely lines."""
    return {z: shapely.MultiLineString(paths) for z, paths in prusa_perimeters(gcode).items()}


def apart(one: dict, other: dict) -> tuple[float, float, int]:
    """Median and largest Hausdorff distance (mm) over the layers both hold, and how many those are."""
    h = sorted(shapely.hausdorff_distance(one[z], other[z], densify=0.05) for z in set(one) & set(other))
    return (h[len(h) // 2], h[-1], len(h)) if h else (float("nan"), float("nan"), 0)


def loops_and_areas(one: dict, other: dict, trusted) -> tuple[int, float, int]:
    """Over the layers both hold where ``trusted(z)`` (PrusaSlicer's walls there are its clean part's): on how many
    the number of loops differs, the largest relative difference of the area they enclose, and how many layers
    there are."""
    def area(lines) -> float:
        total = 0.0
        for line in lines.geoms:
            xy = np.asarray(line.coords)
            total += abs(0.5 * float(np.dot(xy[:, 0], np.roll(xy[:, 1], -1)) - np.dot(xy[:, 1], np.roll(xy[:, 0], -1))))
        return total

    common = sorted(z for z in set(one) & set(other) if trusted(z))
    counts = sum(len(one[z].geoms) != len(other[z].geoms) for z in common)
    worst = max((abs(area(one[z]) - area(other[z])) / max(area(other[z]), 1e-9) for z in common), default=0.0)
    return counts, worst, len(common)


def slice_both(mesh: Path, work: Path) -> tuple[dict | None, dict | None, str]:
    """Both slicers' walls of ``mesh`` (None where one refused it) and what mslice said of the mesh."""
    job, gcode = work / f"{mesh.stem}.job", work / f"{mesh.stem}.prusa.gcode"
    done = subprocess.run(mslice_command(mesh, job), capture_output=True, text=True)
    peer = subprocess.run(prusa_command(mesh, gcode), capture_output=True, text=True)
    if done.returncode:
        said = done.stderr.strip().splitlines()[-1]
    else:
        record = json.loads((job / "job.json").read_text())
        said = "; ".join(record["source"]["repairs"]) or "no repair"
        said += f"; {len(record['warnings'])} warnings" if record["warnings"] else ""
    return (None if done.returncode else ours(job)), (None if peer.returncode else theirs(gcode)), said


def main() -> int:
    sys.path.insert(0, str(ROOT))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keep", type=Path, help="keep the meshes and outputs in this directory")
    args = parser.parse_args()
    ensure_peers()
    work = scratch(args.keep, "imperfect")
    rows, verdicts = [], []
    for k, (name, (faulty, clean)) in enumerate(MESHES.items()):
        clean_ours, clean_theirs, _ = slice_both(write(work / f"clean{k}.stl", *clean()), work)
        mine, peer, said = slice_both(write(work / f"mesh{k}.stl", *faulty()), work)
        row = {"mesh": name, "said": said, "ours": mine, "theirs": peer}
        row["to clean (mslice)"] = apart(mine, clean_ours) if mine else None
        row["to clean (Prusa)"] = apart(peer, clean_theirs) if peer else None
        row["to Prusa"] = apart(mine, peer) if mine and peer else None
        wrong = {z for z in (peer or {}) if clean_theirs and z in clean_theirs
                 and shapely.hausdorff_distance(peer[z], clean_theirs[z], densify=0.05) > LOST}
        trusted = {z for z in (peer or {}) if clean_theirs and z in clean_theirs} - wrong
        row["loops"] = loops_and_areas(mine, peer, trusted.__contains__) if mine and peer else None
        row["peer lost"] = len(wrong)
        rows.append(row)
    print("\nHausdorff distances per layer (mm): median / worst, over the layers compared\n")
    print("| mesh | mslice layers | mslice to clean part | PrusaSlicer layers | PrusaSlicer to clean part | mslice to "
          "PrusaSlicer | layers with other loop counts / worst area difference | what mslice said |")
    print("|---|---|---|---|---|---|---|---|")

    def cell(value):
        return "-" if value is None else f"{value[0]:.3f} / {value[1]:.3f} ({value[2]})"

    def loops(value, lost):
        sliced_wrong = f" (PrusaSlicer wrong on {lost} more)" if lost else ""
        return "-" if value is None else f"{value[0]} of {value[2]} / {100 * value[1]:.2f} %{sliced_wrong}"

    for r in rows:
        print(f"| {r['mesh']} | {len(r['ours']) if r['ours'] else 'refused'} | {cell(r['to clean (mslice)'])} | "
              f"{len(r['theirs']) if r['theirs'] else 'refused'} | {cell(r['to clean (Prusa)'])} | {cell(r['to Prusa'])} | "
              f"{loops(r['loops'], r['peer lost'])} | {r['said']} |")
        if r["theirs"]:
            verdicts.append((f"{r['mesh']}: sliced where PrusaSlicer slices", r["ours"] is not None,
                             "sliced" if r["ours"] else "refused"))
        if r["ours"]:
            median, worst, count = r["to clean (mslice)"]
            verdicts.append((f"{r['mesh']}: walls within 0.1 mm (median) and 0.2 mm (worst) of the clean part's",
                             median <= 0.1 and worst <= 0.2, f"{median:.3f} / {worst:.3f} mm over {count} layers"))
        if r["loops"]:
            differ, area, count = r["loops"]
            verdicts.append((f"{r['mesh']}: PrusaSlicer's loop count on every layer, areas within "
                             f"{100 * AREA_TOLERANCE:g} %", differ == 0 and area <= AREA_TOLERANCE,
                             f"{differ} of {count} layers differ, areas by {100 * area:.2f} % at most"))
    return finish(verdicts, work, args.keep)


if __name__ == "__main__":
    sys.exit(main())
