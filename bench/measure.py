"""Timing and peak memory of a child process, and the verdict lines, shared by the bench scripts."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path
from typing import Iterable


def measure(command: list[str], log: Path, env: dict | None = None, cwd: Path | None = None,
            refusals: tuple[int, ...] = (), timeout: float | None = None) -> tuple[float, float]:
    """Run a command (in ``env`` and ``cwd``, default this one's); return its wall time (s) and peak resident memory
    (MB). An exit status other than 0 raises RuntimeError, but for those in ``refusals`` (the command said no:
    the caller reads why in ``log``). Past ``timeout`` s the command is killed, and a line saying so ends the log
    (its status is then -9: pass it in ``refusals`` to read it as a refusal).

    The peak comes from wait4's rusage, which also counts what the forking
    process held, so the calling script keeps itself small until all runs are done.
    """
    with log.open("wb") as out:
        start = time.perf_counter()
        process = subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT, env=env, cwd=cwd)
        timer = threading.Timer(timeout, process.kill) if timeout else None
        if timer:
            timer.start()
        _, status, usage = os.wait4(process.pid, 0)
        elapsed = time.perf_counter() - start
        if timer:
            timer.cancel()
    if timeout and elapsed >= timeout:
        with log.open("a") as out:
            out.write(f"timed out after {timeout:.0f} s\n")
    code = os.waitstatus_to_exitcode(status)
    if code != 0 and code not in refusals:
        raise RuntimeError(f"{command[0]} failed ({code}); see {log}")
    return elapsed, usage.ru_maxrss / 1024.0


def print_verdicts(verdicts: Iterable[tuple[str, bool, str]]) -> None:
    """One line per target: PASS or MISS, what it is, and the value measured."""
    print()
    for what, ok, value in verdicts:
        print(f"{'PASS' if ok else 'MISS'}  {what}: {value}")


def scratch(keep: Path | None, name: str) -> Path:
    """The folder a script works in: the one the user asked to ``keep``, or a fresh one that :func:`finish`
    removes."""
    work = keep or Path(tempfile.mkdtemp(prefix=f"mslice-bench-{name}-"))
    work.mkdir(parents=True, exist_ok=True)
    return work


def finish(verdicts: Iterable[tuple[str, bool, str]], work: Path, keep: Path | None) -> int:
    """Print the verdicts, remove the scratch folder ``work`` unless it is the one the user asked to ``keep``, and
    return the script's exit status (0: the figures are printed, whatever they say)."""
    print_verdicts(verdicts)
    if keep is None:
        shutil.rmtree(work, ignore_errors=True)
    return 0
