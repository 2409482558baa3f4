"""Learning the interaction matrix: accuracy against the camera model, per column, for five cameras; training time
and memory.

    python bench/bench_lbvs.py [--duration 100] [--dots 300] [--styles mixed paper]

Five cameras, each recorded from the camera model during a calibration run
of ``--duration`` seconds (3,000 frames at 30 Hz) with ``--dots`` dots a
frame and the profile's noise, latency and dropouts, then trained with the
robot's profile as a user would give it: the default camera (pinhole, 62.2
x 48.8 deg, on the right of the body); a pinhole with a non-square field of
view looking backwards; a radial-tangential lens (k1 = -0.25); a 160 deg
fisheye on a mount turned 70 deg from the default; and the default camera
pitched 8 deg off its profile value (the recording's truth is the pitched
camera, the profile the robot trains with says otherwise). Each step runs as
`mslice lbvs` runs it, in a child process, timed, with its peak memory.
Targets, for the model's default fit: each column's error against the true
interaction matrix (v and omega, each relative to its own true norm) over
every pixel that sees the floor within 1.2 m past the body, median at most
0.5 % and 90th percentile at most 1.5 %, on every camera; held-out flow
error within 10 % of the noise floor; training in at most 60 s and under
1 GB.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

from measure import measure, print_verdicts  # noqa: E402

def _sets(**keys) -> list[str]:
    return [part for key, value in keys.items() for part in ("--set", f"camera.{key}={value}")]


DEFAULT_PITCH = 0.82
"""rad: the default camera's pitch down (the profile's camera.mount_angles)."""

CAMERAS = (
    ("default pinhole 62.2 x 48.8 deg", [], []),
    ("pinhole 80 x 40 deg, looking backwards",
     _sets(fov="[1.396263,0.698132]", mount="[-100,0,205]", mount_angles="[3.141593,0.82,0]"), None),
    ("radtan, k1 = -0.25", _sets(model="radtan", distortion="[-0.25,0.05,0.001,-0.001]"), None),
    ("fisheye 160 deg, mount turned 70 deg",
     _sets(model="fisheye", fov="[2.792527,2.094395]", mount_angles="[-0.349066,0.82,0]"), None),
    ("default, pitched 8 deg off the profile", _sets(mount_angles=f"[-1.570796,{DEFAULT_PITCH + 0.139626:.6f},0]"), []),
)
"""Each camera: its name, the synth options that make its recording (the truth), and the profile options the robot
trains with (None: the same as the truth's; the pitched camera trains with the default profile)."""

STYLES = ("mixed", "paper")

MEDIAN, P90 = 0.005, 0.015
"""Targets of each column's error, median and 90th percentile."""

TRAIN_SECONDS, MEMORY_MB, FLOOR_SHARE = 60.0, 1024.0, 0.10


def mslice(*args: str) -> list[str]:
    return [sys.executable, "-m", "mslice", *args, "--quiet"]


def model_metrics(path: Path) -> dict:
    """The model's metrics, with the fit it holds as its default."""
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
    return {**meta["metrics"], "default": meta["default"]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=100.0, help="length of the calibration run (s)")
    parser.add_argument("--dots", type=int, default=300, help="dots tracked per frame")
    parser.add_argument("--styles", nargs="+", choices=STYLES, default=list(STYLES), help="calibration runs to try")
    args = parser.parse_args()
    rows, verdicts = [], []
    with tempfile.TemporaryDirectory() as work:
        work = Path(work)
        for style in args.styles:
            run = work / f"{style}.run"
            measure(mslice("lbvs", "plan", "-o", str(run), "--style", style, "--duration", str(args.duration)),
                    work / "plan.log")
            for camera, truth, given in CAMERAS:
                recording = work / f"{style}-{len(rows)}.npz"
                synth_s, _ = measure(mslice("lbvs", "synth", str(run), "-o", str(recording), "--max-dots",
                                            str(args.dots), *truth), work / "synth.log")
                model = work / f"{style}-{len(rows)}.lbvs.npz"
                train_s, train_mb = measure(mslice("lbvs", "train", str(recording), "-o", str(model),
                                                   *(truth if given is None else given)), work / "train.log")
                m = model_metrics(model)
                rows.append((camera, style, m, synth_s, train_s, train_mb))
                if style == "mixed":
                    verdicts += _verdicts(camera, m, train_s, train_mb)
    print("\n| camera | run | default | v median / p90 | omega median / p90 | MLP v / omega median | planar v / omega "
          "median | held-out flow (default) | noise floor | latency | train s | train MB |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for camera, style, m, synth_s, train_s, train_mb in rows:
        default = m["default"]
        c = m[default]["truth"]["columns"]
        others = " | ".join(f"{100 * m[f]['truth']['columns']['v']['median']:.2f} / "
                            f"{100 * m[f]['truth']['columns']['omega']['median']:.2f} %" for f in ("mlp", "planar"))
        print(f"| {camera} | {style} | {default} | {100 * c['v']['median']:.3f} / {100 * c['v']['p90']:.3f} % | "
              f"{100 * c['omega']['median']:.3f} / {100 * c['omega']['p90']:.3f} % | {others} | "
              f"{m[default]['held_out_rms']:.4f} px | {m['noise_floor']:.4f} px | {m['delay']:.3f} s | "
              f"{train_s:.1f} | {train_mb:.0f} |")
    print_verdicts(verdicts)
    return 0 if all(ok for _, ok, _ in verdicts) else 1


def _verdicts(camera: str, m: dict, train_s: float, train_mb: float) -> list[tuple[str, bool, str]]:
    default = m["default"]
    columns = m[default]["truth"]["columns"]
    held = m[default]["held_out_rms"]
    out = []
    for name in ("v", "omega"):
        c = columns[name]
        out.append((f"{camera}: the default fit's ({default}) {name} column within {100 * MEDIAN:g} % median and "
                    f"{100 * P90:g} % p90 over {columns['pixels']} pixels", c["median"] <= MEDIAN and c["p90"] <= P90,
                    f"{100 * c['median']:.3f} % / {100 * c['p90']:.3f} %"))
    return out + [
        (f"{camera}: held-out flow error within {100 * FLOOR_SHARE:g} % of the noise floor",
         held <= (1 + FLOOR_SHARE) * m["noise_floor"], f"{held:.4f} px, floor {m['noise_floor']:.4f} px"),
        (f"{camera}: training in at most {TRAIN_SECONDS:g} s", train_s <= TRAIN_SECONDS, f"{train_s:.1f} s"),
        (f"{camera}: training under {MEMORY_MB:g} MB", train_mb < MEMORY_MB, f"{train_mb:.0f} MB"),
    ]


if __name__ == "__main__":
    sys.exit(main())
