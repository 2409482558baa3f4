"""The projector's video file: the frames of :mod:`mslice.projector.frames` encoded into an MP4 (H.264) by the
ffmpeg that the imageio-ffmpeg wheel ships, in segments on worker processes, joined without re-encoding.
"""

from __future__ import annotations

import ctypes
import errno
import os
import subprocess
import sys
import tempfile
from fractions import Fraction
from typing import BinaryIO, Callable, Sequence

import numpy as np

from ...pool import stream_in_order
from ...progress import Progress
from ...projector.frames import Canvas, dot_stamp, frame_pixels, frame_weights, render
from ...projector.homography import Homography
from ...projector.pattern import Track

SEGMENT = 9000
"""About how many frames each separately encoded segment holds (five minutes at 30 fps): the frames are split
evenly into the nearest whole number of such segments, so that none is a short remainder encoded last, alone.
Segments encode on worker processes, each from a key frame, and are joined without re-encoding; their bounds follow
from the frame count alone, so the file is the same whatever the number of workers."""

QUANTISER = 8
"""libx264's constant quantiser. On the pattern's dots (prototype, 800 x 600) it keeps a dot's brightness-weighted
centre within 0.06 px of where the frame draws it, as a constant rate factor of 18 does, at three quarters of the
encoding time."""

ENCODING = ["-fflags", "+bitexact", "-flags:v", "+bitexact", "-map_metadata", "-1"]
"""ffmpeg's options for a file that is the same byte for byte on every run."""


def write_video(path: str, tracks: Sequence[Track], layout: np.ndarray, homography: Homography,
                colours: Sequence[tuple[int, int, int]], resolution: tuple[int, int], frame_rate: float,
                dot_radius_px: float, progress: Progress | None = None, block: int = 2000,
                rendering: str = "anti-aliased", jobs: int = 1, tile: int = 0) -> int:
    """Encode every frame of projector ``tile`` (whose ``homography`` it is) into an MP4 at ``path``, in segments of
    about SEGMENT frames on up to ``jobs`` processes; returns the number of frames."""
    frames = max(len(t.t) for t in tracks)
    count = max(1, round(frames / SEGMENT))
    bounds = [frames * k // count for k in range(count + 1)]
    spans = list(zip(bounds[:-1], bounds[1:]))
    job = (tracks, layout, homography, colours, resolution, frame_rate, dot_radius_px, block, rendering, tile)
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
    tracks, layout, homography, colours, resolution, frame_rate, dot_radius_px, block, rendering, tile = job
    stamp = dot_stamp(dot_radius_px)
    planar = resolution[0] % 2 == 0 and resolution[1] % 2 == 0
    with _Encoder(path, resolution, frame_rate, planar) as encoder:
        canvas = Canvas(resolution, encoder.held + 1) if planar else None
        for first in range(start, stop, block):
            last = min(first + block, stop)
            pixels = frame_pixels(tracks, layout, homography, first, last, rendering, tile)
            weights = frame_weights(tracks, first, last, tile)
            if canvas is None:
                for k in range(last - first):
                    encoder.send(render(pixels, k, colours, resolution, stamp, first + k == 0, dot_radius_px, weights))
            else:
                for planes in canvas.frames(pixels, colours, stamp, first == 0, dot_radius_px, weights):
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


def video_writer(tracks, layout, homography, colours, resolution, frame_rate, dot_radius_px,
                 progress: Progress | None = None, rendering: str = "anti-aliased",
                 jobs: int = 1, tile: int = 0) -> Callable[[BinaryIO], None]:
    """The video as a file writer for :func:`mslice.io.files.write_files`: ffmpeg writes to a path, so it goes via
    a hidden temporary beside the file being written, removed whatever happens."""

    def write(out: BinaryIO) -> None:
        name = getattr(out, "name", None)
        folder = os.path.dirname(name) if isinstance(name, str) else None
        handle, temporary = tempfile.mkstemp(prefix=".pattern.", suffix=".mslice-tmp.mp4", dir=folder or None)
        os.close(handle)
        try:
            write_video(temporary, tracks, layout, homography, colours, resolution, frame_rate, dot_radius_px, progress,
                        rendering=rendering, jobs=jobs, tile=tile)
            with open(temporary, "rb") as source:
                while chunk := source.read(1 << 20):
                    out.write(chunk)
        finally:
            os.unlink(temporary)

    return write
