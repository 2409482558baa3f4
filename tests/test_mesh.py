"""Reading, repairing and placing meshes: what is repaired, what is refused, and why."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
import trimesh
from shapely.geometry import box

from mslice.errors import MsliceError
from mslice.slicing import place, repair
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


def test_a_large_hole_is_refused():
    cube = trimesh.creation.box((10, 10, 10))
    v, f = arrays(cube)
    # Drop both triangles of the +z face.
    top = np.flatnonzero(np.all(v[f][:, :, 2] > 4.9, axis=1))
    with pytest.raises(MsliceError, match=r"open surface that cannot be closed: a hole near \(0.000, 0.000, 5.000\) spans 100.0 mm\^2, 20% of the surface"):
        repair(v, np.delete(f, top, axis=0))


def test_non_manifold_edges_are_refused():
    v, f = arrays(trimesh.creation.box((10, 10, 10)))
    fin = np.vstack([v, [[0, 0, 20]]])
    with pytest.raises(MsliceError, match="shared by more than two triangles"):
        repair(fin, np.vstack([f, [[f[0, 0], f[0, 1], 8]]]))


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
