"""The projector's frames: every robot's pattern drawn, frame by frame, as the video shows it.

Frames are the projector's resolution: black, each robot's dots in its own
colour, anti-aliased discs at their sub-pixel centres. Frame 0 (t = 0) is
lit white around the dots, a start marker that the robots' clocks sync to.
:class:`Canvas` keeps a frame as the encoder takes it (YUV 4:2:0 planes) and
redraws only where dots were or are; :mod:`mslice.io.render.video` encodes them.
"""

from __future__ import annotations

import io
from typing import Iterator, Sequence

import numpy as np

from .homography import Homography
from .tiles import next_tiles
from .pattern import Track, dots_on_floor, drawn


def dot_stamp(radius: float) -> np.ndarray:
    """Pixel offsets (k, 2) of the square window, around the pixel a dot's centre falls in, that its anti-aliased
    disc of ``radius`` pixels can touch."""
    span = int(np.ceil(radius + 0.5))
    dy, dx = np.mgrid[-span:span + 1, -span:span + 1]
    return np.column_stack([dx.ravel(), dy.ravel()])


def coverage(centres: np.ndarray, stamp: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """The pixels (k, 2) around each dot centre (n, 2) and the share (k,) of each that a disc of ``radius`` covers,
    from its pixel centre's distance to the dot's: 1 inside radius - 1/2, 0 beyond radius + 1/2, linear between.
    Drawn at its sub-pixel centre, a dot's intensity-weighted centroid is that centre (within 0.05 px): a pattern
    moves smoothly, not in whole-pixel steps."""
    cells, share = _cover(centres, stamp, radius)
    keep = share > 0.0
    return cells[keep], share[keep]


def _cover(centres: np.ndarray, stamp: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`coverage` with every pixel of each dot's window kept, ``len(stamp)`` a dot, the uncovered at 0."""
    cells = (np.floor(centres).astype(np.int64)[:, None, :] + stamp[None, :, :]).reshape(-1, 2)
    offset = (cells + 0.5) - np.repeat(centres, len(stamp), axis=0)
    return cells, np.clip(radius + 0.5 - np.hypot(offset[:, 0], offset[:, 1]), 0.0, 1.0)


OFF_IMAGE = -1.0e6
"""px. Where a dot another projector draws is put in this one's frame: far outside it."""


def frame_pixels(tracks: Sequence[Track], layout: np.ndarray, homography: Homography, start: int, stop: int,
                 rendering: str = "anti-aliased", tile: int = 0):
    """Pixel positions, as drawn (``rendering``: ``projector.dot_rendering``) by projector ``tile`` (whose
    ``homography`` it is), of every robot's dots for frames ``start`` to ``stop``: list of (frames, dots, 2); the
    frames another projector draws a robot's pattern in hold its dots far outside the image."""
    out = []
    for track in tracks:
        part = track.part(slice(start, stop))
        floor = dots_on_floor(part, layout)
        pixels = drawn(homography.to_pixels(floor.reshape(-1, 2)).reshape(floor.shape), rendering)
        pixels[_weights(part, tile) <= 0.0] = OFF_IMAGE
        out.append(pixels)
    return out


def frame_weights(tracks: Sequence[Track], start: int, stop: int, tile: int = 0):
    """The intensity (0 to 1) at which projector ``tile`` draws each robot's pattern in frames ``start`` to
    ``stop`` (list of (frames,)), where a cross-fade between projectors dims it; None where none does."""
    parts = [track.part(slice(start, stop)) for track in tracks]
    if not any((p.blend > 0.0).any() for p in parts):
        return None
    return [_weights(p, tile) for p in parts]


def _weights(part: Track, tile: int) -> np.ndarray:
    """How much of each frame's pattern projector ``tile`` draws: all of it where it draws the frame alone, its
    share where the pattern is cross-fading from it or to it."""
    if not (part.blend > 0.0).any():
        return (part.tile == tile).astype(np.float64)
    return (part.tile == tile) * (1.0 - part.blend) + (next_tiles(part.tile, part.blend) == tile) * part.blend


def render(pixels: Sequence[np.ndarray], index: int, colours: Sequence[tuple[int, int, int]], resolution: tuple[int, int],
           stamp: np.ndarray, first: bool, radius: float, weights=None) -> np.ndarray:
    """One frame (height, width, 3) uint8: robot k's dots at ``pixels[k][index]`` in ``colours[k]``, anti-aliased
    discs of ``radius`` pixels at their sub-pixel centres (dimmed to ``weights[k][index]`` where given), blended
    over the background robot by robot."""
    width, height = resolution
    image = np.full((height, width, 3), 255 if first else 0, dtype=np.uint8)
    for k, (dots, colour) in enumerate(zip(pixels, colours)):
        _blend(image, dots[index], colour, stamp, radius, 1.0 if weights is None else float(weights[k][index]))
    return image


def _blend(image: np.ndarray, centres: np.ndarray, colour, stamp: np.ndarray, radius: float,
           weight: float = 1.0) -> np.ndarray:
    """One robot's anti-aliased dots at ``centres`` blended over ``image`` (height, width, 3) in place, at
    ``weight`` of their full intensity; the pixels drawn, as flat indices."""
    height, width = image.shape[:2]
    flat = image.reshape(-1, 3)
    cells, share = coverage(centres, stamp, radius)
    if weight != 1.0:
        share = share * weight
    keep = (cells[:, 0] >= 0) & (cells[:, 0] < width) & (cells[:, 1] >= 0) & (cells[:, 1] < height)
    where, inverse = np.unique(cells[keep, 1] * width + cells[keep, 0], return_inverse=True)
    alpha = np.zeros(len(where))
    np.maximum.at(alpha, inverse.reshape(-1), share[keep])
    below = flat[where].astype(np.float64)
    flat[where] = np.round(below + (np.asarray(colour, dtype=np.float64) - below) * alpha[:, None]).astype(np.uint8)
    return where


# BT.601 studio-range RGB to YCbCr, as H.264 players expect it by default.
TO_YUV = np.array([[65.481, 128.553, 24.966], [-37.797, -74.203, 112.0], [112.0, -93.786, -18.214]]) / 255.0
YUV_OFFSET = np.array([16.0, 128.0, 128.0])


def to_yuv(rgb: np.ndarray) -> np.ndarray:
    """YCbCr (..., 3) uint8 of RGB (..., 3) values."""
    return np.clip(np.round(rgb @ TO_YUV.T + YUV_OFFSET), 0, 255).astype(np.uint8)


class Canvas:
    """The frame as the encoder takes it (YUV 4:2:0 planes), kept between frames and redrawn only where dots were
    or are: the frame :func:`render` draws, converted, at a small part of the cost. The dots of a whole block of
    frames are blended and converted at once; each frame then only puts its own into the planes. Frames are drawn
    in turn on ``buffers`` sets of planes, so that a frame's stay as they are while ``buffers - 1`` more are drawn."""

    def __init__(self, resolution: tuple[int, int], buffers: int = 1):
        self.width, self.height = resolution
        black = _black_planes(self.width * self.height)
        self.planes = [black.copy() for _ in range(buffers)]
        self.drawn = [np.zeros(0, dtype=np.int64) for _ in range(buffers)]
        """Where in each set of planes the dots of the frame last drawn there are (flat indices): black again in the
        next frame drawn there."""
        self.turn = 0

    def frames(self, pixels, colours, stamp: np.ndarray, first: bool, radius: float,
               weights=None) -> Iterator[np.ndarray]:
        """The planes of every frame of ``pixels`` (see :func:`render`) in turn, the first lit white if ``first``."""
        count = len(pixels[0]) if pixels else 0
        where, values = _dots_of_block(pixels, colours, stamp, radius, self.width, self.height, weights)
        black = _black_planes(self.width * self.height)
        for k in range(count):
            turn = self.turn
            self.turn = (turn + 1) % len(self.planes)
            planes, drawn = self.planes[turn], self.drawn[turn]
            if first and k == 0:
                self.drawn[turn] = self._whole(planes, render(pixels, k, colours, (self.width, self.height), stamp,
                                                              True, radius, weights))
            else:
                planes[drawn] = black[drawn]
                planes[where[k]] = values[k]
                self.drawn[turn] = where[k]
            yield planes

    def _whole(self, planes: np.ndarray, rgb: np.ndarray) -> np.ndarray:
        """``planes`` set from a whole RGB frame; where they are not black."""
        height, width = self.height, self.width
        size = width * height
        yuv = to_yuv(rgb.astype(np.float64))
        chroma = to_yuv(rgb.reshape(height // 2, 2, width // 2, 2, 3).astype(np.float64).mean(axis=(1, 3)))
        planes[:size] = yuv[..., 0].reshape(-1)
        planes[size:size * 5 // 4] = chroma[..., 1].reshape(-1)
        planes[size * 5 // 4:] = chroma[..., 2].reshape(-1)
        return np.flatnonzero(planes != _black_planes(size))


BLACK = tuple(int(v) for v in to_yuv(np.zeros(3)))
"""The background's Y, Cb and Cr: :func:`to_yuv` of black (16, 128, 128)."""


def _black_planes(size: int) -> np.ndarray:
    """The YUV 4:2:0 planes of a black frame of ``size`` pixels."""
    return np.concatenate([np.full(size, BLACK[0], np.uint8), np.full(size // 4, BLACK[1], np.uint8),
                           np.full(size // 4, BLACK[2], np.uint8)])


def _dots_of_block(pixels, colours, stamp: np.ndarray, radius: float, width: int, height: int,
                   weights=None) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """For every frame of ``pixels``: where in the YUV 4:2:0 planes its dots make a difference (flat indices:
    luma of the pixels they touch, then Cb and Cr of the chroma blocks), and the values there. They are
    :func:`render`'s frame on black, robot over robot, converted as :func:`to_yuv` converts a frame."""
    count = len(pixels[0]) if pixels else 0
    size = width * height
    keys, rgb = np.zeros(0, dtype=np.int64), np.zeros((0, 3), dtype=np.float64)
    for k, (dots, colour) in enumerate(zip(pixels, colours)):
        frames, n = dots.shape[:2]
        cells, share = _cover(dots.reshape(-1, 2), stamp, radius)
        if weights is not None:
            share = share * np.repeat(weights[k], n * len(stamp))
        frame = np.repeat(np.arange(frames, dtype=np.int64), n * len(stamp))
        keep = (share > 0.0) & (cells[:, 0] >= 0) & (cells[:, 0] < width) & (cells[:, 1] >= 0) & (cells[:, 1] < height)
        mine, inverse = np.unique(frame[keep] * size + cells[keep, 1] * width + cells[keep, 0], return_inverse=True)
        alpha = np.zeros(len(mine))
        np.maximum.at(alpha, inverse.reshape(-1), share[keep])
        union = np.sort(np.concatenate([keys, mine]))
        # Not np.union1d: numpy 2's unique without an inverse hashes, ten times slower here than a sort.
        union = union[np.concatenate([[True], union[1:] != union[:-1]])] if len(union) else union
        below = np.zeros((len(union), 3))
        below[np.searchsorted(union, keys)] = rgb
        at = np.searchsorted(union, mine)
        under = below[at]
        below[at] = np.round(under + (np.asarray(colour, dtype=np.float64) - under) * alpha[:, None])
        keys, rgb = union, below
    frame, where = np.divmod(keys, size)
    rows, cols = np.divmod(where, width)
    blocks, inverse = np.unique(frame * (size // 4) + (rows // 2) * (width // 2) + cols // 2, return_inverse=True)
    sums = np.zeros((len(blocks), 3))
    np.add.at(sums, inverse.reshape(-1), rgb)
    chroma = to_yuv(sums / 4.0)
    block_frame, block = np.divmod(blocks, size // 4)
    cuts = np.searchsorted(frame, np.arange(count + 1))
    block_cuts = np.searchsorted(block_frame, np.arange(count + 1))
    luma = to_yuv(rgb)[:, 0]
    index, value = [], []
    for k in range(count):
        a, b, c, d = cuts[k], cuts[k + 1], block_cuts[k], block_cuts[k + 1]
        index.append(np.concatenate([where[a:b], size + block[c:d], size * 5 // 4 + block[c:d]]))
        value.append(np.concatenate([luma[a:b], chroma[c:d, 1], chroma[c:d, 2]]))
    return index, value


def contact_sheet(tracks: Sequence[Track], layout: np.ndarray, homography: Homography,
                  colours: Sequence[tuple[int, int, int]], resolution: tuple[int, int], dot_radius_px: float,
                  count: int = 12, rendering: str = "anti-aliased", tile: int = 0) -> bytes:
    """A PNG of ``count`` frames of projector ``tile`` spread evenly over the print, each titled with its time."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    frames = max(len(t.t) for t in tracks)
    picks = np.unique(np.linspace(0, frames - 1, count).round().astype(int))
    radius = max(dot_radius_px, 2.0)
    stamp = dot_stamp(radius)
    columns = 4
    rows = int(np.ceil(len(picks) / columns))
    figure = Figure(figsize=(4 * columns, 3.2 * rows), dpi=100)
    FigureCanvasAgg(figure)
    for n, frame in enumerate(picks):
        ax = figure.add_subplot(rows, columns, n + 1)
        pixels = frame_pixels(tracks, layout, homography, int(frame), int(frame) + 1, rendering, tile)
        ax.imshow(render(pixels, 0, colours, resolution, stamp, frame == 0, radius), interpolation="nearest")
        t = tracks[0].t[min(frame, len(tracks[0].t) - 1)]
        ax.set_title(f"frame {frame}, t = {t / 3600:.2f} h" if t >= 3600 else f"frame {frame}, t = {t:.1f} s", fontsize=9)
        ax.set_axis_off()
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", metadata={"Software": "mslice"})
    return buffer.getvalue()


def floor_contact_sheet(tracks: Sequence[Track], layout: np.ndarray, images: Sequence[np.ndarray],
                        colours: Sequence[tuple[int, int, int]], dot_size: float, count: int = 12) -> bytes:
    """A PNG of ``count`` frames spread evenly over the print on the whole floor lit by several projectors: each
    projector's image (``images``: its corners on the floor) outlined and numbered, and every robot's dots in its
    colour, each frame titled with its time and which projector draws each robot's pattern."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    frames = max(len(t.t) for t in tracks)
    picks = np.unique(np.linspace(0, frames - 1, count).round().astype(int))
    corners = np.concatenate(images)
    (x0, y0), (x1, y1) = corners.min(axis=0), corners.max(axis=0)
    columns = 4
    rows = int(np.ceil(len(picks) / columns))
    figure = Figure(figsize=(4 * columns, rows * (4 * (y1 - y0) / (x1 - x0) + 0.4)), dpi=100)
    FigureCanvasAgg(figure)
    for n, frame in enumerate(picks):
        ax = figure.add_subplot(rows, columns, n + 1)
        for k, image in enumerate(images):
            ax.fill(image[:, 0], image[:, 1], facecolor="#f2f2ea", edgecolor="#999999", linewidth=0.6, alpha=0.6)
            cx, cy = image.mean(axis=0)
            ax.text(cx, cy, str(k + 1), color="#bbbbbb", fontsize=14, ha="center", va="center")
        drawers = []
        for robot, (track, colour) in enumerate(zip(tracks, colours)):
            at = min(int(frame), len(track.t) - 1)
            dots = dots_on_floor(track.part(slice(at, at + 1)), layout)[0]
            ax.scatter(dots[:, 0], dots[:, 1], s=max(dot_size / 6.0, 2.0), color=np.asarray(colour) / 255.0,
                       edgecolors="black", linewidths=0.2)
            drawers.append(f"{robot + 1}:{int(track.tile[at]) + 1}")
        t = tracks[0].t[min(frame, len(tracks[0].t) - 1)]
        when = f"t = {t / 3600:.2f} h" if t >= 3600 else f"t = {t:.1f} s"
        ax.set_title(f"frame {frame}, {when}; robot:projector {' '.join(drawers)}", fontsize=7)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_axis_off()
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", metadata={"Software": "mslice"})
    return buffer.getvalue()
