"""Several projectors tiling the floor: which one draws each robot's pattern, and when it is handed over.

A robot's pattern is drawn whole by one projector at a time: never a dot by
one and a dot by another, which a small misregistration between them would
pull apart. Each frame's tile covers every dot of the pattern, its radius
and ``tile_margin`` beside, wherever another tile does not have to take
over. A robot keeps its tile while the tile covers it; where the tile is
about to lose it, the pattern is handed to the tile that keeps it longest,
at a frame both cover it: the first such frame where the robot is not
extruding, else the one where the pattern is farthest inside both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from .homography import Homography


@dataclass(frozen=True, eq=False)
class Tiles:
    """The projectors of the floor, each of ``resolution``, in the profile's order."""

    homographies: tuple[Homography, ...]
    resolution: tuple[int, int]
    margin: float
    """px. Extra room inside a tile's edge that a pattern handed over keeps."""
    fade: int = 0
    """Frames over which two tiles cross-fade a pattern handed over while its robot extrudes (0: at once)."""

    def __len__(self) -> int:
        return len(self.homographies)

    def images_on_floor(self) -> list[np.ndarray]:
        """Each tile's image corners (4, 2) on the floor: top-left, top-right, bottom-right, bottom-left."""
        width, height = self.resolution
        corners = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
        return [h.to_floor(corners) for h in self.homographies]

    def floor(self):
        """The lit floor: the union of the tiles' images (a shapely geometry)."""
        return shapely.union_all([shapely.polygons(c) for c in self.images_on_floor()])

    def beyond(self, centres: np.ndarray, dot_size: float) -> tuple[np.ndarray, np.ndarray]:
        """How far (px) each dot centred at ``centres`` (n, 2, floor) reaches past each tile's edge (n, tiles; <= 0:
        inside it), its radius taken from the tile's local scale; and the centres in each tile's pixels (tiles, n,
        2)."""
        width, height = self.resolution
        reach, pixels = [], []
        for h in self.homographies:
            p = h.to_pixels(centres)
            scale = np.linalg.norm(h.to_pixels(centres + [0.5 * dot_size, 0.0]) - p, axis=1)
            reach.append(np.maximum.reduce([scale - p[:, 0], p[:, 0] + scale - width, scale - p[:, 1],
                                            p[:, 1] + scale - height]))
            pixels.append(p)
        return np.column_stack(reach), np.stack(pixels)

    def assign(self, reach: np.ndarray, extruding: np.ndarray) -> np.ndarray:
        """The tile drawing the pattern at each frame, from how far its worst dot reaches past each tile's edge
        (frames, tiles) and whether the robot extrudes then (frames,): -1 where no tile covers it all."""
        frames = len(reach)
        covers = reach <= 0.0
        inside = reach <= -self.margin
        tile = np.full(frames, -1, dtype=np.int64)
        if frames == 0:
            return tile
        # The frame up to which each tile keeps covering the pattern from each frame on (exclusive).
        until = np.empty_like(reach, dtype=np.int64)
        for k in range(len(self)):
            stops = np.append(np.flatnonzero(~covers[:, k]), frames)
            until[:, k] = stops[np.searchsorted(stops, np.arange(frames))]
        held = np.flatnonzero(covers.any(axis=1))
        k, current = 0, -1
        while k < frames:
            if current < 0:
                # Frames no tile holds stay -1; the next one some tile holds takes the tile that holds it longest.
                at = int(np.searchsorted(held, k))
                if at == len(held):
                    break
                k = int(held[at])
                current = int(np.argmax(until[k]))
            end = int(until[k, current])
            tile[k:end] = current
            if end >= frames:
                break
            successors = [j for j in range(len(self)) if j != current and covers[end, j]]
            if not successors:
                current, k = -1, end
                continue
            best = max(successors, key=lambda j: until[end, j])
            start = end
            while start > k and covers[start - 1, best]:
                start -= 1
            window = np.arange(start, end + 1)
            roomy = window[inside[window, best] & (inside[window, current] | (window == end))]
            pool = roomy if len(roomy) else window
            idle = pool[~extruding[pool]]
            both = pool[pool < end]
            if len(idle):
                switch = int(idle[0])
            elif len(both):
                switch = int(both[np.argmin(np.maximum(reach[both, best], reach[both, current]))])
            else:
                switch = end
            tile[switch:end] = best
            current, k = best, end
        return tile


    def cross_fades(self, tile: np.ndarray, reach: np.ndarray, extruding: np.ndarray) -> np.ndarray:
        """The share (0 to 1) of each frame's pattern drawn by the tile that takes it over next: a ramp over up to
        ``fade`` frames before each hand-over that comes while the robot extrudes, where both tiles hold the
        pattern whole; 0 elsewhere. A pattern cross-faded moves from where one projector draws it to where the other
        does smoothly, not by a jump of their misregistration."""
        blend = np.zeros(len(tile))
        if self.fade <= 0:
            return blend
        for frame in hand_overs(tile):
            if not extruding[frame]:
                continue
            before, after = tile[frame - 1], tile[frame]
            start = frame
            while start > max(frame - self.fade, 0) and tile[start - 1] == before and reach[start - 1, after] <= 0.0:
                start -= 1
            steps = frame - start
            blend[start:frame] = np.arange(1, steps + 1) / (steps + 1)
        return blend


def next_tiles(tile: np.ndarray, blend: np.ndarray) -> np.ndarray:
    """The tile each frame's pattern is cross-fading to (the tile of the next frame not in a cross-fade), or -1."""
    plain = np.flatnonzero(blend <= 0.0)
    at = np.searchsorted(plain, np.arange(len(tile)))
    ahead = np.where(at < len(plain), tile[plain[np.minimum(at, len(plain) - 1)]], -1) if len(plain) else \
        np.full(len(tile), -1)
    return np.where(blend > 0.0, ahead, -1)


def hand_overs(tile: np.ndarray) -> np.ndarray:
    """The frames at which a pattern passes from one tile to another."""
    return np.flatnonzero((tile[1:] != tile[:-1]) & (tile[1:] >= 0) & (tile[:-1] >= 0)) + 1
