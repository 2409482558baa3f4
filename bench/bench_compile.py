"""Compile rate and memory of `mslice split --robots 1`: seconds of print per second of compute.

    python bench/bench_compile.py [--keep DIR] [--ring-layers N]

Meshes: the bundled sword, and a ring of 0.8 m diameter with 10 mm walls,
100 layers of 0.4 mm tall (many hours of printing). Each is sliced with the
prototype profile, then compiled in a child process whose wall time and peak
memory are measured (files and the invariant check included). Targets: at
least 1000 s of print per second of compute, and under 2 GB peak memory for
the ring.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

from measure import measure, scratch  # noqa: E402  (bench/measure.py, beside this script)

ROOT = Path(__file__).resolve().parent.parent
TARGET_RATE = 1000.0
TARGET_MEMORY_MB = 2048.0


def make_ring(path: Path, layers: int) -> None:
    code = (
        "import sys, trimesh, shapely; from shapely.geometry import Point; "
        "ring = Point(0, 0).buffer(400, quad_segs=256).difference(Point(0, 0).buffer(390, quad_segs=256)); "
        "trimesh.creation.extrude_polygon(ring, 0.4 * int(sys.argv[2])).export(sys.argv[1])"
    )
    subprocess.run([sys.executable, "-c", code, str(path), str(layers)], check=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keep", type=Path, help="keep the jobs in this directory")
    parser.add_argument("--ring-layers", type=int, default=100, help="layers of the ring (100 in the target)")
    args = parser.parse_args()
    work = scratch(args.keep, "compile")
    ring = work / "ring.stl"
    make_ring(ring, args.ring_layers)
    mslice = [sys.executable, "-m", "mslice"]
    rows = []
    for name, mesh in (("sword", ROOT / "examples" / "sword.stl"), (f"ring 0.8 m, {args.ring_layers} layers", ring)):
        job = work / f"{mesh.stem}.job"
        subprocess.run(mslice + ["slice", str(mesh), "-o", str(job), "-q", "--no-previews"], check=True)
        seconds, memory = measure(mslice + ["split", str(job), "--robots", "1", "-q", "--no-previews"], work / f"{mesh.stem}.log")
        plan = json.loads((job / "job.json").read_text())
        printed = plan["plan"]["makespan"]
        rows.append((name, plan["layer_count"], printed, seconds, memory, plan["robots"][0]["samples"]))
    print(f"\nmeasured on {os.cpu_count()} cores (the compile itself runs on one)\n")
    print("| job | layers | print time (h) | samples | compute (s) | print s per compute s | peak MB |")
    print("|---|---|---|---|---|---|---|")
    for name, layers, printed, seconds, memory, samples in rows:
        print(f"| {name} | {layers} | {printed / 3600:.2f} | {samples} | {seconds:.1f} | {printed / seconds:.0f} | {memory:.0f} |")
    print()
    for name, _, printed, seconds, memory, _ in rows:
        rate = printed / seconds
        print(f"{'PASS' if rate >= TARGET_RATE else 'MISS'}  {name}: {rate:.0f} s of print per s of compute (target {TARGET_RATE:.0f})")
    ring_memory = rows[-1][4]
    print(f"{'PASS' if ring_memory <= TARGET_MEMORY_MB else 'MISS'}  ring peak memory {ring_memory:.0f} MB (target under {TARGET_MEMORY_MB:.0f})")
    if args.keep is None:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
