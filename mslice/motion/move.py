"""What a move is: the protocol every motion primitive answers, the data they give, and moves as a whole.

A move is a fixed geometric path of the whole robot, parameterised by u in
[0, length]: it says where the base, the arm and the nozzle are for every u
(its state) and how fast each of them moves per unit of u (its rates). Timing
(how u runs in time) is decided later, by :mod:`mslice.motion.timing`, so
that one speed planner serves every primitive (:mod:`mslice.motion.moves`).
"""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass, replace
from typing import ClassVar, Protocol, Sequence

import numpy as np


class MoveKind(enum.IntEnum):
    """What a move does, as the schedule's ``motion`` column names it; the value is its code in a trajectory."""

    PRINT = 0
    TRAVEL = 1
    ARC = 2
    PIVOT = 3
    OVERPRINT = 4
    WAIT = 5
    LIFT = 6
    SWEEP = 7

    @property
    def label(self) -> str:
        """The name in files: ``print``, ``travel``, ``arc``, ``pivot``, ``overprint``, ``wait``, ``lift``, ``sweep``."""
        return self.name.lower()

    @classmethod
    def from_label(cls, label: str) -> "MoveKind":
        """The kind a file names; ValueError for a name that is none."""
        try:
            return cls[label.upper()]
        except KeyError:
            raise ValueError(f"unknown motion '{label}'") from None


@dataclass(frozen=True)
class Pose:
    """Base pose, arm angle and nozzle height: the robot's configuration between moves."""

    x: float
    y: float
    theta: float
    phi: float
    z: float

    @property
    def base(self) -> np.ndarray:
        return np.array([self.x, self.y])


@dataclass(frozen=True, eq=False)
class State:
    """Robot state at a set of u values; every field an array of the same length."""

    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    phi: np.ndarray
    z: np.ndarray
    nozzle_x: np.ndarray
    nozzle_y: np.ndarray


@dataclass(frozen=True, eq=False)
class Rates:
    """Derivatives per unit of u: signed base speed along the heading, turn rate, arm rate, z rate, nozzle speed,
    filament, and the base's speed to the left of its heading (zero for every move a differential drive makes)."""

    v: np.ndarray
    omega: np.ndarray
    phi: np.ndarray
    z: np.ndarray
    nozzle: np.ndarray
    feed: np.ndarray
    side: np.ndarray


class Move(Protocol):
    """What every move answers: the robot's state and rates at any u in [0, length], and what it is doing."""

    layer: int
    kind: MoveKind
    extruding: bool
    unit: ClassVar[str]
    """What u measures: ``mm`` (of nozzle or base travel, or of z), ``rad`` (turned) or ``s`` (waited)."""
    in_place: ClassVar[bool]
    """The robot turns on the spot, its base or its arm: the whole length is turning."""

    @property
    def circle(self) -> tuple[tuple[float, float], bool] | None:
        """The circle the nozzle runs on (its centre, and whether anticlockwise), for a G-code arc; None where it
        runs straight or stands still."""

    @property
    def length(self) -> float:
        """The range of u."""

    @property
    def rates_vary(self) -> bool:
        """Whether the rates change along u (the speed limits are then taken over a grid and the profile checked)."""

    def state(self, u) -> State:
        """The robot's state at each u."""

    def rates(self, u) -> Rates:
        """The derivatives per unit of u at each u."""


def on_layer(move: Move, layer: int, rise: float) -> Move:
    """The same move on another layer, ``rise`` mm higher: a layer that repeats the one below in plan repeats its
    moves."""
    heights = {name: getattr(move, name) + rise for name in ("z", "z0", "z1") if hasattr(move, name)}
    return replace(move, layer=layer, **heights)


def pose_at(move: Move, u: float) -> Pose:
    """The configuration ``move`` puts the robot in at ``u`` along it."""
    s = move.state(np.array([u]))
    return Pose(float(s.x[0]), float(s.y[0]), float(s.theta[0]), float(s.phi[0]), float(s.z[0]))


def pose_after(move: Move) -> Pose:
    """The configuration a move ends in."""
    return pose_at(move, move.length)


def entry_pose(moves: Sequence[Move]) -> Pose:
    """The configuration a list of moves starts from."""
    return pose_at(moves[0], 0.0)


def frozen_key(value, skip: tuple[str, ...] = ()) -> tuple:
    """A hashable key of a frozen input, derived from it whole: its type and every field but those named in ``skip``
    (at any depth) and private ones, arrays by their bytes, nested dataclasses by their own key. A cache keyed so
    cannot miss a field added later."""
    if dataclasses.is_dataclass(value):
        return (type(value).__name__,) + tuple(frozen_key(getattr(value, f.name), skip) for f in dataclasses.fields(value)
                                               if f.name not in skip and not f.name.startswith("_"))
    if isinstance(value, np.ndarray):
        return (value.dtype.str, value.shape, value.tobytes())
    if isinstance(value, (tuple, list)):
        return tuple(frozen_key(v, skip) for v in value)
    return value
