"""The only module that renders the projector's video: every robot's pattern, frame by frame.

Frames are the projector's resolution: black, each robot's dots in its own
colour. Frame 0 (t = 0) is lit white around the dots, a start marker that
the robots' clocks sync to. The video is MP4 (H.264) through the ffmpeg that
the imageio-ffmpeg wheel ships.
"""

from __future__ import annotations

import io
from typing import BinaryIO, Callable, Sequence

import numpy as np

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
        cells, share = coverage(dots[index], stamp, radius)
        keep = (cells[:, 0] >= 0) & (cells[:, 0] < width) & (cells[:, 1] >= 0) & (cells[:, 1] < height)
        where, inverse = np.unique(cells[keep, 1] * width + cells[keep, 0], return_inverse=True)
        alpha = np.zeros(len(where))
        np.maximum.at(alpha, inverse.reshape(-1), share[keep])
        rows, cols = np.divmod(where, width)
        below = image[rows, cols].astype(np.float64)
        image[rows, cols] = np.round(below + (np.asarray(colour, dtype=np.float64) - below) * alpha[:, None]).astype(np.uint8)
    return image


def write_video(path: str, tracks: Sequence[Track], layout: np.ndarray, homography: Homography,
                colours: Sequence[tuple[int, int, int]], resolution: tuple[int, int], frame_rate: float,
                dot_radius_px: float, progress: Progress | None = None, block: int = 2000,
                rendering: str = "anti-aliased") -> int:
    """Encode every frame into an MP4 at ``path``; returns the number of frames."""
    import imageio_ffmpeg

    frames = max(len(t.t) for t in tracks)
    stamp = _stamp(dot_radius_px)
    writer = imageio_ffmpeg.write_frames(
        path, resolution, fps=frame_rate, codec="libx264", pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
        quality=None, bitrate=None, macro_block_size=2,
        output_params=["-preset", "ultrafast", "-crf", "18", "-threads", "1", "-fflags", "+bitexact",
                       "-flags:v", "+bitexact", "-map_metadata", "-1"],
    )
    writer.send(None)
    try:
        for start in range(0, frames, block):
            stop = min(start + block, frames)
            pixels = frame_pixels(tracks, layout, homography, start, stop, rendering)
            for k in range(stop - start):
                writer.send(render(pixels, k, colours, resolution, stamp, start + k == 0, dot_radius_px))
            if progress is not None:
                progress("rendering video", stop, frames)
    finally:
        writer.close()
    return frames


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
                 progress: Progress | None = None, rendering: str = "anti-aliased") -> Callable[[BinaryIO], None]:
    """The video as a file writer for :func:`mslice.io.files.write_files`: ffmpeg writes to a path, so it goes via
    a hidden temporary beside the file being written, removed whatever happens."""
    import os
    import tempfile

    def write(out: BinaryIO) -> None:
        name = getattr(out, "name", None)
        folder = os.path.dirname(name) if isinstance(name, str) else None
        handle, temporary = tempfile.mkstemp(prefix=".pattern.", suffix=".mslice-tmp.mp4", dir=folder or None)
        os.close(handle)
        try:
            write_video(temporary, tracks, layout, homography, colours, resolution, frame_rate, dot_radius_px, progress,
                        rendering=rendering)
            with open(temporary, "rb") as source:
                while chunk := source.read(1 << 20):
                    out.write(chunk)
        finally:
            os.unlink(temporary)

    return write
