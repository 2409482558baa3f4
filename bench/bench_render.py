"""Rendering speed of the projector video: frames per second of rendering and encoding.

    python bench/bench_render.py [--seconds 300]

Two robots' patterns (the prototype profile's: 800 x 600 pixels, 30 fps)
drive circles over the floor for ``--seconds`` of print; the video is rendered
and encoded to MP4 exactly as `mslice pattern` does. Target: at least 10x
real time (300 frames per second at 30 fps), so that an hour's print renders
in under six minutes.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mslice.profile import load_profile  # noqa: E402
from mslice.projector import Track, pattern_params, robot_colours, write_video  # noqa: E402

TARGET = 10.0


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
    parser.add_argument("--seconds", type=float, default=300.0, help="seconds of print to render")
    args = parser.parse_args()
    profile = load_profile("prototype")
    pattern = pattern_params(profile)
    rate = profile.projector.frame_rate
    tracks = [circling(k, args.seconds, rate, pattern.homography) for k in (1, 2)]
    colours = robot_colours(2)
    radius = pattern.dot_radius_px
    with tempfile.TemporaryDirectory() as work:
        start = time.perf_counter()
        frames = write_video(str(Path(work) / "bench.mp4"), tracks, pattern.layout, pattern.homography, colours,
                             pattern.resolution, rate, radius)
        elapsed = time.perf_counter() - start
        size = (Path(work) / "bench.mp4").stat().st_size
    fps = frames / elapsed
    print("\n| robots | resolution | frame rate | frames | seconds | frames/s | x real time | MB |")
    print("|---|---|---|---|---|---|---|---|")
    w, h = pattern.resolution
    print(f"| 2 | {w}x{h} | {rate:g} | {frames} | {elapsed:.1f} | {fps:.0f} | {fps / rate:.1f} | {size / 1e6:.1f} |")
    print(f"\n{'PASS' if fps / rate >= TARGET else 'MISS'}  {fps / rate:.1f}x real time (target {TARGET:g}x): "
          f"an hour's print renders in {3600 * rate / fps / 60:.1f} minutes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
