"""The ways a plan's moves are scheduled, tried in turn: robots sharing islands less where they cannot be kept
apart, partitions timed from a corner or from the seams, robots in step or not, travel sidestepping or only turning;
the first schedule that works at the most robots an island is kept."""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import Callable, Iterator, Sequence

import numpy as np

from ..constants import SAME_POINT
from ..errors import MsliceError
from ..fleet.blocks import plan_moves
from ..fleet.junctions import FleetShape
from ..fleet.partition import Partition, partition
from ..fleet.schedule import Schedule, schedule
from ..fleet.separation import Shapes
from ..motion.kinematics import Kinematics
from ..motion.move import Pose
from ..motion.path import PrintSettingsForMotion
from ..motion.timing import Limits, time_all
from ..pool import side_by_side
from ..progress import Progress
from ..projector.pattern import PatternParams
from ..slicing.walls import LayerWalls
from .homes import check_idle
from .placement import PatternOffImage, pattern_on_image
from .times import corner_origin, loop_times


@dataclass(frozen=True, eq=False)
class Setup:
    """What every try of one compile shares: the robot, the motion settings and limits, the robots' homes and the
    shapes the partition and the scheduler keep apart."""

    kin: Kinematics
    settings: PrintSettingsForMotion
    limits: Limits
    pattern: PatternParams
    outline: object
    poses: tuple[Pose, ...]
    fleet: FleetShape
    shapes: Shapes
    bead_width: float
    chosen_homes: str = ""
    """Where robots the profile and --homes give no home start and park, in words (empty: none such)."""
    elsewhere: tuple[tuple[float, float], ...] = ()
    """The places a stretch of the print may draw the pattern at instead (:mod:`mslice.plan.stretches`; none where
    the profile holds it in place)."""


@dataclass(frozen=True)
class _Try:
    """One way to schedule the robots: travel that sidesteps (``rated``) or only turns, robots in step or not."""

    rated: bool
    in_step: bool
    how: str


TRIES = (_Try(True, False, "not in step"), _Try(True, True, "in step"),
         _Try(False, False, "not in step, without sidesteps"))
"""The ways tried in turn. Robots sharing a loop chase each other round it, each on its own time; the scheduler's
waits are found greedily, and a small change of timing can lead two robots into a spot neither can leave: where
they find no way on their own, they start each pass together, then travel without sidesteps."""


def scheduled(walls: Sequence[LayerWalls], setup: Setup, robots: int, safety: float, report: Progress, jobs: int,
               known: dict) -> Iterator[tuple[Partition, Schedule, dict[int, float], list[str], str]]:
    """The schedules that work, most robots on an island first: each as the partition, the schedule, the wall edge
    passes leave out, the notes of what failed on the way (one list, added to as it goes) and how the schedule was
    made.

    Robots that cannot be kept apart sharing islands share them less, down to
    one robot an island. At each share level the loops are timed for the
    partition from a corner fixed by their shape, then (where that differs)
    from their seams (see :func:`~mslice.plan.times.loop_times`): the greedy
    schedule swings with the junctions, so another partition may work where
    one does not. Each partition goes through TRIES (one, for one robot) and
    yields the first that works. A level where three or more robots chasing
    each other round an island would meet even at the best junctions found
    (the partition's rough picture) is not scheduled: waits would have to part
    them all the way round, and the greedy search would spend minutes finding
    out whether any can. Raises :class:`MsliceError` listing every failure
    where none works.
    """
    timings = [loop_times(setup.kin, setup.settings, setup.limits, known)]
    if robots > 1 and any(np.linalg.norm(corner_origin(loop) - loop.points[0]) > SAME_POINT
                          for lw in walls for loop in lw.loops):
        timings.append(loop_times(setup.kin, setup.settings, setup.limits, known, from_corner=False))
    starts = [setup.kin.nozzle([h.x], [h.y], [h.theta], [h.phi])[0] for h in setup.poses]
    plain = dataclasses.replace(setup.settings, drive_speed=math.inf, turn_speed=math.inf)
    notes: list[str] = []
    off_image: dict[str, PatternOffImage] = {}
    """The notes of ways dropped because a pattern leaves the image: where there are any, another placement may
    let those ways work."""
    for share in range(robots, 0, -1):
        for timed_from, times in zip(("corners", "seams"), timings):
            label = f"with up to {share} robot{'s' if share > 1 else ''} on an island"
            if len(timings) > 1 and share > 1:
                label += f", loops timed from their {timed_from}"
            report("partitioning the layers", 0, 1)
            split = partition(walls, robots, times, setup.fleet, starts, share)
            if split.crossing:
                notes.append(f"{label}: on {split.crossing} island(s) three or more robots chasing each other round "
                             "would meet at the best junctions found")
                break
            try:
                check_idle(split, setup.poses, setup.outline, setup.kin, safety, setup.fleet.dots,
                           setup.fleet.dot_radius)
            except MsliceError as exc:
                notes.append(f"{label}: {exc}")
                break
            yield from _tried(walls, setup, robots, split, label, plain, report, jobs, known, notes, off_image)
            if share == 1:
                break
    refusal = "; ".join(dict.fromkeys(notes))
    if off_image:
        raise PatternOffImage([pose for exc in off_image.values() for pose in exc.poses], refusal)
    raise MsliceError(refusal)


@dataclass(eq=False)
class _Moves:
    """A partition's moves, planned with travel that sidesteps or not, and the tries that schedule them."""

    tries: list[_Try]
    blocks: list
    left_out: dict[int, float]
    timed: list

    def works(self, setup: Setup) -> list[Callable[[], Schedule]]:
        return [functools.partial(schedule, self.blocks, self.timed, setup.poses, setup.shapes, setup.bead_width,
                                  in_step=attempt.in_step) for attempt in self.tries]


def _tries(robots: int) -> tuple[_Try, ...]:
    """The TRIES for ``robots`` robots: one robot needs no other."""
    return TRIES[:1] if robots == 1 else TRIES


def _moves(walls: Sequence[LayerWalls], setup: Setup, robots: int, split: Partition, rated: bool,
           plain: PrintSettingsForMotion, report: Progress, jobs: int, known: dict) -> _Moves:
    """``split``'s moves planned (travel that sidesteps if ``rated``) and timed, for its tries of that kind; raises
    :class:`PatternOffImage` at the first move that takes a pattern off the image, before the rest are planned."""
    report(f"planning moves for {robots} robot(s)", 0, 1)
    blocks, left_out = plan_moves(walls, split.work, setup.kin, setup.settings if rated else plain, setup.poses, jobs,
                                  watch=functools.partial(pattern_on_image, setup.pattern, elsewhere=setup.elsewhere))
    report("timing moves", 0, 1)
    timed = time_all([b.moves for robot_blocks in blocks for b in robot_blocks], setup.limits, jobs, known)
    counts = np.cumsum([0] + [len(robot_blocks) for robot_blocks in blocks])
    return _Moves([attempt for attempt in _tries(robots) if attempt.rated == rated], blocks, left_out,
                  [timed[a:b] for a, b in zip(counts[:-1], counts[1:])])


def _tried(walls: Sequence[LayerWalls], setup: Setup, robots: int, split: Partition, label: str,
           plain: PrintSettingsForMotion, report: Progress, jobs: int, known: dict, notes: list[str],
           off_image: dict) -> Iterator[tuple[Partition, Schedule, dict[int, float], list[str], str]]:
    """The first of the tries that schedules ``split`` (none where none does, each failure noted, in ``off_image``
    too where a pattern leaves the image)."""
    for rated in dict.fromkeys(attempt.rated for attempt in _tries(robots)):
        try:
            moves = _moves(walls, setup, robots, split, rated, plain, report, jobs, known)
        except PatternOffImage as exc:
            if robots == 1:
                raise
            if f"{label}: {exc}" not in notes:  # the travel without sidesteps may meet it again
                notes.append(f"{label}: {exc}")
                off_image[notes[-1]] = exc
            continue
        report("scheduling", 0, 1)
        # The tries of one plan of moves run side by side; the first in TRIES' order that works is taken.
        with side_by_side(moves.works(setup), jobs) as results:
            found = _first_works(moves, results, split, label, notes)
        if found is not None:
            yield found
            return


def _first_works(moves: _Moves, results: Sequence[Callable[[], Schedule]], split: Partition, label: str,
                 notes: list[str]) -> tuple | None:
    """The first of ``moves``' tries whose result is a schedule, as :func:`_tried` yields it; each failure before
    it noted."""
    for attempt, result in zip(moves.tries, results):
        how = f"{label}, {attempt.how}"
        try:
            return split, result(), moves.left_out, notes, how
        except MsliceError as exc:
            notes.append(f"{how}: {exc}")
    return None
