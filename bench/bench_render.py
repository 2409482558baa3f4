"""Rendering speed of the projector video: frames per second of rendering and encoding.

    python bench/bench_render.py [--seconds 600] [--jobs N]

Two robots' patterns (the prototype profile's: 800 x 600 pixels, 30 fps)
drive circles over the floor for ``--seconds`` of print; the video is rendered
and encoded to MP4 exactly as `mslice pattern` does, on one worker and on
every core (segments of `SEGMENT` frames, joined without re-encoding).
Target: at least 50x real time (1,500 frames per second at 30 fps) on every
core, so that an hour's print renders in under 72 s.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import mslice.cli  # noqa: E402,F401  (first: BLAS single-threaded, as `mslice pattern` runs)
import numpy as np  # noqa: E402

from mslice.pool import cores  # noqa: E402
from mslice.profile import load_profile  # noqa: E402
from mslice.io.render.video import write_video  # noqa: E402
from mslice.projector import Track, pattern_params, robot_colours  # noqa: E402

TARGET = 50.0


def circling(robot: int, seconds: float, rate: float, homography) -> Track:
    frames = np.arange(int(seconds * rate) + 1)
    t = frames / rate
    angle = 0.002 * t + math.pi * (robot - 1)
    x, y = 500 * np.cos(angle), 350 * np.sin(angle)
    theta = angle + math.pi / 2
    pixels = homography.to_pixels(np.column_stack([x, y]))
    return Track(frames, t, x, y, theta, pixels[:, 0], pixels[:, 1], np.zeros(len(t)))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=600.0, help="seconds of print to render")
    parser.add_argument("--jobs", type=int, help="workers of the second run [default: every core]")
    args = parser.parse_args()
    profile = load_profile("prototype")
    pattern = pattern_params(profile)
    rate = profile.projector.frame_rate
    tracks = [circling(k, args.seconds, rate, pattern.homography) for k in (1, 2)]
    colours = robot_colours(2)
    radius = pattern.dot_radius_px
    rows = []
    with tempfile.TemporaryDirectory() as work:
        for jobs in sorted({1, args.jobs or cores()}):
            start = time.perf_counter()
            frames = write_video(str(Path(work) / f"bench{jobs}.mp4"), tracks, pattern.layout, pattern.homography,
                                 colours, pattern.resolution, rate, radius, jobs=jobs)
            elapsed = time.perf_counter() - start
            rows.append((jobs, frames, elapsed, (Path(work) / f"bench{jobs}.mp4").stat().st_size))
    print("\n| robots | resolution | frame rate | workers | frames | seconds | frames/s | x real time | MB |")
    print("|---|---|---|---|---|---|---|---|---|")
    w, h = pattern.resolution
    for jobs, frames, elapsed, size in rows:
        print(f"| 2 | {w}x{h} | {rate:g} | {jobs} | {frames} | {elapsed:.1f} | {frames / elapsed:.0f} | "
              f"{frames / elapsed / rate:.1f} | {size / 1e6:.1f} |")
    jobs, frames, elapsed, _ = rows[-1]
    fps = frames / elapsed
    print(f"\n{'PASS' if fps / rate >= TARGET else 'MISS'}  {fps / rate:.1f}x real time on {jobs} worker(s) "
          f"(target {TARGET:g}x): an hour's print renders in {3600 * rate / fps / 60:.1f} minutes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
