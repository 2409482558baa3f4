"""Stretches of a robot's print with its pattern drawn elsewhere: where the pattern goes, chosen per stretch.

One placement for a whole plan fails where the print's own shape leaves it no room: in a U's channel a base pivoting
at a corner sweeps a pattern 310 mm beside it onto the channel's other wall, while everywhere else that place is
best. The projector can draw the pattern anywhere the camera sees the floor, so the stretches where the plan's
placement fails for where the pattern is (invariants 7 and 9) draw it elsewhere in the camera's view, gliding there
and back (:class:`~mslice.projector.pattern.Stretch`) while the schedule is unchanged: the moves, their timing and
every other invariant stay as they were, and the checker verifies the plan with its stretches as with any other.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from ..check.checker import pattern_fails
from ..check.material import Material
from ..check.report import CheckParams
from ..motion.timing import Trajectory
from ..projector.pattern import GLIDE, PatternParams, Stretch, Track, planned_track

WINDOW = 8.0
"""s. The grain of a stretch: the print is looked at in windows this long, and a stretch spans whole ones."""

CHUNK = 40
"""Windows looked at together first; only a chunk that fails is looked at window by window."""

ROUNDS = 8
"""Times the stretches are worked out again where a glide between two places fails."""


def restretch(trajectories: Sequence[Trajectory], tracks: Sequence[Track], pattern: PatternParams,
              params: CheckParams, material: Material, offsets: Sequence[tuple[float, float]], makespan: float,
              jobs: int = 1) -> tuple[PatternParams, list[Track]] | None:
    """The pattern with stretches for every robot whose pattern fails where it is, drawn at the first of
    ``offsets`` (nearest first) that passes all through each stretch and its glides, and the tracks drawn so; None
    where some failing stretch has no such place."""
    stretches = [list(pattern.robot_stretches(r)) for r in range(len(trajectories))]
    tracks = list(tracks)
    windows = int(math.ceil(makespan / WINDOW))
    frames = int(round(WINDOW * pattern.frame_rate))
    for _ in range(ROUNDS):
        changed = False
        for robot in range(len(trajectories)):
            bad = _failing(trajectories, tracks, robot, pattern, params, material, windows, frames)
            if not bad.any():
                continue
            for s in stretches[robot]:
                bad[int(s.start // WINDOW):int(math.ceil(s.end / WINDOW))] = True
            found = _stretches(trajectories, tracks, robot, pattern, params, material, offsets, bad, frames,
                               makespan, jobs)
            if found is None:
                return None
            stretches[robot], changed = found, True
            placed = dataclasses.replace(pattern, stretches=tuple(tuple(s) for s in stretches))
            tracks[robot] = planned_track(trajectories[robot], placed, makespan, jobs, robot)
        pattern = dataclasses.replace(pattern, stretches=tuple(tuple(s) for s in stretches))
        if not changed:
            return pattern, tracks
    return None


def _failing(trajectories, tracks, robot: int, pattern: PatternParams, params: CheckParams, material: Material,
             windows: int, frames: int) -> np.ndarray:
    """Which windows of robot ``robot``'s track fail for where its pattern is: chunks of CHUNK windows first, then
    each window of a failing chunk."""
    bad = np.zeros(windows, dtype=bool)
    for chunk in range(0, windows, CHUNK):
        span = range(chunk, min(chunk + CHUNK, windows))
        if _fails(trajectories, tracks, robot, pattern, params, material, span.start * frames, span.stop * frames):
            for w in span:
                bad[w] = _fails(trajectories, tracks, robot, pattern, params, material, w * frames, (w + 1) * frames)
    return bad


def _fails(trajectories, tracks, robot: int, pattern, params, material, first: int, stop: int) -> bool:
    """Whether robot ``robot``'s pattern fails for where it is at frames ``first`` to ``stop`` of ``tracks``."""
    rows = slice(max(first, 0), stop)
    parts = [track.part(rows if k == robot else slice(0, 0)) for k, track in enumerate(tracks)]
    return len(parts[robot].t) > 0 and pattern_fails(trajectories, parts, robot, pattern, params, material)


def _stretches(trajectories, tracks, robot: int, pattern: PatternParams, params: CheckParams, material: Material,
               offsets, bad: np.ndarray, frames: int, makespan: float, jobs: int) -> list[Stretch] | None:
    """Stretches covering every ``bad`` window, greedily: from the first window not covered, the offset (nearest
    first) that passes longest from the glide before it on, until the windows are no longer bad and it can glide
    back; where it fails first, the next stretch takes over, gliding from it over that stretch's last glide."""
    drawn: dict[tuple[float, float], Track] = {}
    glide = int(math.ceil(GLIDE * pattern.frame_rate))
    windows = len(bad)
    # Stretches that do not touch are two glides apart: shorter gaps between failing windows are covered too.
    apart = int(math.ceil(2 * GLIDE / WINDOW))
    failing = np.flatnonzero(bad)
    bad = bad.copy()
    for a, b in zip(failing[:-1], failing[1:]):
        if b - a - 1 < apart:
            bad[a:b] = True

    def passes(offset, first: int, stop: int) -> bool:
        if offset not in drawn:
            held = dataclasses.replace(pattern, offset=offset, stretches=())
            drawn[offset] = planned_track(trajectories[robot], held, makespan, jobs, robot)
        there = list(tracks)
        there[robot] = drawn[offset]
        return not _fails(trajectories, there, robot, pattern, params, material, first, stop)

    found: list[Stretch] = []
    w = touching = 0  # touching: the window the last stretch ends before (0: none yet)
    while w < windows:
        if not bad[w]:
            w += 1
            continue
        after = found[-1].offset if found and touching == w else None
        best, chosen = w, None
        for offset in offsets:
            if offset == after or not passes(offset, w * frames - glide, (w + 1) * frames):
                continue
            end = w + 1
            while end < windows and (bad[end] or not passes(offset, end * frames, end * frames + glide)) \
                    and passes(offset, end * frames, (end + 1) * frames):
                end += 1
            if end > best:
                best, chosen = end, offset
            if end == windows or not bad[end]:
                break
        if chosen is None:
            return None
        found.append(Stretch(round(w * WINDOW, 6), round(best * WINDOW, 6),
                             (float(chosen[0]), float(chosen[1]))))
        w = touching = best
    return found
