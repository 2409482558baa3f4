"""Validate, repair and place a mesh: triangle arrays in, a solid on the floor out.

``repair`` merges a triangle soup into a connected surface and fixes what can
be fixed without guessing (duplicate and degenerate triangles, inconsistent
winding, small holes, an inside-out surface), saying what it did. A surface
it cannot close (edges shared by more than two triangles, a boundary that
touches itself, a hole too large to fill) is kept and said so: it is sliced
layer by layer, as PrusaSlicer slices such files, and only a layer where no
closed outline can be formed refuses the part. ``place`` scales, rotates and
moves the solid onto the floor and checks it against the projected floor
area and the z travel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import manifold3d
import numpy as np
import shapely

from ..constants import FLAT_VOLUME
from ..errors import MsliceError
from .sections import signed_volume

MAX_HOLE_FRACTION = 0.02
"""A hole is filled only if its patch is at most this fraction of the surface area."""


@dataclass(frozen=True, eq=False)
class MeshData:
    """Triangles as read from a file, before any repair.

    vertices : (n, 3) float32 (binary STL) or float64, the file's own coordinates
    faces : (m, 3) int64 indices into ``vertices``
    sha256 : digest of the file's bytes
    """

    vertices: np.ndarray
    faces: np.ndarray
    sha256: str


@dataclass(frozen=True, eq=False)
class RepairedMesh:
    """A consistently wound, outward-facing triangle surface: closed, unless ``manifold`` is None.

    vertices : (n, 3) float64;  faces : (m, 3) int64;  repairs : what was changed, in words.
    manifold : the same surface as a ``manifold3d.Manifold``; None where repair could not close it (the surface
    is then sliced layer by layer, its sections chained into closed outlines).
    """

    vertices: np.ndarray
    faces: np.ndarray
    manifold: manifold3d.Manifold | None
    repairs: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class Solid:
    """A placed solid: floor coordinates, lowest point at z = 0.

    placement : (4, 4) float64 mapping the file's coordinates to the floor's.
    manifold : the same surface as a ``manifold3d.Manifold``, ready to slice; None for a surface that is not
    closed (sliced section by section).
    """

    vertices: np.ndarray
    faces: np.ndarray
    placement: np.ndarray
    manifold: manifold3d.Manifold | None
    volume: float

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3): lowest and highest corner."""
        return np.array([self.vertices.min(axis=0), self.vertices.max(axis=0)])


def repair(vertices: np.ndarray, faces: np.ndarray) -> RepairedMesh:
    """Make a closed solid of a triangle mesh, or raise :class:`MsliceError` saying why not."""
    repairs: list[str] = []
    # Welding a triangle soup is how every STL is read, not a repair worth reporting.
    vertices, faces = _merge_vertices(vertices, faces)

    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    if not keep.all():
        repairs.append(f"removed {int((~keep).sum())} degenerate triangles")
        faces = faces[keep]
    # Doubled triangles first: manifold3d takes a surface and its doubled copy as a closed solid of no volume.
    _, first = _unique_rows(np.sort(faces, axis=1), len(vertices), return_index=True)
    if len(first) < len(faces):
        repairs.append(f"removed {len(faces) - len(first)} duplicate triangles")
        faces = faces[np.sort(first)]
    if len(faces) < 4:
        raise MsliceError(f"only {len(faces)} distinct triangles: the surface encloses no volume")

    solid, _ = _manifold(vertices, faces)
    if solid is None:
        vertices, faces = _close_and_orient(vertices, faces, repairs)
        solid, _ = _manifold(vertices, faces)
        if solid is None:
            return _open_surface(vertices, faces, repairs)

    volume = solid.volume()
    scale = float(np.ptp(vertices, axis=0).max())
    if abs(volume) <= FLAT_VOLUME * scale**3:
        raise MsliceError("the surface encloses no volume (flat or folded onto itself)")
    if volume < 0:
        faces = faces[:, ::-1].copy()
        solid, _ = _manifold(vertices, faces)
        repairs.append("the surface was inside out: turned all normals outward")
    if len(solid.decompose()) > 1:
        faces, turned, bodies = _orient_bodies(vertices, faces)
        if turned:
            solid, _ = _manifold(vertices, faces)
            repairs.append(f"{turned} of {bodies} bodies faced inwards without being a cavity inside another body: "
                           "turned outward")
    return RepairedMesh(vertices=vertices, faces=faces, manifold=solid, repairs=tuple(repairs))


CAVITY_POINTS = 16
"""Points of an inside-out body tested for standing inside another body: all of them must, for it to be a cavity."""


def _orient_bodies(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Each closed body of the surface facing out, unless it is a cavity: a body whose triangles face inwards is
    turned unless it stands inside another body (winding number 1 about each of CAVITY_POINTS of its corners), where
    it is a hollow modelled as such. Sliced as it was, an inside-out body standing apart would be left out of every layer. The
    faces, how many bodies were turned, and how many there are."""
    label = _bodies(faces, len(vertices))
    count = int(label.max()) + 1
    volumes = np.array([signed_volume(vertices, faces[label == k]) for k in range(count)])
    outward = faces[np.isin(label, np.flatnonzero(volumes > 0))]
    turned = 0
    faces = faces.copy()
    for k in np.flatnonzero(volumes < 0):
        own = label == k
        corners = np.unique(faces[own])
        points = vertices[corners[np.linspace(0, len(corners) - 1, min(len(corners), CAVITY_POINTS)).astype(int)]]
        if min(abs(_winding_number(vertices, outward, p)) for p in points) < 0.5:
            faces[own] = faces[own][:, ::-1]
            turned += 1
    return faces, turned, count


def _bodies(faces: np.ndarray, vertex_count: int) -> np.ndarray:
    """The connected body each face belongs to, numbered from 0 (union-find by pointer jumping over the edges)."""
    parent = np.arange(vertex_count)
    a, b = faces[:, [0, 1, 2]].ravel(), faces[:, [1, 2, 0]].ravel()
    while True:
        low = np.minimum(parent[a], parent[b])
        before = parent.copy()
        np.minimum.at(parent, parent[a], low)
        np.minimum.at(parent, parent[b], low)
        while not np.array_equal(parent, parent[parent]):
            parent = parent[parent]
        if np.array_equal(parent, before):
            break
    _, label = np.unique(parent[faces[:, 0]], return_inverse=True)
    return label.reshape(-1)


def _winding_number(vertices: np.ndarray, faces: np.ndarray, point: np.ndarray) -> float:
    """How many times the triangles wind round ``point``: their solid angles seen from it over 4 pi (van Oosterom
    and Strackee's formula), 1 inside a closed outward surface, 0 outside."""
    if len(faces) == 0:
        return 0.0
    a, b, c = (vertices[faces[:, k]] - point for k in range(3))
    la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
    det = np.einsum("ij,ij->i", a, np.cross(b, c))
    div = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", b, c) * la \
        + np.einsum("ij,ij->i", c, a) * lb
    return float(2.0 * np.arctan2(det, div).sum() / (4.0 * math.pi))


def _manifold(vertices: np.ndarray, faces: np.ndarray) -> tuple[manifold3d.Manifold | None, str]:
    """The mesh as a manifold, or None and manifold3d's reason (3.x reports it as a status, 4.x raises it)."""
    try:
        solid = manifold3d.Manifold(manifold3d.Mesh64(vert_properties=vertices, tri_verts=faces.astype(np.uint64)))
    except manifold3d.ManifoldError as exc:
        return None, str(exc)
    if solid.status() != manifold3d.Error.NoError:
        return None, solid.status().name
    return solid, ""


def _close_and_orient(vertices: np.ndarray, faces: np.ndarray, repairs: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """The slow path, for a mesh manifold3d refused: winding, and holes where the surface allows filling them."""
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = _unique_rows(edges, len(vertices), return_counts=True)
    faces, flipped = _fix_winding(vertices, faces)
    if flipped:
        repairs.append(f"flipped {flipped} triangles to make the winding consistent")
    if (counts == 1).any() and not (counts > 2).any():
        try:
            vertices, faces, filled = _fill_holes(vertices, faces)
        except MsliceError:
            return vertices, faces
        repairs.append(f"filled {filled} hole{'s' * (filled != 1)} in the surface")
    return vertices, faces


def _open_surface(vertices: np.ndarray, faces: np.ndarray, repairs: list[str]) -> RepairedMesh:
    """A surface that repair could not close: kept for slicing layer by layer (:mod:`mslice.slicing.sections`),
    turned outward if it faces in, with what is wrong with it said where."""
    volume = signed_volume(vertices, faces)
    scale = float(np.ptp(vertices, axis=0).max())
    if abs(volume) <= FLAT_VOLUME * scale**3:
        raise MsliceError("the surface encloses no volume (flat, folded onto itself, or open wide)")
    if volume < 0:
        faces = faces[:, ::-1].copy()
        repairs.append("the surface was inside out: turned all normals outward")
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, first, counts = _unique_rows(edges, len(vertices), return_index=True, return_counts=True)
    problems = []
    for what, bad in (("edges shared by more than two triangles", counts > 2), ("open boundary edges", counts == 1)):
        if bad.any():
            x, y, z = vertices[edges[first[np.argmax(bad)], 0]]
            problems.append(f"{int(bad.sum())} {what}, first near ({x:.3f}, {y:.3f}, {z:.3f})")
    repairs.append(f"not a closed solid ({'; '.join(problems) or 'self-intersecting'}): each layer's section is chained "
                   "into closed outlines, gaps up to print.gap_closing closed")
    return RepairedMesh(vertices=vertices, faces=faces, manifold=None, repairs=tuple(repairs))


def _merge_vertices(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weld vertices with identical coordinates, as a file's triangle soup repeats them; drop unused ones.

    Works on the coordinates as stored (float32 for STL), and returns float64.
    """
    exact = np.ascontiguousarray(vertices + vertices.dtype.type(0))  # -0.0 and 0.0 are one position
    keys = exact.view(np.uint32 if exact.dtype == np.float32 else np.uint64).reshape(len(exact), -1)
    hashed = _hash_rows(keys)
    for grouping in (_groups_packed, _groups):
        first, group = grouping(hashed)
        if np.array_equal(keys[first][group], keys):
            break
    else:
        _, first, group = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        group = group.reshape(-1)
    new_faces = group[faces]
    used = np.zeros(len(first), dtype=bool)
    used[new_faces.ravel()] = True
    if not used.all():
        new_faces = (np.cumsum(used) - 1)[new_faces]
        first = first[used]
    return vertices[first].astype(np.float64), new_faces


def _hash_rows(keys: np.ndarray) -> np.ndarray:
    """A well-mixed 64-bit hash of each row of integers (multiply, xor-shift, per column), in place."""
    hashed = np.zeros(len(keys), dtype=np.uint64)
    shifted = np.empty_like(hashed)
    with np.errstate(over="ignore"):
        for column in keys.T:
            np.bitwise_xor(hashed, column, out=hashed, casting="unsafe")
            np.multiply(hashed, np.uint64(0x9E3779B97F4A7C15), out=hashed)
            np.right_shift(hashed, np.uint64(31), out=shifted)
            np.bitwise_xor(hashed, shifted, out=hashed)
    return hashed


def _groups_packed(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_groups` of the values' high bits, each value's index packed into its low bits so that a plain sort
    (several times faster than an argsort) orders them. Distinct values whose high bits agree fall into one group:
    the caller checks the groups."""
    bits = np.uint64(max((len(values) - 1).bit_length(), 1))
    ordered = np.sort(values >> bits << bits | np.arange(len(values), dtype=np.uint64))
    order = (ordered & ((np.uint64(1) << bits) - np.uint64(1))).astype(np.int64)
    ordered >>= bits
    return _runs(ordered, order)


def _groups(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Like ``np.unique(values, return_index=True, return_inverse=True)[1:]`` with one unstable sort."""
    order = np.argsort(values)
    return _runs(values[order], order)


def _runs(ordered: np.ndarray, order: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For values sorted (``ordered``, from positions ``order``): the position of one member of each run of equal
    values, and each position's run number."""
    starts = np.empty(len(ordered), dtype=bool)
    starts[0] = True
    np.not_equal(ordered[1:], ordered[:-1], out=starts[1:])
    group = np.empty(len(ordered), dtype=np.int64)
    group[order] = np.cumsum(starts, dtype=np.int64) - 1
    return order[starts], group


def _fix_winding(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, int]:
    """Orient every connected surface consistently; return faces and how many were flipped."""
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    undirected = np.sort(directed, axis=1)
    _, edge_id, counts = _unique_rows(undirected, len(vertices), return_inverse=True, return_counts=True)
    edge_id = edge_id.reshape(-1)
    shared = counts[edge_id] == 2
    same = directed[:, 0] == undirected[:, 0]
    order = np.argsort(edge_id[shared], kind="stable")
    idx = np.flatnonzero(shared)[order]
    pairs = idx.reshape(-1, 2)
    face_a, face_b = pairs[:, 0] // 3, pairs[:, 1] // 3
    # Two faces agree on a shared edge when they traverse it in opposite directions.
    agree = same[pairs[:, 0]] != same[pairs[:, 1]]
    if agree.all():
        return faces, 0
    n = len(faces)
    neighbours: list[list[tuple[int, bool]]] = [[] for _ in range(n)]
    for a, b, ok in zip(face_a.tolist(), face_b.tolist(), agree.tolist()):
        neighbours[a].append((b, ok))
        neighbours[b].append((a, ok))
    flip = np.zeros(n, dtype=bool)
    seen = np.zeros(n, dtype=bool)
    for start in range(n):
        if seen[start]:
            continue
        seen[start] = True
        component, stack = [start], [start]
        while stack:
            f = stack.pop()
            for g, ok in neighbours[f]:
                if not seen[g]:
                    seen[g] = True
                    flip[g] = flip[f] if ok else not flip[f]
                    component.append(g)
                    stack.append(g)
        # Keep the majority orientation of each surface as it came.
        comp = np.array(component)
        if flip[comp].sum() * 2 > len(comp):
            flip[comp] = ~flip[comp]
    faces = faces.copy()
    faces[flip] = faces[flip][:, ::-1]
    return faces, int(flip.sum())


def _fill_holes(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Close each boundary loop with a fan around its centroid, if the hole is small; a boundary that touches itself
    is split where it does into loops of their own. Raises :class:`MsliceError` where a hole cannot be filled."""
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    undirected = np.sort(directed, axis=1)
    _, inverse, counts = _unique_rows(undirected, len(vertices), return_inverse=True, return_counts=True)
    boundary = directed[counts[inverse.reshape(-1)] == 1]
    surface = _area(vertices, faces)
    new_vertices, new_faces = [vertices], [faces]
    count = len(vertices)
    for ring in _boundary_loops(vertices, boundary):
        ring_arr = np.array(ring)
        centre = vertices[ring_arr].mean(axis=0)
        fan = np.column_stack([ring_arr, np.roll(ring_arr, -1), np.full(len(ring_arr), count)])
        patch = _area(np.vstack([vertices, centre]), np.where(fan == count, len(vertices), fan))
        if patch > MAX_HOLE_FRACTION * surface:
            x, y, z = centre
            raise MsliceError(f"a hole near ({x:.3f}, {y:.3f}, {z:.3f}) spans {patch:.1f} mm^2, "
                              f"{100 * patch / surface:.0f}% of the surface (at most {100 * MAX_HOLE_FRACTION:g}% is filled)")
        new_vertices.append(centre[None, :])
        new_faces.append(fan)
        count += 1
    return np.vstack(new_vertices), np.vstack(new_faces), len(new_faces) - 1


def _boundary_loops(vertices: np.ndarray, boundary: np.ndarray) -> list[list[int]]:
    """The surface's boundary edges (a, b) as closed loops of vertices, each walked against its edges' direction; a
    walk that comes back to a vertex it passed closes a loop there."""
    following: dict[int, list[int]] = {}
    for a, b in boundary.tolist():
        following.setdefault(b, []).append(a)
    loops = []
    while following:
        start = next(iter(following))
        walk, where = [start], {start: 0}
        while walk:
            here = walk[-1]
            options = following.get(here)
            if not options:
                x, y, z = vertices[here]
                raise MsliceError(f"a boundary ends near ({x:.3f}, {y:.3f}, {z:.3f})")
            step = options.pop()
            if not options:
                del following[here]
            if step not in where:
                where[step] = len(walk)
                walk.append(step)
                continue
            k = where[step]
            loops.append(walk[k:])
            for vertex in walk[k + 1:]:
                del where[vertex]
            walk = walk[:k + 1]
            if k == 0 and start not in following:
                break
    return loops


def _unique_rows(rows: np.ndarray, n: int, **kwargs):
    """``np.unique(rows, axis=0)`` for rows of indices below ``n``, through one int64 key per row when it fits."""
    width = rows.shape[1]
    if n ** width < 2**62:
        keys = np.zeros(len(rows), dtype=np.int64)
        for column in range(width):
            keys = keys * n + rows[:, column]
        return np.unique(keys, **kwargs)
    return np.unique(rows, axis=0, **kwargs)


def _area(vertices: np.ndarray, faces: np.ndarray) -> float:
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


def placement_matrix(vertices: np.ndarray, *, scale: float, rotation: tuple[float, float, float], at: tuple[float, float]) -> np.ndarray:
    """The 4x4 matrix that scales, rotates (rad, about x then y then z) and puts the part on the floor.

    The rotated part's lowest point goes to z = 0 and its bounding-box centre to ``at``.
    """
    rx, ry, rz = rotation
    cx, sx, cy, sy, cz, sz = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry), math.cos(rz), math.sin(rz)
    rot = (
        np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
        @ np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
        @ np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    )
    linear = rot * scale
    moved = vertices @ linear.T
    low, high = moved.min(axis=0), moved.max(axis=0)
    offset = np.array([at[0] - 0.5 * (low[0] + high[0]), at[1] - 0.5 * (low[1] + high[1]), -low[2]])
    matrix = np.eye(4)
    matrix[:3, :3] = linear
    matrix[:3, 3] = offset
    return matrix


def place(
    mesh: RepairedMesh,
    *,
    floor,
    z_travel: float,
    scale: float = 1.0,
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0),
    at: tuple[float, float] = (0.0, 0.0),
) -> Solid:
    """Put the repaired mesh on the floor and check that the robots can print it there.

    ``floor`` is the projected floor area (mm); the part's footprint must lie
    inside it, and its height must not exceed ``z_travel``.
    """
    if not (math.isfinite(scale) and scale > 0):
        raise MsliceError(f"scale must be a positive number, got {scale}")
    matrix = placement_matrix(mesh.vertices, scale=scale, rotation=rotation, at=at)
    vertices = mesh.vertices @ matrix[:3, :3].T + matrix[:3, 3]
    height = float(vertices[:, 2].max())
    if height > z_travel:
        raise MsliceError(f"the part is {height:.1f} mm tall, {height - z_travel:.1f} mm more than the z travel of {z_travel:g} mm")
    _check_floor(vertices, floor)
    if mesh.manifold is None:
        return Solid(vertices=vertices, faces=mesh.faces, placement=matrix, manifold=None,
                     volume=abs(signed_volume(vertices, mesh.faces)))
    solid = mesh.manifold.transform(matrix[:3, :4])
    return Solid(vertices=vertices, faces=mesh.faces, placement=matrix, manifold=solid, volume=float(solid.volume()))


def _check_floor(vertices: np.ndarray, floor) -> None:
    low, high = vertices[:, :2].min(axis=0), vertices[:, :2].max(axis=0)
    if floor.covers(shapely.box(*low, *high)):
        return
    footprint = shapely.convex_hull(shapely.multipoints(vertices[:, :2]))
    if floor.covers(footprint):
        return
    fx0, fy0, fx1, fy1 = floor.bounds
    px0, py0, px1, py1 = footprint.bounds
    width, depth, floor_width, floor_depth = px1 - px0, py1 - py0, fx1 - fx0, fy1 - fy0
    if width > floor_width or depth > floor_depth:
        over = max(width - floor_width, depth - floor_depth)
        raise MsliceError(
            f"the part's footprint is {width:.1f} x {depth:.1f} mm, larger than the projected floor "
            f"({floor_width:.1f} x {floor_depth:.1f} mm) by {over:.1f} mm"
        )
    outside = shapely.difference(footprint, floor)
    inner = outside.representative_point()
    far = max(floor.distance(shapely.points(p)) for p in [*shapely.get_coordinates(outside), inner.coords[0]])
    x, y = shapely.get_coordinates(inner)[0]
    where = "between the projectors' images" if floor.geom_type == "MultiPolygon" else "beyond the projected floor"
    raise MsliceError(
        f"the part reaches {far:.1f} mm {where} (near {x:.1f}, {y:.1f} mm); move it with --at X,Y"
    )
