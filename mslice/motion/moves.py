"""Motion primitives: each a fixed geometric path of the whole robot, parameterised by u.

A move says where the base, the arm and the nozzle are for every u in
[0, length], and how fast each of them moves per unit of u (its rates).
Timing (how u runs in time) is decided later, by :mod:`mslice.motion.timing`, so
that one speed planner serves every primitive.

Primitives (docs/architecture.md, kinematic redundancy):

- ``PrintLine``: the nozzle runs along a straight piece of wall, extruding,
  while the arm direction alpha stays fixed (the base drives parallel to the
  wall) or blends linearly from one value to another (the base drives a curve).
- ``PrintArc``: the nozzle runs along a circular piece of wall, extruding,
  the whole robot turning rigidly about the circle's centre.
- ``ArcAround``: the nozzle stands on a vertex while alpha sweeps; the base
  drives a circle of radius reach around it, the arm fixed across its heading.
- ``Pivot``: the base turns in place. With compensation the arm turns the
  other way and the nozzle stands still; without, the arm is fixed and the
  nozzle swings on a circle round the base: lifted on travel, or printing in
  the fixed-arm corner mode (a ``sweep``).
- ``Drive``: the base drives straight with the arm fixed (travel, nozzle lifted).
- ``Lift``: only z moves (and the filament is retracted or primed).
- ``Wait``: the robot holds still (for another robot, or for the layer below).

Each move has a kind (:class:`MoveKind`): what the schedule's ``motion``
column says the robot is doing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import ClassVar

import numpy as np

from ..constants import HEADING_GRID, RATE_FLOOR, RATE_STEP, SAME_POINT
from .move import MoveKind, Rates, State


def unit_vectors(angle):
    """Unit vectors (n, 2) along the angles (world)."""
    return np.column_stack([np.cos(angle), np.sin(angle)])


def line_base_velocity(direction: float, reach: float, rate: float, alpha) -> np.ndarray:
    """Base velocities (n, 2) per mm of nozzle along a straight wall at ``direction``, the arm direction ``alpha``
    turning ``rate`` rad per mm: what :func:`arm_root` of a line gives, differentiated."""
    d = np.array([math.cos(direction), math.sin(direction)])
    return d[None, :] + reach * rate * np.column_stack([np.sin(alpha), -np.cos(alpha)])


def arm_tip(base: np.ndarray, reach: float, alpha) -> np.ndarray:
    """Nozzles (n, 2) of an arm of ``reach`` jointed at ``base`` (n, 2 or 1, 2) pointing along ``alpha`` (world)."""
    return base + reach * unit_vectors(alpha)


def arm_root(nozzle: np.ndarray, reach: float, alpha) -> np.ndarray:
    """Base centres (n, 2) that put the nozzle at ``nozzle`` with the arm along ``alpha``: :func:`arm_tip` undone."""
    return nozzle - reach * unit_vectors(alpha)


def _held_tip(base: np.ndarray, reach: float, angle: float) -> np.ndarray:
    """The nozzle (2,) of a robot holding still with its arm along ``angle`` (world)."""
    return base + reach * np.array([math.cos(angle), math.sin(angle)])


def _const(value, n):
    return np.full(n, float(value))


@dataclass(frozen=True, eq=False)
class PrintLine:
    """Nozzle from ``start`` along ``direction`` for ``length`` mm, alpha from ``alpha0`` to ``alpha1``."""

    layer: int
    start: np.ndarray
    direction: float
    length: float
    alpha0: float
    alpha1: float
    reach: float
    z: float
    feed_per_mm: float
    theta_hint: float
    kind: MoveKind = MoveKind.PRINT
    extruding: bool = True
    _grid: tuple = field(default=(), repr=False)

    unit: ClassVar[str] = "mm"
    in_place: ClassVar[bool] = False
    circle: ClassVar[None] = None

    def __post_init__(self):
        u = np.linspace(0.0, self.length, HEADING_GRID)
        raw = self._base_direction_raw(u)
        # The heading follows the base's path; it may drive backwards through a cusp, so unwrap modulo pi.
        theta = np.unwrap(raw, period=math.pi)
        theta += math.pi * np.round((self.theta_hint - theta[0]) / math.pi)
        object.__setattr__(self, "_grid", (u, theta))

    @property
    def rates_vary(self) -> bool:
        """An arm blending from one direction to another turns the base as it goes."""
        return self.alpha0 != self.alpha1

    def _base_velocity(self, u):
        u = np.asarray(u, dtype=np.float64)
        rate = (self.alpha1 - self.alpha0) / self.length
        return line_base_velocity(self.direction, self.reach, rate, self.alpha0 + rate * u)

    def _base_direction_raw(self, u):
        b = self._base_velocity(u)
        return np.arctan2(b[:, 1], b[:, 0])

    def _theta(self, u):
        grid_u, grid_theta = self._grid
        guess = np.interp(u, grid_u, grid_theta)
        raw = self._base_direction_raw(u)
        return raw + math.pi * np.round((guess - raw) / math.pi)

    def state(self, u) -> State:
        u = np.asarray(u, dtype=np.float64)
        d = np.array([math.cos(self.direction), math.sin(self.direction)])
        nozzle = self.start[None, :] + u[:, None] * d[None, :]
        alpha = self.alpha0 + (self.alpha1 - self.alpha0) * u / self.length
        base = arm_root(nozzle, self.reach, alpha)
        theta = self._theta(u)
        return State(base[:, 0], base[:, 1], theta, alpha - theta, _const(self.z, len(u)), nozzle[:, 0], nozzle[:, 1])

    def rates(self, u) -> Rates:
        u = np.asarray(u, dtype=np.float64)
        n = len(u)
        theta = self._theta(u)
        b = self._base_velocity(u)
        v = b[:, 0] * np.cos(theta) + b[:, 1] * np.sin(theta)
        eps = RATE_STEP * max(self.length, SAME_POINT)
        lo, hi = np.clip(u - eps, 0, self.length), np.clip(u + eps, 0, self.length)
        omega = (self._theta(hi) - self._theta(lo)) / np.maximum(hi - lo, RATE_FLOOR)
        alpha_rate = (self.alpha1 - self.alpha0) / self.length
        return Rates(v, omega, alpha_rate - omega, np.zeros(n), np.ones(n), _const(self.feed_per_mm, n), np.zeros(n))

    @property
    def end(self) -> np.ndarray:
        return self.start + self.length * np.array([math.cos(self.direction), math.sin(self.direction)])

    def split(self, at: float) -> tuple["PrintLine", "PrintLine"]:
        """The line cut ``at`` mm along it: the two lines that print it in turn."""
        alpha = self.alpha0 + (self.alpha1 - self.alpha0) * at / self.length
        theta = float(self.state(np.array([at])).theta[0])
        start = self.start + at * np.array([math.cos(self.direction), math.sin(self.direction)])
        return (replace(self, length=at, alpha1=alpha),
                replace(self, start=start, length=self.length - at, alpha0=alpha, theta_hint=theta))

    def reversed(self) -> "PrintLine":
        """The same line printed the other way, the base retracing its track, the arm as it was."""
        theta = float(self.state(np.array([self.length])).theta[0])
        return replace(self, start=self.end, direction=self.direction + math.pi, alpha0=self.alpha1,
                       alpha1=self.alpha0, theta_hint=theta)


@dataclass(frozen=True, eq=False)
class PrintArc:
    """Nozzle along a circular arc of a wall, extruding; u is the arc length.

    The arm keeps a fixed angle ``offset`` to the arc's tangent, so the whole
    robot turns rigidly about the arc's centre: the base drives a concentric
    circle at constant speed and turn rate, the arm fixed.
    """

    layer: int
    centre: np.ndarray
    radius: float
    psi0: float
    sweep: float
    offset: float
    reach: float
    z: float
    feed_per_mm: float
    theta0: float
    kind: MoveKind = MoveKind.PRINT
    extruding: bool = True

    unit: ClassVar[str] = "mm"
    in_place: ClassVar[bool] = False
    rates_vary: ClassVar[bool] = False

    @property
    def length(self) -> float:
        return abs(self.sweep) * self.radius

    @property
    def sign(self) -> float:
        return 1.0 if self.sweep >= 0 else -1.0

    @property
    def circle(self) -> tuple[tuple[float, float], bool]:
        """The nozzle runs on the arc's circle: its centre, and whether anticlockwise."""
        return (float(self.centre[0]), float(self.centre[1])), self.sweep > 0

    def alpha_at(self, u) -> np.ndarray:
        psi = self.psi0 + self.sign * np.asarray(u, dtype=np.float64) / self.radius
        return psi + self.sign * math.pi / 2 + self.offset

    def base_velocity(self) -> np.ndarray:
        """Base velocity per mm of nozzle travel at u = 0."""
        tangent = self.psi0 + self.sign * math.pi / 2
        alpha = tangent + self.offset
        rate = self.sign / self.radius
        return np.array([math.cos(tangent), math.sin(tangent)]) + self.reach * rate * np.array([math.sin(alpha), -math.cos(alpha)])

    def state(self, u) -> State:
        u = np.asarray(u, dtype=np.float64)
        psi = self.psi0 + self.sign * u / self.radius
        nozzle = self.centre[None, :] + self.radius * unit_vectors(psi)
        alpha = self.alpha_at(u)
        base = arm_root(nozzle, self.reach, alpha)
        theta = self.theta0 + self.sign * u / self.radius
        return State(base[:, 0], base[:, 1], theta, alpha - theta, _const(self.z, len(u)), nozzle[:, 0], nozzle[:, 1])

    def split(self, at: float) -> tuple["PrintArc", "PrintArc"]:
        """The arc cut ``at`` mm along it: the two arcs that print it in turn."""
        turned = self.sign * at / self.radius
        return (replace(self, sweep=turned),
                replace(self, psi0=self.psi0 + turned, sweep=self.sweep - turned, theta0=self.theta0 + turned))

    def reversed(self) -> "PrintArc":
        """The same arc printed the other way, the whole robot turning back about its centre, the arm as it was."""
        return replace(self, psi0=self.psi0 + self.sweep, sweep=-self.sweep, offset=self.offset + self.sign * math.pi,
                       theta0=self.theta0 + self.sweep)

    def rates(self, u) -> Rates:
        n = len(np.asarray(u))
        b = self.base_velocity()
        v = b[0] * math.cos(self.theta0) + b[1] * math.sin(self.theta0)
        side = b[1] * math.cos(self.theta0) - b[0] * math.sin(self.theta0)
        return Rates(_const(v, n), _const(self.sign / self.radius, n), np.zeros(n), np.zeros(n), np.ones(n),
                     _const(self.feed_per_mm, n), _const(side, n))


@dataclass(frozen=True, eq=False)
class ArcAround:
    """Nozzle still at ``vertex``; alpha sweeps by ``sweep`` rad; u is the swept angle, 0 to |sweep|."""

    layer: int
    vertex: np.ndarray
    alpha0: float
    sweep: float
    reach: float
    z: float
    theta0: float
    kind: MoveKind = MoveKind.ARC
    extruding: bool = False

    unit: ClassVar[str] = "rad"
    in_place: ClassVar[bool] = False
    circle: ClassVar[None] = None
    rates_vary: ClassVar[bool] = False

    @property
    def length(self) -> float:
        return abs(self.sweep)

    @property
    def sign(self) -> float:
        return 1.0 if self.sweep >= 0 else -1.0

    def state(self, u) -> State:
        u = np.asarray(u, dtype=np.float64)
        alpha = self.alpha0 + self.sign * u
        base = arm_root(self.vertex[None, :], self.reach, alpha)
        theta = self.theta0 + self.sign * u
        n = len(u)
        return State(base[:, 0], base[:, 1], theta, alpha - theta, _const(self.z, n), _const(self.vertex[0], n), _const(self.vertex[1], n))

    def rates(self, u) -> Rates:
        n = len(np.asarray(u))
        # The base moves along its heading at reach per radian, forward or backward as theta0 says.
        heading = np.array([math.cos(self.theta0), math.sin(self.theta0)])
        tangent = self.sign * self.reach * np.array([math.sin(self.alpha0), -math.cos(self.alpha0)])
        v = float(np.dot(heading, tangent))
        side = float(np.dot([-heading[1], heading[0]], tangent))
        return Rates(_const(v, n), _const(self.sign, n), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n),
                     _const(side, n))


@dataclass(frozen=True, eq=False)
class Pivot:
    """Base turns in place by ``turn`` rad from ``theta0``; u is the turned angle, 0 to |turn|.

    With ``compensate`` the arm turns the other way (phi = alpha - theta) and
    the nozzle stands still; otherwise phi stays ``phi0`` and the nozzle swings
    on a circle of radius reach round ``base``, laying ``feed_per_mm`` of
    filament per mm of nozzle travel when ``extruding``.
    """

    layer: int
    base: np.ndarray
    theta0: float
    turn: float
    phi0: float
    reach: float
    z: float
    compensate: bool
    kind: MoveKind = MoveKind.PIVOT
    extruding: bool = False
    feed_per_mm: float = 0.0

    unit: ClassVar[str] = "rad"
    in_place: ClassVar[bool] = True
    rates_vary: ClassVar[bool] = False

    @property
    def length(self) -> float:
        return abs(self.turn)

    @property
    def sign(self) -> float:
        return 1.0 if self.turn >= 0 else -1.0

    @property
    def circle(self) -> tuple[tuple[float, float], bool] | None:
        """Without compensation the nozzle swings on a circle round the base (centre, anticlockwise?); with it,
        it stands still."""
        return None if self.compensate else ((float(self.base[0]), float(self.base[1])), self.turn > 0)

    def state(self, u) -> State:
        u = np.asarray(u, dtype=np.float64)
        n = len(u)
        theta = self.theta0 + self.sign * u
        phi = self.phi0 - self.sign * u if self.compensate else _const(self.phi0, n)
        nozzle = arm_tip(self.base[None, :], self.reach, theta + phi)
        return State(_const(self.base[0], n), _const(self.base[1], n), theta, phi, _const(self.z, n), nozzle[:, 0], nozzle[:, 1])

    def rates(self, u) -> Rates:
        n = len(np.asarray(u))
        arm = -self.sign if self.compensate else 0.0
        nozzle = 0.0 if self.compensate else self.reach
        feed = nozzle * self.feed_per_mm if self.extruding else 0.0
        return Rates(np.zeros(n), _const(self.sign, n), _const(arm, n), np.zeros(n), _const(nozzle, n), _const(feed, n),
                     np.zeros(n))


@dataclass(frozen=True, eq=False)
class Drive:
    """Base drives straight from ``base`` along ``theta`` for ``length`` mm (negative: backwards), arm fixed."""

    layer: int
    base: np.ndarray
    theta: float
    distance: float
    phi: float
    reach: float
    z: float
    kind: MoveKind = MoveKind.TRAVEL
    extruding: bool = False

    unit: ClassVar[str] = "mm"
    in_place: ClassVar[bool] = False
    circle: ClassVar[None] = None
    rates_vary: ClassVar[bool] = False

    @property
    def length(self) -> float:
        return abs(self.distance)

    def state(self, u) -> State:
        u = np.asarray(u, dtype=np.float64)
        n = len(u)
        step = math.copysign(1.0, self.distance)
        heading = np.array([math.cos(self.theta), math.sin(self.theta)])
        base = self.base[None, :] + step * u[:, None] * heading[None, :]
        nozzle = arm_tip(base, self.reach, _const(self.theta + self.phi, n))
        return State(base[:, 0], base[:, 1], _const(self.theta, n), _const(self.phi, n), _const(self.z, n), nozzle[:, 0], nozzle[:, 1])

    def rates(self, u) -> Rates:
        n = len(np.asarray(u))
        return Rates(_const(math.copysign(1.0, self.distance), n), np.zeros(n), np.zeros(n), np.zeros(n), np.ones(n),
                     np.zeros(n), np.zeros(n))


@dataclass(frozen=True, eq=False)
class Lift:
    """Only z moves, from ``z0`` to ``z1``; the filament moves ``filament`` mm meanwhile (negative: retract)."""

    layer: int
    base: np.ndarray
    theta: float
    phi: float
    reach: float
    z0: float
    z1: float
    filament: float
    kind: MoveKind = MoveKind.LIFT
    extruding: bool = False

    unit: ClassVar[str] = "mm"
    in_place: ClassVar[bool] = False
    circle: ClassVar[None] = None
    rates_vary: ClassVar[bool] = False

    @property
    def length(self) -> float:
        return abs(self.z1 - self.z0)

    def state(self, u) -> State:
        u = np.asarray(u, dtype=np.float64)
        n = len(u)
        z = self.z0 + math.copysign(1.0, self.z1 - self.z0) * u
        nozzle = _held_tip(self.base, self.reach, self.theta + self.phi)
        return State(_const(self.base[0], n), _const(self.base[1], n), _const(self.theta, n), _const(self.phi, n), z,
                     _const(nozzle[0], n), _const(nozzle[1], n))

    def rates(self, u) -> Rates:
        n = len(np.asarray(u))
        feed = self.filament / self.length if self.length > 0 else 0.0
        return Rates(np.zeros(n), np.zeros(n), np.zeros(n), _const(math.copysign(1.0, self.z1 - self.z0), n), np.zeros(n),
                     _const(feed, n), np.zeros(n))


@dataclass(frozen=True, eq=False)
class ArmTurn:
    """Only the arm turns, by ``turn`` rad from ``phi0``; base still, the (lifted) nozzle swings."""

    layer: int
    base: np.ndarray
    theta: float
    phi0: float
    turn: float
    reach: float
    z: float
    kind: MoveKind = MoveKind.TRAVEL
    extruding: bool = False

    unit: ClassVar[str] = "rad"
    in_place: ClassVar[bool] = True
    circle: ClassVar[None] = None
    rates_vary: ClassVar[bool] = False

    @property
    def length(self) -> float:
        return abs(self.turn)

    def state(self, u) -> State:
        u = np.asarray(u, dtype=np.float64)
        n = len(u)
        phi = self.phi0 + math.copysign(1.0, self.turn) * u
        nozzle = arm_tip(self.base[None, :], self.reach, self.theta + phi)
        return State(_const(self.base[0], n), _const(self.base[1], n), _const(self.theta, n), phi, _const(self.z, n),
                     nozzle[:, 0], nozzle[:, 1])

    def rates(self, u) -> Rates:
        n = len(np.asarray(u))
        return Rates(np.zeros(n), np.zeros(n), _const(math.copysign(1.0, self.turn), n), np.zeros(n), _const(self.reach, n),
                     np.zeros(n), np.zeros(n))


@dataclass(frozen=True, eq=False)
class Wait:
    """The robot holds still for ``duration`` s; u is the time waited."""

    layer: int
    base: np.ndarray
    theta: float
    phi: float
    reach: float
    z: float
    duration: float
    kind: MoveKind = MoveKind.WAIT
    extruding: bool = False

    unit: ClassVar[str] = "s"
    in_place: ClassVar[bool] = False
    circle: ClassVar[None] = None
    rates_vary: ClassVar[bool] = False

    @property
    def length(self) -> float:
        return self.duration

    def state(self, u) -> State:
        n = len(np.asarray(u))
        nozzle = _held_tip(self.base, self.reach, self.theta + self.phi)
        return State(_const(self.base[0], n), _const(self.base[1], n), _const(self.theta, n), _const(self.phi, n),
                     _const(self.z, n), _const(nozzle[0], n), _const(nozzle[1], n))

    def rates(self, u) -> Rates:
        zero = np.zeros(len(np.asarray(u)))
        return Rates(zero, zero, zero, zero, zero, zero, zero)
