"""Learning the interaction matrix: accuracy against the camera model, training time and memory.

    python bench/bench_lbvs.py [--duration 100] [--dots 300]

For the default camera (pinhole, 62.2 x 48.8 deg) and a 160 deg fisheye, a
calibration run of ``--duration`` seconds (3,000 frames at 30 Hz) is
recorded from the camera model with ``--dots`` dots a frame and the
profile's noise, latency and dropouts, then trained; both with mslice's
mixed run and with the paper's straight runs and spins, trained the same way.
Each step runs as `mslice lbvs` runs it, in a child process, timed, with its
peak memory. Targets: the default camera's L_e within 2 % (median relative
Frobenius error over the central 90 % of the image), the fisheye's within
5 %, held-out flow error within 10 % of the noise floor, training in at
most 60 s and under 1 GB.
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

FISHEYE = ["--set", "camera.model=fisheye", "--set", "camera.fov=[2.792527,2.094395]"]
"""A 160 x 120 deg equidistant fisheye on the same sensor."""

CAMERAS = (("pinhole 62.2 x 48.8 deg", [], 0.02), ("fisheye 160 deg", FISHEYE, 0.05))
"""Each camera: its name, the synth options that make it, and the L_e error target."""

STYLES = ("mixed", "paper")

TRAIN_SECONDS, MEMORY_MB, FLOOR_SHARE = 60.0, 1024.0, 0.10


def mslice(*args: str) -> list[str]:
    return [sys.executable, "-m", "mslice", *args, "--quiet"]


def model_metrics(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as data:
        return json.loads(str(data["meta"]))["metrics"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=100.0, help="length of the calibration run (s)")
    parser.add_argument("--dots", type=int, default=300, help="dots tracked per frame")
    args = parser.parse_args()
    rows, verdicts = [], []
    with tempfile.TemporaryDirectory() as work:
        work = Path(work)
        for style in STYLES:
            run = work / f"{style}.run"
            measure(mslice("lbvs", "plan", "-o", str(run), "--style", style, "--duration", str(args.duration)),
                    work / "plan.log")
            for camera, options, target in CAMERAS:
                recording = work / f"{style}-{len(rows)}.npz"
                synth_s, synth_mb = measure(mslice("lbvs", "synth", str(run), "-o", str(recording),
                                                   "--max-dots", str(args.dots), *options), work / "synth.log")
                model = work / f"{style}-{len(rows)}.lbvs.npz"
                train_s, train_mb = measure(mslice("lbvs", "train", str(recording), "-o", str(model)), work / "train.log")
                m = model_metrics(model)
                rows.append((camera, style, m, synth_s, train_s, train_mb))
                if style == "mixed":
                    best = min(m["mlp"]["truth"]["median"], m["planar"]["truth"]["median"])
                    held = min(m["mlp"]["held_out_rms"], m["planar"]["held_out_rms"])
                    verdicts += [
                        (f"{camera}: L_e within {100 * target:g} % of the camera model's", best <= target,
                         f"{100 * best:.2f} %"),
                        (f"{camera}: held-out flow error within {100 * FLOOR_SHARE:g} % of the noise floor",
                         held <= (1 + FLOOR_SHARE) * m["noise_floor"], f"{held:.4f} px, floor {m['noise_floor']:.4f} px"),
                        (f"{camera}: training in at most {TRAIN_SECONDS:g} s", train_s <= TRAIN_SECONDS, f"{train_s:.1f} s"),
                        (f"{camera}: training under {MEMORY_MB:g} MB", train_mb < MEMORY_MB, f"{train_mb:.0f} MB"),
                    ]
    print("\n| camera | run | frames | MLP L_e error median / p90 | planar median / p90 | held-out flow MLP / planar "
          "| noise floor | latency found | default | synth s | train s | train MB |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for camera, style, m, synth_s, train_s, train_mb in rows:
        mlp, planar = m["mlp"], m["planar"]
        default = "mlp" if mlp["held_out_rms"] <= planar["held_out_rms"] else "planar"
        print(f"| {camera} | {style} | {m['frames']} | {100 * mlp['truth']['median']:.2f} % / "
              f"{100 * mlp['truth']['p90']:.2f} % | {100 * planar['truth']['median']:.2f} % / "
              f"{100 * planar['truth']['p90']:.2f} % | {mlp['held_out_rms']:.4f} / {planar['held_out_rms']:.4f} px | "
              f"{m['noise_floor']:.4f} px | {m['delay']:.3f} s | {default} | {synth_s:.1f} | {train_s:.1f} | "
              f"{train_mb:.0f} |")
    print_verdicts(verdicts)
    return 0 if all(ok for _, ok, _ in verdicts) else 1


if __name__ == "__main__":
    sys.exit(main())
