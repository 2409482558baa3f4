"""Wall loops measured against the outline they come from."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import LinearRing, MultiPolygon, Polygon, box

from mslice.slicing import Layer
from mslice.slicing import plan_walls, wall_rings

from conftest import extrude, l_shape, layers_of, square_with_hole_and_island


def layer_of(shape, index=0, z=0.4, height=0.4) -> Layer:
    geoms = list(getattr(shape, "geoms", [shape]))
    return Layer(index=index, z=z, height=height, outline=MultiPolygon(geoms))


def signed_area(points: np.ndarray) -> float:
    return Polygon(points).area * (1 if LinearRing(points).is_ccw else -1)


def sample(points: np.ndarray, step: float = 0.25) -> np.ndarray:
    ring = LinearRing(points)
    return np.array([ring.interpolate(s).coords[0] for s in np.arange(0.0, ring.length, step)])


def distances_to_outline(points: np.ndarray, outline) -> np.ndarray:
    return shapely.distance(shapely.points(points), outline.boundary)


def test_rectangle_walls_sit_at_half_bead_steps():
    outline = box(0, 0, 100, 60)
    w = 1.0
    rings, warnings = wall_rings(layer_of(outline), bead_width=w, walls=3)
    assert warnings == []
    assert [(wall, hole) for _, wall, hole, _ in rings] == [(0, False), (1, False), (2, False)]
    for _, wall, _, points in rings:
        d = distances_to_outline(sample(points), outline)
        assert d.min() == pytest.approx((wall + 0.5) * w, abs=0.01)
        assert d.max() == pytest.approx((wall + 0.5) * w, abs=0.01)
        assert signed_area(points) > 0
        assert LinearRing(points).is_simple
        inset = (wall + 0.5) * w
        assert LinearRing(points).length == pytest.approx(2 * (100 - 2 * inset) + 2 * (60 - 2 * inset), abs=1e-9)


def test_consecutive_walls_are_one_bead_apart_on_an_l_shape():
    outline = l_shape()
    w = 0.8
    rings, _ = wall_rings(layer_of(outline), bead_width=w, walls=3)
    assert len(rings) == 3
    for (_, _, _, outer), (_, _, _, inner) in zip(rings, rings[1:]):
        gaps = shapely.distance(shapely.points(sample(inner)), LinearRing(outer))
        assert gaps.min() == pytest.approx(w, abs=0.01)
        assert np.median(gaps) == pytest.approx(w, abs=0.01)
    # Wall 0 keeps half a bead from the outline everywhere, and exactly that along the edges.
    d = distances_to_outline(sample(rings[0][3]), outline)
    assert d.min() == pytest.approx(w / 2, abs=0.01)
    assert np.median(d) == pytest.approx(w / 2, abs=0.01)
    # The reflex corner keeps its mitre: the loop vertex lies on the bisector, w/2 * sqrt(2) from the corner.
    corner = np.linalg.norm(rings[0][3] - (20.0, 20.0), axis=1).min()
    assert corner == pytest.approx(w / 2 * math.sqrt(2), abs=1e-6)


def test_holes_run_clockwise_and_islands_in_holes_are_islands():
    rings, _ = wall_rings(layer_of(square_with_hole_and_island()), bead_width=1.0, walls=2)
    summary = sorted((island, wall, hole) for island, wall, hole, _ in rings)
    # island 0: the frame (20 mm wide: two walls outside, two along the hole); island 1: the square in the hole
    assert len({island for island, _, _, _ in rings}) == 2
    frame = [r for r in rings if abs(signed_area(r[3])) > 3000 or r[2]]
    assert sorted((wall, hole) for _, wall, hole, _ in frame) == [(0, False), (0, True), (1, False), (1, True)]
    for _, wall, hole, points in rings:
        assert (signed_area(points) < 0) == hole
    hole_loops = [r for r in rings if r[2]]
    assert LinearRing(hole_loops[0][3]).length == pytest.approx(4 * (60 + 2 * (hole_loops[0][1] + 0.5)), abs=1e-6)
    assert len(summary) == 6


def test_fewer_walls_where_only_one_fits_and_a_warning_below_one_bead():
    w = 1.0
    strip = box(0, 0, 1.6, 30)  # wider than one bead, narrower than two
    rings, warnings = wall_rings(layer_of(strip), bead_width=w, walls=3)
    assert [(wall, hole) for _, wall, hole, _ in rings] == [(0, False)]
    assert warnings == []

    body = box(0, 0, 40, 20).union(box(40, 9.7, 55, 10.3))  # a 0.6 mm fin, 15 mm long
    rings, warnings = wall_rings(layer_of(body, index=7), bead_width=w, walls=2)
    assert len(warnings) == 1
    warning = warnings[0]
    assert warning.layer == 7
    assert 40 <= warning.x <= 55 and 9.7 <= warning.y <= 10.3
    assert "0.6" in warning.message and "narrower than one bead" in warning.message
    # The body keeps both walls.
    assert sorted(wall for _, wall, _, _ in rings) == [0, 1]


def test_a_layer_too_thin_for_any_wall_is_reported():
    walls, warnings = plan_walls([layer_of(box(0, 0, 0.5, 20), index=3)], bead_width=1.0, walls=2)
    assert walls[0].loops == ()
    assert any(w.layer == 3 and "no wall fits" in w.message for w in warnings)
    assert any("narrower than one bead" in w.message for w in warnings)


def test_layer_tops_and_heights():
    layers = layers_of(extrude(box(0, 0, 10, 10), 10.0), layer_height=0.2, first_layer_height=0.3)
    assert len(layers) == 49
    assert layers[0].z == pytest.approx(0.3) and layers[0].height == pytest.approx(0.3)
    assert all(l.height == pytest.approx(0.2) for l in layers[1:])
    assert np.diff([l.z for l in layers]) == pytest.approx(np.full(48, 0.2))
    assert layers[-1].z == pytest.approx(9.9)
    assert all(l.outline.area == pytest.approx(100.0) for l in layers)


def seams_by(walls, wall=0, hole=False):
    return np.array([[l.seam for l in lw.loops if l.wall == wall and l.hole == hole][0] for lw in walls])


def test_aligned_seams_stay_on_the_concave_corner():
    layers = layers_of(extrude(l_shape(), 4.0))
    walls, _ = plan_walls(layers, bead_width=1.0, walls=2, seam="aligned", seam_stagger=0.0)
    seams = seams_by(walls)
    # The L is centred on the floor origin: its reflex corner (20, 20) lands at (-10, -5), the mitre half a bead inside.
    assert seams == pytest.approx(np.tile([-10.5, -5.5], (len(walls), 1)), abs=1e-9)


def test_rear_seam_is_the_back_middle():
    layers = layers_of(extrude(box(-20, -10, 20, 10), 2.0))
    walls, _ = plan_walls(layers, bead_width=1.0, walls=1, seam="rear")
    assert seams_by(walls) == pytest.approx(np.tile([0.0, 9.5], (len(walls), 1)), abs=1e-9)


def test_staggered_seams_move_along_the_loop():
    layers = layers_of(extrude(box(-20, -10, 20, 10), 1.0))
    walls, _ = plan_walls(layers, bead_width=1.0, walls=3, seam="rear", seam_stagger=4.0)
    outer, middle, inner = (seams_by(walls, wall=k)[0] for k in range(3))
    assert outer == pytest.approx([0.0, 9.5])
    # Counter-clockwise along the rear edge means towards -x.
    assert middle == pytest.approx([-4.0, 8.5])
    assert inner == pytest.approx([-8.0, 7.5])


def test_nearest_seam_starts_where_the_nozzle_is():
    layers = layers_of(extrude(square_with_hole_and_island(), 1.2))
    walls, _ = plan_walls(layers, bead_width=1.0, walls=2, seam="nearest", seam_stagger=0.0)
    for lw in walls[1:]:
        for before, loop in zip(lw.loops, lw.loops[1:]):
            d = np.linalg.norm(loop.points - before.seam, axis=1).min()
            ring = LinearRing(loop.points)
            assert np.linalg.norm(loop.seam - before.seam) == pytest.approx(ring.distance(shapely.Point(before.seam)), abs=1e-9)
            assert np.linalg.norm(loop.seam - before.seam) <= d + 1e-9


def test_random_seams_are_seeded():
    layers = layers_of(extrude(box(0, 0, 30, 30), 4.0))
    a, _ = plan_walls(layers, bead_width=1.0, walls=2, seam="random", seam_seed=5)
    b, _ = plan_walls(layers, bead_width=1.0, walls=2, seam="random", seam_seed=5)
    c, _ = plan_walls(layers, bead_width=1.0, walls=2, seam="random", seam_seed=6)
    assert np.array_equal(seams_by(a), seams_by(b))
    assert not np.allclose(seams_by(a), seams_by(c))
    assert len({tuple(np.round(s, 6)) for s in seams_by(a)}) == len(layers)


def test_seam_is_inserted_without_changing_the_loop():
    layers = layers_of(extrude(box(0, 0, 30, 30), 0.4))
    walls, _ = plan_walls(layers, bead_width=1.0, walls=1, seam="random", seam_seed=1)
    loop = walls[0].loops[0]
    assert Polygon(loop.points).area == pytest.approx(29.0**2, abs=1e-9)
    assert loop.length == pytest.approx(4 * 29.0, abs=1e-9)


@st.composite
def star_polygons(draw):
    """Random simple polygons: star-shaped around the origin, 5 to 40 vertices, 5 to 60 mm radius."""
    n = draw(st.integers(5, 40))
    angles = np.sort(np.array(draw(st.lists(st.floats(0, 2 * math.pi, exclude_max=True), min_size=n, max_size=n, unique=True))))
    radii = np.array(draw(st.lists(st.floats(5.0, 60.0), min_size=n, max_size=n)))
    points = np.round(np.column_stack([radii * np.cos(angles), radii * np.sin(angles)]), 4)
    polygon = shapely.make_valid(Polygon(points))
    parts = [p for p in shapely.get_parts(shapely.get_parts(polygon)) if isinstance(p, Polygon) and p.area > 1.0]
    assume(parts)
    return shapely.geometry.polygon.orient(max(parts, key=lambda p: p.area))


@settings(max_examples=60, deadline=None)
@given(star_polygons(), st.floats(0.3, 2.0), st.integers(1, 4))
def test_random_polygons_give_valid_walls(outline, w, walls):
    rings, warnings = wall_rings(layer_of(outline), bead_width=w, walls=walls)
    by_wall: dict[int, list[np.ndarray]] = {}
    for island, wall, hole, points in rings:
        assert island == 0
        assert len(points) >= 3
        ring = LinearRing(points)
        assert ring.is_valid and ring.is_simple
        assert (signed_area(points) < 0) == hole
        assert outline.buffer(1e-6).contains(ring)
        d = shapely.distance(shapely.points(sample(points, step=max(w, ring.length / 200))), outline.boundary)
        assert d.min() >= (wall + 0.5) * w - 1e-4
        by_wall.setdefault(wall, []).append(points)
    for wall in by_wall:
        if wall == 0:
            continue
        outer = shapely.union_all([LinearRing(p) for p in by_wall[wall - 1]])
        for points in by_wall[wall]:
            gaps = shapely.distance(shapely.points(points), outer)
            assert gaps.min() >= w - 1e-4
    assert sorted(by_wall) == list(range(len(by_wall)))
    for warning in warnings:
        assert outline.buffer(1e-6).contains(shapely.Point(warning.x, warning.y))


def test_aligned_seams_of_later_loops_sit_at_the_corner_nearest_the_last_loop_end():
    """A hollow arrow (centred on the floor: tip at x = 130, notch at x = -110). The hole is printed first, its
    seam at its sharpest corner, the tip. The outer loop's sharpest corner is its notch, 240 mm away, but its seam
    goes to its corner nearest the hole's, the tip, so that the nozzle does not cross the part between the loops;
    from layer to layer the seams stay put."""
    outer = Polygon([(-100, -20), (100, -20), (160, 0), (100, 20), (-100, 20), (-80, 0)])
    shell = outer.difference(outer.buffer(-3.0, join_style="mitre"))
    walls, _ = plan_walls(layers_of(extrude(shell, 1.2)), bead_width=1.0, walls=1, seam="aligned", seam_stagger=0.0)
    for lw in walls:
        assert [loop.hole for loop in lw.loops] in ([True, False], [False, True])
        assert np.linalg.norm(lw.loops[0].seam - lw.loops[1].seam) < 10.0
        for loop in lw.loops:
            step = np.roll(loop.points, -1, axis=0) - loop.points
            heading = np.arctan2(step[:, 1], step[:, 0])
            assert abs(math.remainder(heading[0] - heading[-1], 2 * math.pi)) > math.radians(30.0)
    outer_seams = seams_by(walls)
    assert outer_seams == pytest.approx(np.tile(outer_seams[0], (len(walls), 1)), abs=1e-9)
    assert outer_seams[0][0] > 120.0
