"""The only module that renders the projector's video: every robot's pattern, frame by frame.

Frames are the projector's resolution: black, each robot's dots in its own
colour. Frame 0 (t = 0) is lit white around the dots, a start marker that
the robots' clocks sync to. The video is MP4 (H.264) through the ffmpeg that
the imageio-ffmpeg wheel ships.
"""

from __future__ import annotations

import io
import os
import subprocess
import tempfile
from typing import BinaryIO, Callable, Sequence

import numpy as np

from ..pool import stream_in_order
from ..progress import Progress
from .homography import Homography
from .pattern import Track, dots_on_floor, drawn


def _stamp(radius: float) -> np.ndarray:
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
    cells = (np.floor(centres).astype(np.int64)[:, None, :] + stamp[None, :, :]).reshape(-1, 2)
    offset = (cells + 0.5) - np.repeat(centres, len(stamp), axis=0)
    share = np.clip(radius + 0.5 - np.hypot(offset[:, 0], offset[:, 1]), 0.0, 1.0)
    keep = share > 0.0
    return cells[keep], share[keep]


def frame_pixels(tracks: Sequence[Track], layout: np.ndarray, homography: Homography, start: int, stop: int,
                 rendering: str = "anti-aliased"):
    """Pixel positions, as drawn (``rendering``: ``projector.dot_rendering``), of every robot's dots for frames
    ``start`` to ``stop``: list of (frames, dots, 2)."""
    out = []
    for track in tracks:
        floor = dots_on_floor(track.part(slice(start, stop)), layout)
        out.append(drawn(homography.to_pixels(floor.reshape(-1, 2)).reshape(floor.shape), rendering))
    return out


def render(pixels: Sequence[np.ndarray], index: int, colours: Sequence[tuple[int, int, int]], resolution: tuple[int, int],
           stamp: np.ndarray, first: bool, radius: float) -> np.ndarray:
    """One frame (height, width, 3) uint8: robot k's dots at ``pixels[k][index]`` in ``colours[k]``, anti-aliased
    discs of ``radius`` pixels at their sub-pixel centres, blended over the background robot by robot."""
    width, height = resolution
    image = np.full((height, width, 3), 255 if first else 0, dtype=np.uint8)
    for dots, colour in zip(pixels, colours):
        _blend(image, dots[index], colour, stamp, radius)
    return image


def _blend(image: np.ndarray, centres: np.ndarray, colour, stamp: np.ndarray, radius: float) -> np.ndarray:
    """One robot's anti-aliased dots at ``centres`` blended over ``image`` (height, width, 3) in place; the pixels
    drawn, as flat indices."""
    height, width = image.shape[:2]
    flat = image.reshape(-1, 3)
    cells, share = coverage(centres, stamp, radius)
    keep = (cells[:, 0] >= 0) & (cells[:, 0] < width) & (cells[:, 1] >= 0) & (cells[:, 1] < height)
    where, inverse = np.unique(cells[keep, 1] * width + cells[keep, 0], return_inverse=True)
    alpha = np.zeros(len(where))
    np.maximum.at(alpha, inverse.reshape(-1), share[keep])
    below = flat[where].astype(np.float64)
    flat[where] = np.round(below + (np.asarray(colour, dtype=np.float64) - below) * alpha[:, None]).astype(np.uint8)
    return where


SEGMENT = 9000
"""Frames per separately encoded segment (five minutes at 30 fps). Segments encode on worker processes, each
from a key frame, and are joined without re-encoding; their bounds follow from the frame count alone, so the
file is the same whatever the number of workers."""

ENCODING = ["-fflags", "+bitexact", "-flags:v", "+bitexact", "-map_metadata", "-1"]
"""ffmpeg's options for a file that is the same byte for byte on every run."""


def write_video(path: str, tracks: Sequence[Track], layout: np.ndarray, homography: Homography,
                colours: Sequence[tuple[int, int, int]], resolution: tuple[int, int], frame_rate: float,
                dot_radius_px: float, progress: Progress | None = None, block: int = 2000,
                rendering: str = "anti-aliased", jobs: int = 1) -> int:
    """Encode every frame into an MP4 at ``path``, in segments of SEGMENT frames on up to ``jobs`` processes;
    returns the number of frames."""
    frames = max(len(t.t) for t in tracks)
    bounds = list(range(0, frames, SEGMENT)) + [frames]
    spans = list(zip(bounds[:-1], bounds[1:]))
    job = (tracks, layout, homography, colours, resolution, frame_rate, dot_radius_px, block, rendering)
    if len(spans) <= 1:
        _encode(path, job, 0, frames, progress)
        return frames
    folder = os.path.dirname(os.path.abspath(path))
    parts = []
    try:
        for _ in spans:
            handle, part = tempfile.mkstemp(prefix=".pattern.", suffix=".mslice-tmp.mp4", dir=folder)
            os.close(handle)
            parts.append(part)
        work = list(zip(parts, spans))
        for (_, (_, stop)), _ in zip(work, stream_in_order(lambda w: _encode(w[0], job, *w[1], None), work, jobs)):
            if progress is not None:
                progress("rendering video", stop, frames)
        _join(parts, path, folder)
    finally:
        for part in parts:
            os.unlink(part)
    return frames


def _encode(path: str, job: tuple, start: int, stop: int, progress: Progress | None) -> None:
    """Frames ``start`` to ``stop`` of the video encoded into an MP4 at ``path`` (from a key frame)."""
    import imageio_ffmpeg

    tracks, layout, homography, colours, resolution, frame_rate, dot_radius_px, block, rendering = job
    stamp = _stamp(dot_radius_px)
    planar = resolution[0] % 2 == 0 and resolution[1] % 2 == 0
    writer = imageio_ffmpeg.write_frames(
        path, resolution, fps=frame_rate, codec="libx264", pix_fmt_in="yuv420p" if planar else "rgb24",
        pix_fmt_out="yuv420p", quality=None, bitrate=None, macro_block_size=2,
        output_params=["-preset", "ultrafast", "-crf", "18", "-threads", "1"] + ENCODING,
    )
    writer.send(None)
    canvas = _Canvas(resolution) if planar else None
    try:
        for first in range(start, stop, block):
            last = min(first + block, stop)
            pixels = frame_pixels(tracks, layout, homography, first, last, rendering)
            for k in range(last - first):
                if canvas is None:
                    writer.send(render(pixels, k, colours, resolution, stamp, first + k == 0, dot_radius_px))
                else:
                    writer.send(canvas.frame(pixels, k, colours, stamp, first + k == 0, dot_radius_px))
            if progress is not None:
                progress("rendering video", last, stop)
    finally:
        writer.close()


# BT.601 studio-range RGB to YCbCr, as H.264 players expect it by default.
TO_YUV = np.array([[65.481, 128.553, 24.966], [-37.797, -74.203, 112.0], [112.0, -93.786, -18.214]]) / 255.0
YUV_OFFSET = np.array([16.0, 128.0, 128.0])


def to_yuv(rgb: np.ndarray) -> np.ndarray:
    """YCbCr (..., 3) uint8 of RGB (..., 3) values."""
    return np.clip(np.round(rgb @ TO_YUV.T + YUV_OFFSET), 0, 255).astype(np.uint8)


class _Canvas:
    """The frame as the encoder takes it (YUV 4:2:0 planes), kept between frames and redrawn only where dots were
    or are: the frame :func:`render` draws, converted, at a small part of the cost."""

    def __init__(self, resolution: tuple[int, int]):
        width, height = resolution
        self.width = width
        self.rgb = np.zeros((height, width, 3), dtype=np.uint8)
        self.planes = np.zeros(width * height * 3 // 2, dtype=np.uint8)
        self.luma = self.planes[:width * height].reshape(height, width)
        self.blue = self.planes[width * height:width * height * 5 // 4].reshape(height // 2, width // 2)
        self.red = self.planes[width * height * 5 // 4:].reshape(height // 2, width // 2)
        self.drawn = np.zeros(0, dtype=np.int64)
        self.whole = True

    def frame(self, pixels, index: int, colours, stamp: np.ndarray, first: bool, radius: float) -> np.ndarray:
        """The planes of frame ``index`` of ``pixels`` (see :func:`render`)."""
        if first or self.whole:
            self.rgb[...] = render(pixels, index, colours, (self.width, self.rgb.shape[0]), stamp, first, radius)
            self.drawn = np.flatnonzero(self.rgb.reshape(-1, 3).any(axis=1)) if not first else np.zeros(0, np.int64)
            self._convert(None)
            self.whole = first
            return self.planes
        self.rgb.reshape(-1, 3)[self.drawn] = 0
        now = [_blend(self.rgb, dots[index], colour, stamp, radius) for dots, colour in zip(pixels, colours)]
        changed = np.union1d(self.drawn, np.concatenate(now)) if now else self.drawn
        self.drawn = np.concatenate(now) if now else np.zeros(0, np.int64)
        self._convert(changed)
        return self.planes

    def _convert(self, changed: np.ndarray | None) -> None:
        """The planes from the RGB frame: everywhere, or at the ``changed`` pixels (flat indices) and their 2 x 2
        chroma blocks."""
        height, width = self.rgb.shape[:2]
        if changed is None:
            yuv = to_yuv(self.rgb.astype(np.float64))
            self.luma[...] = yuv[..., 0]
            blocks = self.rgb.reshape(height // 2, 2, width // 2, 2, 3).astype(np.float64).mean(axis=(1, 3))
            chroma = to_yuv(blocks)
            self.blue[...], self.red[...] = chroma[..., 1], chroma[..., 2]
            return
        rows, cols = np.divmod(changed, width)
        self.luma[rows, cols] = to_yuv(self.rgb[rows, cols].astype(np.float64))[:, 0]
        block = np.unique((rows // 2) * (width // 2) + cols // 2)
        by, bx = np.divmod(block, width // 2)
        corners = [self.rgb[2 * by + dy, 2 * bx + dx].astype(np.float64) for dy in (0, 1) for dx in (0, 1)]
        chroma = to_yuv(sum(corners) / 4.0)
        self.blue[by, bx], self.red[by, bx] = chroma[:, 1], chroma[:, 2]


def _join(parts: Sequence[str], path: str, folder: str) -> None:
    """The segments one after another in one MP4, as encoded (no frame is decoded again)."""
    import imageio_ffmpeg

    handle, listing = tempfile.mkstemp(prefix=".pattern.", suffix=".mslice-tmp.txt", dir=folder)
    try:
        with os.fdopen(handle, "w") as out:
            out.writelines(f"file '{part}'\n" for part in parts)
        done = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-loglevel", "error", "-f", "concat", "-safe", "0",
                               "-i", listing, "-c", "copy"] + ENCODING + ["-f", "mp4", path],
                              capture_output=True, text=True)
        if done.returncode != 0:
            raise OSError(f"ffmpeg could not join the video's segments: {done.stderr.strip()}")
    finally:
        os.unlink(listing)


def contact_sheet(tracks: Sequence[Track], layout: np.ndarray, homography: Homography,
                  colours: Sequence[tuple[int, int, int]], resolution: tuple[int, int], dot_radius_px: float,
                  count: int = 12, rendering: str = "anti-aliased") -> bytes:
    """A PNG of ``count`` frames spread evenly over the print, each titled with its time."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    frames = max(len(t.t) for t in tracks)
    picks = np.unique(np.linspace(0, frames - 1, count).round().astype(int))
    radius = max(dot_radius_px, 2.0)
    stamp = _stamp(radius)
    columns = 4
    rows = int(np.ceil(len(picks) / columns))
    figure = Figure(figsize=(4 * columns, 3.2 * rows), dpi=100)
    FigureCanvasAgg(figure)
    for n, frame in enumerate(picks):
        ax = figure.add_subplot(rows, columns, n + 1)
        pixels = frame_pixels(tracks, layout, homography, int(frame), int(frame) + 1, rendering)
        ax.imshow(render(pixels, 0, colours, resolution, stamp, frame == 0, radius), interpolation="nearest")
        t = tracks[0].t[min(frame, len(tracks[0].t) - 1)]
        ax.set_title(f"frame {frame}, t = {t / 3600:.2f} h" if t >= 3600 else f"frame {frame}, t = {t:.1f} s", fontsize=9)
        ax.set_axis_off()
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", metadata={"Software": "mslice"})
    return buffer.getvalue()


def video_writer(tracks, layout, homography, colours, resolution, frame_rate, dot_radius_px,
                 progress: Progress | None = None, rendering: str = "anti-aliased",
                 jobs: int = 1) -> Callable[[BinaryIO], None]:
    """The video as a file writer for :func:`mslice.io.files.write_files`: ffmpeg writes to a path, so it goes via
    a hidden temporary beside the file being written, removed whatever happens."""

    def write(out: BinaryIO) -> None:
        name = getattr(out, "name", None)
        folder = os.path.dirname(name) if isinstance(name, str) else None
        handle, temporary = tempfile.mkstemp(prefix=".pattern.", suffix=".mslice-tmp.mp4", dir=folder or None)
        os.close(handle)
        try:
            write_video(temporary, tracks, layout, homography, colours, resolution, frame_rate, dot_radius_px, progress,
                        rendering=rendering, jobs=jobs)
            with open(temporary, "rb") as source:
                while chunk := source.read(1 << 20):
                    out.write(chunk)
        finally:
            os.unlink(temporary)

    return write
