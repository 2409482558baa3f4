"""The replay page of the largest bundled job: its size, how long `mslice view` takes, and how soon it shows.

    python bench/bench_view.py [JOBDIR]

Without JOBDIR the bundled sword is sliced and split between two robots in a
temporary folder first (about four minutes). The page is written by
`mslice view` in a child process (timed, with its peak memory), then opened
three times in headless Chromium, which reports when its first frame was
drawn (from navigation start). Targets: the page at most 20 MB, the first
frame in under 2 s (median of three).
"""

from __future__ import annotations

import argparse
import html
import json
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

from measure import measure, print_verdicts  # noqa: E402

MSLICE = [sys.executable, "-m", "mslice"]


def first_frame_ms(page: Path) -> float:
    """When the page's first frame was drawn, in ms from navigation start, as headless Chromium reports it."""
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        raise SystemExit("Chromium is not installed (apt-get install chromium)")
    out = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--dump-dom",
                          "--virtual-time-budget=30000", f"file://{page}?probe="], capture_output=True, text=True,
                         timeout=300).stdout
    probe = json.loads(html.unescape(re.search(r'<pre id="probe">(.*?)</pre>', out, re.S).group(1)))
    if probe["errors"]:
        raise SystemExit(f"the page reported errors: {probe['errors']}")
    return float(probe["first_frame_ms"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("jobdir", nargs="?", type=Path)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        job = args.jobdir
        if job is None:
            job = scratch / "sword.job"
            measure(MSLICE + ["slice", str(ROOT / "examples" / "sword.stl"), "-o", str(job), "-q"], scratch / "slice.log")
            measure(MSLICE + ["split", str(job), "--robots", "2", "-q", "--no-previews"], scratch / "split.log")
        page = scratch / "view.html"
        seconds, peak = measure(MSLICE + ["view", str(job), "-o", str(page), "-q"], scratch / "view.log")
        size = page.stat().st_size / 1e6
        opened = [first_frame_ms(page) for _ in range(3)]
        first = statistics.median(opened)
        print("| job | page MB | mslice view s | peak MB | first frame ms (three opens) |")
        print("|---|---|---|---|---|")
        print(f"| {job.name} | {size:.1f} | {seconds:.1f} | {peak:.0f} | {' / '.join(f'{v:.0f}' for v in opened)} |")
        print_verdicts([("page at most 20 MB", size <= 20.0, f"{size:.1f} MB"),
                        ("first frame in under 2 s", first < 2000.0, f"{first:.0f} ms (median)")])


if __name__ == "__main__":
    main()
