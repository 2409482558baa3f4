"""Sections of a mesh that is not a closed solid: each layer's cut chained into closed outlines, as PrusaSlicer does.

Real CAD exports may keep a few edges shared by more than two triangles, a
boundary that touches itself, a doubled surface or a hole too large to fill.
Such a mesh is still sliced, layer by layer: every triangle the plane cuts
gives a segment between the two edges it crosses, directed by the
triangle's facing (material on the left seen from above); segments meeting
on a shared edge chain into loops, open ends within ``gap`` of each other are
joined by a straight piece (and wider gaps where they are a small share of the
loop they close: see BRIDGE_SHARE), and the closed loops are filled by the non-zero
rule (so a doubled surface is one solid and an inside-out shell still
counts). What cannot be closed is left out, and said where.

A vertex exactly on the plane counts below it: a face lying in the plane is
given to the side above, as manifold3d gives it on the fast path (PrusaSlicer
gives it to the side below).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import manifold3d
import numpy as np

from ..constants import SAME_POINT
from ..geometry import signed_area

FLAT_AREA = 1e-6
"""mm^2. A closed chain enclosing no more than this is a sliver, not an outline."""


BRIDGE_SHARE = 0.1
"""A gap wider than ``print.gap_closing`` is still closed straight across where it is at most this share of the
chains it closes into a loop: a hole in a wall (a window of missing triangles) crossed by the plane, which leaves
the wall's loop open by the hole's width; a fin's cut or a sheet's, whose ends are as far apart as it is long, is
never closed so."""


@dataclass(frozen=True, eq=False)
class Section:
    """The cut of one plane: the closed outline (a manifold3d CrossSection, maybe empty), the open pieces left out,
    each (length in mm, a point on it), and the gaps wider than ``gap`` closed straight across (width in mm, its
    middle)."""

    outline: manifold3d.CrossSection
    open_pieces: tuple[tuple[float, tuple[float, float]], ...]
    segments: int
    bridged: tuple[tuple[float, tuple[float, float]], ...] = ()

    @property
    def open_length(self) -> float:
        return sum(length for length, _ in self.open_pieces)


def section(vertices: np.ndarray, faces: np.ndarray, z: float, gap: float) -> Section:
    """The section of the mesh (``vertices`` (n, 3), ``faces`` (m, 3)) by the plane at height ``z``."""
    starts, ends, first, last = _segments(vertices, faces, z)
    loose = _dangling(starts, ends)
    rings, chains = _chain(starts[~loose], ends[~loose], first[~loose], last[~loose])
    more, pieces = _chain(starts[loose], ends[loose], first[loose], last[loose])
    closed, left, _ = _close(chains + pieces + more, gap)
    bridged, left, bridges = _close(left, gap, BRIDGE_SHARE)
    rings += closed + bridged
    rings = [r for r in (_distinct(ring) for ring in rings) if len(r) >= 3]
    outline = manifold3d.CrossSection()
    if rings:
        # Non-zero filling: where the windings add up positive, and where they add up negative.
        outline = manifold3d.CrossSection(rings) + manifold3d.CrossSection([r[::-1].copy() for r in rings])
    pieces = tuple((float(np.linalg.norm(np.diff(c, axis=0), axis=1).sum()), (float(c[0, 0]), float(c[0, 1])))
                   for c in left)
    return Section(outline, pieces, len(starts), tuple(bridges))


def _segments(vertices: np.ndarray, faces: np.ndarray, z: float):
    """The plane's segments: for each cut triangle, the keys of the two edges it crosses (start, end) and the
    points there, directed so that the material the triangle bounds lies on the segment's left."""
    above = vertices[faces][:, :, 2] > z
    count = above.sum(axis=1)
    cut = (count == 1) | (count == 2)
    tri, up = faces[cut], above[cut]
    if len(tri) == 0:
        empty = np.zeros((0, 2))
        return np.zeros(0, np.int64), np.zeros(0, np.int64), empty, empty
    pairs = np.stack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]], axis=1)
    sides = np.stack([up[:, [0, 1]], up[:, [1, 2]], up[:, [2, 0]]], axis=1)
    crossed = sides[..., 0] != sides[..., 1]
    # Each cut triangle crosses exactly two of its edges; take them in order.
    which = np.argsort(~crossed, axis=1, kind="stable")[:, :2]
    rows = np.arange(len(tri))[:, None]
    edges = np.sort(pairs[rows, which], axis=2)
    low, high = vertices[edges[..., 0]], vertices[edges[..., 1]]
    share = (z - low[..., 2]) / (high[..., 2] - low[..., 2])
    points = low[..., :2] + share[..., None] * (high[..., :2] - low[..., :2])
    keys = edges[..., 0] * len(vertices) + edges[..., 1]
    a, b, c = (vertices[tri[:, k]] for k in range(3))
    normal = np.cross(b - a, c - a)
    along = points[:, 1] - points[:, 0]
    # Where a vertex lies on the plane the cut of a triangle above it shrinks to that point: its direction is how its
    # two ends part as the plane rises past the vertex (the plane counts as just above it).
    point = np.abs(along).max(axis=1) <= SAME_POINT
    rate = (high[point, :, :2] - low[point, :, :2]) / (high[point, :, 2] - low[point, :, 2])[..., None]
    along[point] = rate[:, 1] - rate[:, 0]
    # Outward normals point right of the direction of travel round material: along . (z x n) > 0.
    flip = along[:, 0] * -normal[:, 1] + along[:, 1] * normal[:, 0] < 0
    keys[flip] = keys[flip][:, ::-1]
    points[flip] = points[flip][:, ::-1]
    return keys[:, 0], keys[:, 1], points[:, 0], points[:, 1]


def _dangling(starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Which segments lead into or out of a dead end (an edge nothing continues from, or comes into), peeled off one
    after another: a fin's cut, or a loop broken by a crack. They can be part of no loop as they are."""
    alive = np.ones(len(starts), dtype=bool)
    leaving, arriving = defaultdict(int), defaultdict(int)
    by_start, by_end = defaultdict(list), defaultdict(list)
    for k, (s, e) in enumerate(zip(starts.tolist(), ends.tolist())):
        leaving[s] += 1
        arriving[e] += 1
        by_start[s].append(k)
        by_end[e].append(k)
    queue = [k for k in range(len(starts)) if leaving[ends[k]] == 0 or arriving[starts[k]] == 0]
    while queue:
        k = queue.pop()
        if not alive[k]:
            continue
        alive[k] = False
        s, e = starts[k], ends[k]
        leaving[s] -= 1
        arriving[e] -= 1
        queue += [j for j in by_end[s] if alive[j] and leaving[s] == 0]
        queue += [j for j in by_start[e] if alive[j] and arriving[e] == 0]
    return ~alive


def _chain(starts, ends, first, last) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Directed segments joined where one ends on the edge the next starts on: closed rings, and open chains."""
    by_start, by_end = defaultdict(list), defaultdict(list)
    for k, (s, e) in enumerate(zip(starts.tolist(), ends.tolist())):
        by_start[s].append(k)
        by_end[e].append(k)
    used = np.zeros(len(starts), dtype=bool)

    def take(candidates):
        while candidates:
            k = candidates.pop()
            if not used[k]:
                used[k] = True
                return k
        return None

    rings, chains = [], []
    for seed in range(len(starts)):
        if used[seed]:
            continue
        used[seed] = True
        path = [seed]
        while ends[path[-1]] != starts[path[0]]:
            k = take(by_start[ends[path[-1]]])
            if k is None:
                break
            path.append(k)
        if ends[path[-1]] == starts[path[0]] and len(path) > 1:
            rings.append(np.vstack([first[path[0]][None, :], last[path]]))
            continue
        while True:
            k = take(by_end[starts[path[0]]])
            if k is None:
                break
            path.insert(0, k)
        chains.append(np.vstack([first[path[0]][None, :], last[path]]))
    return rings, chains


def _close(chains: list[np.ndarray], gap: float, share: float = 0.0):
    """Open chains joined end to start (or end to end, one reversed) across gaps of at most ``gap``, or of at most
    ``share`` of the chains' joint length, nearest first, until each closes on itself; the rings made, the chains
    that stay open, and each gap wider than ``gap`` crossed (width, middle)."""
    open_chains = list(chains)
    rings, left, crossed = [], [], []
    while open_chains:
        chain = open_chains.pop()
        tail = chain[-1]
        best, choice, joint = float(np.linalg.norm(tail - chain[0])), None, _length(chain)
        for k, other in enumerate(open_chains):
            for reverse, end in ((False, other[0]), (True, other[-1])):
                d = float(np.linalg.norm(tail - end))
                if d < best:
                    best, choice, joint = d, (k, reverse), _length(chain) + _length(other)
        # A chain that would close on itself round no area (a fin's short cut, folded back) stays an open piece.
        if best > max(gap, share * joint) or (choice is None and abs(signed_area(_distinct(chain))) <= FLAT_AREA):
            left.append(chain)
            continue
        if best > gap:
            far = chain[0] if choice is None else (open_chains[choice[0]][-1 if choice[1] else 0])
            middle = 0.5 * (tail + far)
            crossed.append((best, (float(middle[0]), float(middle[1]))))
        if choice is None:
            rings.append(chain)
        else:
            k, reverse = choice
            other = open_chains.pop(k)
            open_chains.append(np.vstack([chain, other[::-1] if reverse else other]))
    return rings, left, crossed


def _length(chain: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(chain, axis=0), axis=1).sum())


def _distinct(ring: np.ndarray) -> np.ndarray:
    """A ring without points that repeat their neighbour (nor the last repeating the first)."""
    keep = np.linalg.norm(ring - np.roll(ring, 1, axis=0), axis=1) > SAME_POINT
    return ring[keep] if keep.any() else ring[:1]


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Volume enclosed by the triangles (divergence theorem): positive for outward facing; for a surface that is not
    closed, the volume of the cone its triangles span from the origin, a fair measure where the gaps are small."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def open_boundary(vertices: np.ndarray, faces: np.ndarray) -> tuple[int, int]:
    """Edges of the surface used by one triangle only (its open boundary) and by more than two (non-manifold)."""
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    keys = edges[:, 0].astype(np.int64) * len(vertices) + edges[:, 1]
    _, counts = np.unique(keys, return_counts=True)
    return int((counts == 1).sum()), int((counts > 2).sum())

