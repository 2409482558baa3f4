"""Reading, repairing and placing meshes: what is repaired, what is refused, and why."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
import trimesh
from shapely.geometry import box

from mslice.errors import MsliceError
from mslice.slicing import place, repair, slice_solid
from mslice.io import read_mesh

from conftest import EXAMPLES

FLOOR = box(-1220, -910, 1220, 910)


def arrays(mesh: trimesh.Trimesh):
    return np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)


def sphere():
    return trimesh.creation.icosphere(subdivisions=3, radius=10.0)


def test_a_closed_mesh_needs_no_repair():
    repaired = repair(*arrays(sphere()))
    assert repaired.repairs == ()
    assert len(repaired.faces) == 1280


def test_triangle_soup_is_welded():
    data = read_mesh(EXAMPLES / "cuboid.stl")
    assert len(data.vertices) == 3 * len(data.faces)
    repaired = repair(data.vertices, data.faces)
    assert len(repaired.vertices) == 16
    assert repaired.repairs == ()


@pytest.mark.parametrize("hashing", ["high bits alike", "all alike"])
def test_welding_survives_hash_collisions(monkeypatch, hashing):
    """Vertices whose hashes collide (in the high bits the fast grouping sorts by, or wholly) still weld to the
    same surface: the groups are checked and made again the slower way."""
    from mslice.slicing import mesh

    data = read_mesh(EXAMPLES / "sword.stl")
    honest = repair(data.vertices, data.faces)
    # Small distinct numbers: their high bits all alike. Or one number for every vertex.
    planted = {"high bits alike": lambda keys: np.unique(keys, axis=0, return_inverse=True)[1].astype(np.uint64).ravel(),
               "all alike": lambda keys: np.zeros(len(keys), dtype=np.uint64)}
    monkeypatch.setattr(mesh, "_hash_rows", planted[hashing])
    welded = repair(data.vertices, data.faces)
    assert len(welded.vertices) == len(honest.vertices) == 52
    assert np.array_equal(np.sort(welded.vertices[welded.faces].reshape(len(welded.faces), -1), axis=0),
                          np.sort(honest.vertices[honest.faces].reshape(len(honest.faces), -1), axis=0))
    assert welded.manifold.volume() == pytest.approx(honest.manifold.volume(), rel=1e-12)


def test_inside_out_is_turned_and_reported():
    v, f = arrays(sphere())
    repaired = repair(v, f[:, ::-1])
    assert repaired.repairs == ("the surface was inside out: turned all normals outward",)
    solid = place(repaired, floor=FLOOR, z_travel=100)
    assert solid.volume == pytest.approx(trimesh.Trimesh(v, f).volume, rel=1e-9)


def test_inconsistent_winding_is_fixed():
    v, f = arrays(sphere())
    f = f.copy()
    f[::5] = f[::5, ::-1]
    repaired = repair(v, f)
    assert repaired.repairs == (f"flipped {len(f[::5])} triangles to make the winding consistent",)
    assert trimesh.Trimesh(repaired.vertices, repaired.faces).is_winding_consistent


def test_duplicate_and_degenerate_triangles_are_removed():
    v, f = arrays(sphere())
    f = np.vstack([f, f[:3], [[0, 0, 1]]])
    repaired = repair(v, f)
    assert repaired.repairs == ("removed 1 degenerate triangles", "removed 3 duplicate triangles")
    assert len(repaired.faces) == 1280


def test_a_small_hole_is_filled():
    v, f = arrays(sphere())
    repaired = repair(v, f[1:])
    assert repaired.repairs == ("filled 1 hole in the surface",)
    mesh = trimesh.Trimesh(repaired.vertices, repaired.faces)
    assert mesh.is_watertight
    assert mesh.volume == pytest.approx(trimesh.Trimesh(v, f).volume, rel=1e-3)


def sections_of(vertices, faces, layer_height=1.0):
    """Layers and warnings of an imperfect mesh, sliced as mslice slices it."""
    solid = place(repair(vertices, faces), floor=FLOOR, z_travel=100)
    return slice_solid(solid, layer_height=layer_height, first_layer_height=layer_height, simplify_tolerance=0.0)


def test_a_box_open_at_the_top_is_sliced_as_the_walls_it_has():
    """A hole too large to fill (the whole top face): every layer's section is still a closed square."""
    v, f = arrays(trimesh.creation.box((10, 10, 10)))
    top = np.flatnonzero(np.all(v[f][:, :, 2] > 4.9, axis=1))
    repaired = repair(v, np.delete(f, top, axis=0))
    assert repaired.manifold is None
    assert repaired.repairs[-1].startswith("not a closed solid (4 open boundary edges, first near (")
    layers, warnings = sections_of(v, np.delete(f, top, axis=0))
    assert len(layers) == 10 and warnings == ()
    assert [layer.outline.area for layer in layers] == pytest.approx([100.0] * 10)


def test_non_manifold_edges_slice_with_the_open_fins_left_out_and_said():
    """Two fin triangles on edges of a box (three triangles share each): one sticks out sideways from a vertical edge,
    its cut an open piece left out of every layer, said with its place; the other rises 15 mm above the top, and the
    layers above the box, which hold only it, are not printed."""
    v, f = arrays(trimesh.creation.box((10, 10, 10)))
    bottom, top = (int(np.flatnonzero(np.all(v == corner, axis=1))[0]) for corner in ([-5, -5, -5], [-5, -5, 5]))
    high = [int(k) for k in f[0, :2]]
    vertices = np.vstack([v, [[-12.0, -12.0, 0.0], [0.0, 0.0, 20.0]]])
    faces = np.vstack([f, [[bottom, top, 8], [high[0], high[1], 9]]])
    repaired = repair(vertices, faces)
    assert repaired.manifold is None and "2 edges shared by more than two triangles" in repaired.repairs[-1]
    layers, warnings = sections_of(vertices, faces)
    assert len(layers) == 10
    assert [layer.outline.area for layer in layers] == pytest.approx([100.0] * 10)
    pieces = [w for w in warnings if "an open piece of the section" in w.message]
    assert [w.layer for w in pieces] == list(range(10))
    # On the fin's diagonal plane, outside the box (placed with the whole mesh centred: the box spans x -1.5 to 8.5).
    assert all(w.x == pytest.approx(w.y) and w.x < -1.5 + 1e-9 for w in pieces)
    assert all("left out: the mesh is open there by more than print.gap_closing (2 mm)" in w.message for w in pieces)
    assert str(warnings[-1]) == ("layer 10 at (0.0, 0.0) mm: 15 layers from here up hold no closed outline (only an "
                                 "open surface): not printed")


def test_two_boxes_touching_along_an_edge_slice_as_both():
    one = trimesh.creation.box((10, 10, 10))
    other = one.copy()
    other.apply_translation([10, 10, 0])
    mesh = trimesh.util.concatenate([one, other])
    mesh.merge_vertices()
    v, f = arrays(mesh)
    layers, warnings = sections_of(v, f)
    assert warnings == () and [layer.outline.area for layer in layers] == pytest.approx([200.0] * 10)


def test_a_crack_narrower_than_the_gap_closing_is_closed_in_every_layer():
    """A side of a box split along its height by a 0.3 mm crack whose two sides were never joined, and a fin that
    keeps the mesh from being repaired whole: each layer's two chain ends 0.3 mm apart are joined."""
    v, f = arrays(trimesh.creation.box((10, 10, 10)))
    # Cut the +x face's two triangles apart: the second gets its own copies of the shared vertices, moved 0.3 mm.
    side = np.flatnonzero(np.all(np.isclose(v[f][:, :, 0], 5.0), axis=1))
    shared = sorted(set(f[side[0]]) & set(f[side[1]]))
    moved = {}
    vertices = list(v)
    for k in shared:
        moved[k] = len(vertices)
        vertices.append(v[k] + [0.0, 0.3 if v[k, 1] > 0 else -0.3, 0.0])
    faces = f.copy()
    faces[side[1]] = [moved.get(k, k) for k in f[side[1]]]
    vertices = np.array(vertices)
    vertices = np.vstack([vertices, [[0, 0, 20]]])
    faces = np.vstack([faces, [[f[0, 0], f[0, 1], len(vertices) - 1]]])
    layers, warnings = sections_of(vertices, faces)
    assert [layer.outline.area for layer in layers] == pytest.approx([100.0] * 10, abs=1.0)
    assert all(len(layer.outline.geoms) == 1 and len(layer.outline.geoms[0].interiors) == 0 for layer in layers)


def test_an_open_layer_under_closed_ones_refuses_the_part_saying_where():
    """A box whose lower half lacks one side: those layers cannot close (the gap is 10 mm), and the upper half would
    stand on them."""
    v, f = arrays(trimesh.creation.box((10, 10, 10), transform=trimesh.transformations.translation_matrix([0, 0, 5])))
    # A box made of two stacked halves: drop the lower half's +x side.
    lower = trimesh.creation.box((10, 10, 5), transform=trimesh.transformations.translation_matrix([0, 0, 2.5]))
    upper = trimesh.creation.box((10, 10, 5), transform=trimesh.transformations.translation_matrix([0, 0, 7.5]))
    lv, lf = arrays(lower)
    side = np.flatnonzero(np.all(np.isclose(lv[lf][:, :, 0], 5.0), axis=1))
    uv, uf = arrays(upper)
    vertices = np.vstack([lv, uv])
    faces = np.vstack([np.delete(lf, side, axis=0), uf + len(lv)])
    with pytest.raises(MsliceError, match=r"^layer 0 at \(5\.0, -?[0-9.]+\) mm: no closed outline can be formed"):
        sections_of(vertices, faces)


def test_a_boundary_touching_itself_is_filled_loop_by_loop():
    """Two small holes meeting at one vertex (a triangle gone from each of two faces of a finely meshed box, sharing
    only a corner): the boundary walks through that vertex twice; each loop is filled on its own, the box is closed."""
    mesh = trimesh.creation.box((10, 10, 10)).subdivide().subdivide()
    v, f = arrays(mesh)
    normals = mesh.face_normals
    corner = int(np.argmax(v.sum(axis=1)))
    around = np.flatnonzero((f == corner).any(axis=1))
    pairs = [(a, b) for a in around for b in around if normals[a][0] > 0.9 and normals[b][1] > 0.9
             and len(set(f[a]) & set(f[b])) == 1]
    repaired = repair(v, np.delete(f, pairs[0], axis=0))
    assert repaired.manifold is not None and repaired.repairs == ("filled 2 holes in the surface",)
    assert repaired.manifold.volume() == pytest.approx(1000.0, rel=1e-9)


def test_a_surface_with_no_closed_section_anywhere_is_refused():
    """Two opposite sides of a box and nothing else: every layer's cut is two open pieces 10 mm apart."""
    mesh = trimesh.creation.box((10, 10, 10))
    v, f = arrays(mesh)
    sides = np.flatnonzero(np.abs(mesh.face_normals[:, 0]) > 0.9)
    with pytest.raises(MsliceError, match=r"^no layer of the mesh holds a closed outline \(near -?5\.0, -?5\.0 mm\): it is a "
                                          r"surface open too wide to print"):
        sections_of(v, f[sides])


def test_no_volume_is_refused():
    flat = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [3, 3, 0]], float)
    faces = np.array([[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]])
    with pytest.raises(MsliceError, match="encloses no volume"):
        repair(flat, faces)


def test_placement_centres_on_the_floor_origin_and_records_the_matrix():
    v, f = arrays(trimesh.creation.box((40, 20, 10)))
    repaired = repair(v + [100, 50, 7], f)
    solid = place(repaired, floor=FLOOR, z_travel=100)
    assert solid.bounds == pytest.approx(np.array([[-20, -10, 0], [20, 10, 10]]))
    assert solid.placement == pytest.approx(np.array([[1, 0, 0, -100], [0, 1, 0, -50], [0, 0, 1, -2], [0, 0, 0, 1]]))
    homogeneous = np.column_stack([repaired.vertices, np.ones(len(repaired.vertices))])
    assert (homogeneous @ solid.placement.T)[:, :3] == pytest.approx(solid.vertices)


def test_placement_scales_rotates_and_moves():
    v, f = arrays(trimesh.creation.box((40, 20, 10)))
    solid = place(repair(v, f), floor=FLOOR, z_travel=100, scale=2.0, rotation=(0, 0, math.pi / 2), at=(300, -100))
    assert solid.bounds == pytest.approx(np.array([[280, -140, 0], [320, -60, 20]]))
    assert solid.volume == pytest.approx(8 * 40 * 20 * 10)


def test_a_part_wider_than_the_floor_says_by_how_much():
    v, f = arrays(trimesh.creation.box((2500, 100, 10)))
    with pytest.raises(MsliceError, match=r"2500.0 x 100.0 mm, larger than the projected floor \(2440.0 x 1820.0 mm\) by 60.0 mm"):
        place(repair(v, f), floor=FLOOR, z_travel=100)


def test_a_part_off_the_floor_says_by_how_much():
    v, f = arrays(trimesh.creation.box((100, 100, 10)))
    with pytest.raises(MsliceError, match=r"reaches 30.0 mm beyond the projected floor"):
        place(repair(v, f), floor=FLOOR, z_travel=100, at=(1200, 0))


def test_a_part_taller_than_the_z_travel_says_by_how_much():
    v, f = arrays(trimesh.creation.box((10, 10, 180)))
    with pytest.raises(MsliceError, match=r"180.0 mm tall, 30.0 mm more than the z travel of 150 mm"):
        place(repair(v, f), floor=FLOOR, z_travel=150)


def test_formats_read_the_same_solid(tmp_path):
    cube = trimesh.creation.box((10, 20, 30))
    volumes = {}
    for name in ("a.stl", "b.obj", "c.ply", "d.3mf"):
        cube.export(tmp_path / name)
        data = read_mesh(tmp_path / name)
        volumes[name] = place(repair(data.vertices, data.faces), floor=FLOOR, z_travel=100).volume
    cube.export(tmp_path / "e.stl", file_type="stl_ascii")
    data = read_mesh(tmp_path / "e.stl")
    volumes["e.stl"] = place(repair(data.vertices, data.faces), floor=FLOOR, z_travel=100).volume
    assert volumes == pytest.approx({k: 6000.0 for k in volumes})


@pytest.mark.parametrize(
    "name, content, message",
    [
        ("empty.stl", b"", "the file is empty"),
        ("short.stl", b"\0" * 50, "shorter than the 84-byte header"),
        ("unknown.step", b"ISO-10303-21;", "unknown mesh format '.step'"),
        ("words.obj", b"hello world\n", "holds no triangles"),
    ],
)
def test_unreadable_files(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(MsliceError, match=message):
        read_mesh(path)


def test_binary_stl_whose_count_lies(tmp_path):
    data = bytearray((EXAMPLES / "cuboid.stl").read_bytes())
    struct.pack_into("<I", data, 80, 1000)
    (tmp_path / "lie.stl").write_bytes(bytes(data))
    with pytest.raises(MsliceError, match="header says 1000 triangles but the file holds 32"):
        read_mesh(tmp_path / "lie.stl")
    (tmp_path / "cut.stl").write_bytes(bytes((EXAMPLES / "cuboid.stl").read_bytes()[:-20]))
    with pytest.raises(MsliceError, match="header says 32 triangles but the file holds 31.6"):
        read_mesh(tmp_path / "cut.stl")


def test_nan_and_infinite_coordinates(tmp_path):
    data = bytearray((EXAMPLES / "cuboid.stl").read_bytes())
    struct.pack_into("<f", data, 84 + 12, float("nan"))
    struct.pack_into("<f", data, 84 + 50 + 16, float("inf"))
    (tmp_path / "nan.stl").write_bytes(bytes(data))
    with pytest.raises(MsliceError, match="2 vertices have NaN or infinite coordinates"):
        read_mesh(tmp_path / "nan.stl")


def test_missing_file(tmp_path):
    with pytest.raises(MsliceError, match="no such file"):
        read_mesh(tmp_path / "nope.stl")


def slotted_ring(width: float, height: float = 4.0):
    """A ring 20 to 30 mm in radius whose outer wall lacks a slot ``width`` wide and 1.5 mm high at its foot, and
    a fin on the inner wall so that repair cannot close the surface first (an exported bearing, say)."""
    ring = trimesh.creation.annulus(20, 30, height, sections=256)
    ring.apply_translation((0, 0, height / 2))
    for _ in range(3):
        ring = ring.subdivide()
    c = ring.triangles_center
    slot = (np.hypot(c[:, 0], c[:, 1]) > 29.5) & (np.abs(c[:, 1]) < width / 2) & (c[:, 0] > 0) & (c[:, 2] < 1.5)
    v, f = arrays(ring)
    f = f[~slot]
    inner = int(np.argmin(np.abs(np.hypot(v[:, 0], v[:, 1]) - 20) + np.abs(v[:, 2] - 2) + np.abs(v[:, 1])))
    edge = next(face for face in f if inner in face)
    other = next(k for k in edge if k != inner)
    return np.vstack([v, [[0.0, 0.0, 2.0]]]), np.vstack([f, [[inner, other, len(v)]]])


@pytest.mark.parametrize("width, bridged", [(1.5, False), (3.0, True)])
def test_a_ring_with_a_hole_at_its_foot_is_sliced_whole(width, bridged):
    """Layer 0 (0.5 mm up) crosses the slot: its outer loop is open by the slot's width. Up to print.gap_closing
    (2 mm, as PrusaSlicer) the gap is closed silently; a wider one, a small share of the loop it closes, is closed
    straight across and said. Either way every layer is the ring, 1571 mm^2 (less the chords' sliver)."""
    layers, warnings = sections_of(*slotted_ring(width))
    assert len(layers) == 4
    assert [len(layer.outline.geoms) for layer in layers] == [1] * 4
    assert all(len(layer.outline.geoms[0].interiors) == 1 for layer in layers)
    assert [layer.outline.area for layer in layers] == pytest.approx([math.pi * (30**2 - 20**2)] * 4, rel=2e-3)
    said = [w for w in warnings if "closed straight across" in w.message]
    assert [(w.layer, round(w.x), round(w.y)) for w in said] == ([(0, 30, 0)] if bridged else [])
    if bridged:
        # The slot is cut along the wall's triangles: its edges lie within a triangle's width of +-1.5 mm.
        assert 2.0 < float(said[0].message.split()[1]) <= width


def test_an_inside_out_body_apart_is_turned_and_a_cavity_is_kept():
    """Three closed bodies: a 60 mm box; inside it a 20 mm cube facing inwards (a cavity, as modelled); beside it
    a 20 x 10 x 10 mm block facing inwards too (exported inside out). The block is turned outward and printed;
    the cavity stays a hole."""
    def body(size, at, inside_out=False):
        mesh = trimesh.creation.box(size)
        mesh.apply_translation(at)
        if inside_out:
            mesh.invert()
        return mesh

    mesh = trimesh.util.concatenate([body((60, 60, 20), (0, 0, 10)), body((20, 20, 10), (0, 0, 10), True),
                                     body((20, 10, 10), (60, 0, 5), True)])
    v, f = arrays(mesh)
    repaired = repair(v, f)
    assert repaired.repairs == ("1 of 3 bodies faced inwards without being a cavity inside another body: turned "
                                "outward",)
    layers, _ = sections_of(v, f, layer_height=2.0)
    low, middle = layers[0].outline, layers[5].outline
    assert len(low.geoms) == 2 and low.area == pytest.approx(3600 + 200)
    assert len(middle.geoms) == 1 and len(middle.geoms[0].interiors) == 1 and middle.area == pytest.approx(3600 - 400)
