"""The only module that renders the projector's video: every robot's pattern, frame by frame.

Frames are the projector's resolution: black, each robot's dots in its own
colour. Frame 0 (t = 0) is lit white around the dots, a start marker that
the robots' clocks sync to. The video is MP4 (H.264) through the ffmpeg that
the imageio-ffmpeg wheel ships.
"""

from __future__ import annotations

import ctypes
import errno
import io
import os
import subprocess
import sys
import tempfile
from fractions import Fraction
from typing import BinaryIO, Callable, Iterator, Sequence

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
    cells, share = _cover(centres, stamp, radius)
    keep = share > 0.0
    return cells[keep], share[keep]


def _cover(centres: np.ndarray, stamp: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`coverage` with every pixel of each dot's window kept, ``len(stamp)`` a dot, the uncovered at 0."""
    cells = (np.floor(centres).astype(np.int64)[:, None, :] + stamp[None, :, :]).reshape(-1, 2)
    offset = (cells + 0.5) - np.repeat(centres, len(stamp), axis=0)
    return cells, np.clip(radius + 0.5 - np.hypot(offset[:, 0], offset[:, 1]), 0.0, 1.0)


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
"""Frames per separately encoded segment, about (five minutes at 30 fps): the frames are split evenly into the
nearest whole number of such segments, so that none is a short remainder encoded last, alone. Segments encode on
worker processes, each from a key frame, and are joined without re-encoding; their bounds follow from the frame
count alone, so the file is the same whatever the number of workers."""

QUANTISER = 8
"""libx264's constant quantiser. On the pattern's dots (prototype, 800 x 600) it keeps a dot's brightness-weighted
centre within 0.06 px of where the frame draws it, as a constant rate factor of 18 does, at three quarters of the
encoding time."""

ENCODING = ["-fflags", "+bitexact", "-flags:v", "+bitexact", "-map_metadata", "-1"]
"""ffmpeg's options for a file that is the same byte for byte on every run."""


def write_video(path: str, tracks: Sequence[Track], layout: np.ndarray, homography: Homography,
                colours: Sequence[tuple[int, int, int]], resolution: tuple[int, int], frame_rate: float,
                dot_radius_px: float, progress: Progress | None = None, block: int = 2000,
                rendering: str = "anti-aliased", jobs: int = 1) -> int:
    """Encode every frame into an MP4 at ``path``, in segments of about SEGMENT frames on up to ``jobs``
    processes; returns the number of frames."""
    frames = max(len(t.t) for t in tracks)
    count = max(1, round(frames / SEGMENT))
    bounds = [frames * k // count for k in range(count + 1)]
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
    tracks, layout, homography, colours, resolution, frame_rate, dot_radius_px, block, rendering = job
    stamp = _stamp(dot_radius_px)
    planar = resolution[0] % 2 == 0 and resolution[1] % 2 == 0
    with _Encoder(path, resolution, frame_rate, planar) as encoder:
        canvas = _Canvas(resolution, encoder.held + 1) if planar else None
        for first in range(start, stop, block):
            last = min(first + block, stop)
            pixels = frame_pixels(tracks, layout, homography, first, last, rendering)
            if canvas is None:
                for k in range(last - first):
                    encoder.send(render(pixels, k, colours, resolution, stamp, first + k == 0, dot_radius_px))
            else:
                for planes in canvas.frames(pixels, colours, stamp, first == 0, dot_radius_px):
                    encoder.send(planes)
            if progress is not None:
                progress("rendering video", last, stop)


class _Encoder:
    """ffmpeg encoding the raw frames it is sent (YUV 4:2:0 planes, or RGB where the image's sides are not both
    even: then padded with black to even sides) into an MP4 at ``path``. Leaving the ``with`` waits for ffmpeg and
    raises OSError, with what ffmpeg said, where it failed.

    On Linux a frame's pages are handed to the pipe (vmsplice(2)) rather than copied into it: copying 700 kB a
    frame in and out of the pipe was a tenth of the CPU time. Until ffmpeg has read it, a frame's memory must then
    not change: up to ``held`` frames sent may still be in the pipe (0 where frames are copied)."""

    def __init__(self, path: str, resolution: tuple[int, int], frame_rate: float, planar: bool):
        import imageio_ffmpeg

        width, height = resolution
        frame_bytes = width * height * 3 // (2 if planar else 1)
        command = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-loglevel", "error", "-f", "rawvideo",
                   "-pix_fmt", "yuv420p" if planar else "rgb24", "-s", f"{width}x{height}",
                   "-r", str(Fraction(frame_rate).limit_denominator()), "-blocksize", str(frame_bytes),
                   "-i", "-", "-an", "-c:v", "libx264", "-pix_fmt", "yuv420p"]
        if not planar:
            command += ["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2"]
        command += ["-preset", "ultrafast", "-qp", str(QUANTISER), "-threads", "1"] + ENCODING + ["-f", "mp4", path]
        self.said = tempfile.TemporaryFile()
        # ffmpeg allocates every frame it reads afresh, with glibc's defaults each in a new mapping, page-faulted in:
        # kept on the heap instead, that is a third of ffmpeg's system time saved. Ctrl-C goes to mslice, which
        # stops ffmpeg.
        heap = {"MALLOC_MMAP_THRESHOLD_": str(1 << 25), "MALLOC_TRIM_THRESHOLD_": str(1 << 27)}
        self.process = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self.said,
                                        env=dict(os.environ, **heap), process_group=0)
        self.splice = _splicer(self.process.stdin.fileno(), frame_bytes) if planar else None
        self.held = 0 if self.splice is None else self.splice[1]

    def send(self, frame: np.ndarray) -> None:
        if self.splice is not None:
            self.splice[0](frame)
        else:
            self.process.stdin.write(frame)

    def __enter__(self) -> "_Encoder":
        return self

    def __exit__(self, kind, value, trace) -> None:
        try:
            if kind is not None and not isinstance(value, BrokenPipeError):
                self.process.kill()  # stopped by an error or a signal here: the file is not kept
            try:
                self.process.stdin.close()
            except BrokenPipeError:
                pass
            code = self.process.wait()
            if code != 0 and (kind is None or isinstance(value, BrokenPipeError)):
                self.said.seek(0)
                said = self.said.read().decode(errors="replace").strip().splitlines()
                raise OSError(f"ffmpeg could not encode the video: {said[-1] if said else f'exit status {code}'}")
        finally:
            self.said.close()


class _IoVec(ctypes.Structure):
    _fields_ = [("base", ctypes.c_void_p), ("length", ctypes.c_size_t)]


def _splicer(pipe: int, frame_bytes: int) -> tuple[Callable[[np.ndarray], None], int] | None:
    """On Linux, a writer of frames that hands their pages to ``pipe`` (vmsplice(2)), and how many frames sent may
    still be in the pipe when it returns: every frame it holds whole, the one part read and the one just sent.
    None elsewhere, or where the C library has no vmsplice."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        vmsplice = ctypes.CDLL(None, use_errno=True).vmsplice
    except (OSError, AttributeError):
        return None
    vmsplice.argtypes = [ctypes.c_int, ctypes.POINTER(_IoVec), ctypes.c_size_t, ctypes.c_uint]
    vmsplice.restype = ctypes.c_ssize_t
    import fcntl

    try:
        fcntl.fcntl(pipe, fcntl.F_SETPIPE_SZ, frame_bytes)
    except OSError:
        pass  # a pipe of the default size: the frame goes in in parts
    capacity = fcntl.fcntl(pipe, fcntl.F_GETPIPE_SZ)

    def send(frame: np.ndarray) -> None:
        address, size, done = frame.ctypes.data, frame.nbytes, 0
        while done < size:
            chunk = _IoVec(address + done, size - done)
            count = vmsplice(pipe, ctypes.byref(chunk), 1, 0)
            if count < 0:
                code = ctypes.get_errno()
                if code == errno.EINTR:
                    continue
                raise (BrokenPipeError if code == errno.EPIPE else OSError)(code, os.strerror(code))
            done += count

    return send, capacity // frame_bytes + 2


# BT.601 studio-range RGB to YCbCr, as H.264 players expect it by default.
TO_YUV = np.array([[65.481, 128.553, 24.966], [-37.797, -74.203, 112.0], [112.0, -93.786, -18.214]]) / 255.0
YUV_OFFSET = np.array([16.0, 128.0, 128.0])


def to_yuv(rgb: np.ndarray) -> np.ndarray:
    """YCbCr (..., 3) uint8 of RGB (..., 3) values."""
    return np.clip(np.round(rgb @ TO_YUV.T + YUV_OFFSET), 0, 255).astype(np.uint8)


class _Canvas:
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

    def frames(self, pixels, colours, stamp: np.ndarray, first: bool, radius: float) -> Iterator[np.ndarray]:
        """The planes of every frame of ``pixels`` (see :func:`render`) in turn, the first lit white if ``first``."""
        count = len(pixels[0]) if pixels else 0
        where, values = _dots_of_block(pixels, colours, stamp, radius, self.width, self.height)
        black = _black_planes(self.width * self.height)
        for k in range(count):
            turn = self.turn
            self.turn = (turn + 1) % len(self.planes)
            planes, drawn = self.planes[turn], self.drawn[turn]
            if first and k == 0:
                self.drawn[turn] = self._whole(planes, render(pixels, k, colours, (self.width, self.height), stamp,
                                                              True, radius))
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


def _dots_of_block(pixels, colours, stamp: np.ndarray, radius: float, width: int,
                   height: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """For every frame of ``pixels``: where in the YUV 4:2:0 planes its dots make a difference (flat indices:
    luma of the pixels they touch, then Cb and Cr of the chroma blocks), and the values there. They are
    :func:`render`'s frame on black, robot over robot, converted as :func:`to_yuv` converts a frame."""
    count = len(pixels[0]) if pixels else 0
    size = width * height
    keys, rgb = np.zeros(0, dtype=np.int64), np.zeros((0, 3), dtype=np.float64)
    for dots, colour in zip(pixels, colours):
        frames, n = dots.shape[:2]
        cells, share = _cover(dots.reshape(-1, 2), stamp, radius)
        frame = np.repeat(np.arange(frames, dtype=np.int64), n * len(stamp))
        keep = (share > 0.0) & (cells[:, 0] >= 0) & (cells[:, 0] < width) & (cells[:, 1] >= 0) & (cells[:, 1] < height)
        mine, inverse = np.unique(frame[keep] * size + cells[keep, 1] * width + cells[keep, 0], return_inverse=True)
        alpha = np.zeros(len(mine))
        np.maximum.at(alpha, inverse.reshape(-1), share[keep])
        union = np.sort(np.concatenate([keys, mine]))
        # Not np.union1d: numpy 2's unique without an inverse hashes, ten times slower here than a sort.
        union = union[np.concatenate([[True], union[1:] != union[:-1]])]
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
