"""What the checker reports, and what it checks with: the invariants' names, violations, the resolved parameters."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..camera.model import Camera, camera_for
from ..motion.kinematics import Kinematics
from ..motion.timing import Limits, Trajectory
from ..profile import Profile
from ..robot.identity import RobotId
from ..robot.kinematics import kinematics_for

INVARIANTS = {
    1: "nozzle on the wall path",
    2: "base clear of printed material",
    3: "limits",
    4: "no sideways motion",
    5: "feed proportional to nozzle speed",
    6: "robots keep the safety distance",
    7: "patterns on the shared clock, in the image, off the robots",
    8: "nozzle never through material",
    9: "every pattern dot seen by its camera",
}
"""The invariants every plan must satisfy, by number (docs/architecture.md says each in full)."""

KEEP = 20
"""Violations kept per invariant and robot (all are counted)."""


@dataclass(frozen=True, eq=False)
class Sight:
    """What invariant 9 needs: the camera every robot carries, the bodies' heights, the beads' width (mm)."""

    camera: Camera
    body_height: float
    arm_height: float
    bead_width: float


@dataclass(frozen=True)
class CheckParams:
    """The resolved profile values the checker uses, in house units."""

    kinematics: Kinematics
    limits: Limits
    bead_width: float
    filament_diameter: float
    path_tolerance: float
    z_travel: float
    overprint_flow: float = 0.0
    pressure_advance: float = 0.0
    safety_distance: float = 0.0
    resolution: dict = field(default_factory=dict)
    """Rounding step of each schedule column as written (mm, rad, s); finite differences allow for it."""
    overlap: dict = field(default_factory=dict)
    """Wall length (mm) printed twice at junctions between robots, per layer index: declared extra material
    (negative where edge passes leave wall out at their joints)."""
    sight: Sight | None = None
    """The cameras and bodies, for invariant 9; None: not checked."""


def check_params(profile: Profile, bead_width: float, resolution: dict | None = None,
                 overlap: dict | None = None) -> CheckParams:
    """The checker's view of a profile; ``resolution``: rounding step of each schedule column as written;
    ``overlap``: wall length printed twice at junctions, per layer index (see :func:`declared_overlap`)."""
    kin = kinematics_for(profile.robot)
    return CheckParams(
        kinematics=kin,
        limits=Limits.from_profile(profile, kin),
        bead_width=bead_width,
        filament_diameter=profile.print.filament_diameter,
        path_tolerance=profile.print.path_tolerance,
        overprint_flow=profile.print.overprint_flow,
        pressure_advance=profile.print.pressure_advance,
        safety_distance=profile.fleet.safety_distance,
        z_travel=profile.robot.z_travel,
        resolution=dict(resolution or {}),
        overlap=dict(overlap or {}),
        sight=Sight(camera_for(profile.camera), profile.robot.body_height, profile.robot.arm_height, bead_width),
    )


def declared_overlap(junctions: dict[int, float], left_out: dict[int, float]) -> dict[int, float]:
    """Wall length per layer index that a plan declares printed twice (``junctions``) less what it declares left
    out (``left_out``, at the joints of edge passes): the checker's ``overlap``."""
    totals = dict(junctions)
    for index, length in left_out.items():
        totals[index] = totals.get(index, 0.0) - length
    return totals


@dataclass(frozen=True)
class Violation:
    """One breach of an invariant: where, when and by how much."""

    invariant: int
    robot: RobotId
    t: float
    x: float
    y: float
    amount: float
    unit: str
    detail: str
    layer: int | None = None
    """The layer the robot was on then (-1: parking, on its way home), where known."""

    def __str__(self) -> str:
        where = "" if self.layer is None else (" while parking" if self.layer < 0 else f" in layer {self.layer}")
        return (f"invariant {self.invariant} ({INVARIANTS[self.invariant]}) fails for {self.robot.name} at "
                f"t = {self.t:.2f} s{where}, ({self.x:.1f}, {self.y:.1f}) mm: {self.detail} by {self.amount:.4g} "
                f"{self.unit}")


@dataclass(frozen=True)
class CheckReport:
    """Every violation found (up to KEEP per invariant and robot) and how many there were."""

    violations: tuple[Violation, ...]
    counts: dict = field(default_factory=dict)
    samples: int = 0
    partial: bool = False
    """Whether the check stopped at its first failures (a try's verdict: a plan that passes is checked whole)."""

    @property
    def ok(self) -> bool:
        return not self.violations

    def summary(self) -> dict:
        return {
            "ok": self.ok,
            "samples": self.samples,
            "invariants": {str(k): {"name": v, "violations": int(self.counts.get(k, 0))} for k, v in INVARIANTS.items()},
            "first": [str(v) for v in self.violations[:10]],
        }


class Collector:
    """The violations found so far, kept and counted."""

    def __init__(self):
        self.violations: list[Violation] = []
        self.counts: dict[int, int] = {}

    def add(self, invariant, robot, traj: Trajectory, mask, excess, unit, detail):
        """Record the samples where ``mask`` holds; ``excess`` the size there."""
        rows = np.flatnonzero(mask)
        if len(rows) == 0:
            return
        self.counts[invariant] = self.counts.get(invariant, 0) + len(rows)
        excess = np.broadcast_to(np.asarray(excess, dtype=np.float64), mask.shape)
        for i in rows[:KEEP]:
            self.violations.append(Violation(invariant, robot, float(traj.t[i]), float(traj.x[i]), float(traj.y[i]),
                                             float(excess[i]), unit, detail))

    def add_one(self, invariant, robot, t, x, y, amount, unit, detail, count):
        """Record ``count`` failing instants found together, keeping the first (at ``t``, ``x``, ``y``)."""
        self.counts[invariant] = self.counts.get(invariant, 0) + count
        if sum(1 for v in self.violations if v.invariant == invariant and v.robot == robot) < KEEP:
            self.violations.append(Violation(invariant, robot, float(t), float(x), float(y), float(amount), unit, detail))


def mask(n: int, rows) -> np.ndarray:
    """A boolean mask of n samples, true at ``rows``."""
    full = np.zeros(n, dtype=bool)
    full[rows] = True
    return full


def spread(values, rows, n: int) -> np.ndarray:
    """n samples, ``values`` at ``rows`` and 0 elsewhere."""
    full = np.zeros(n)
    full[rows] = values
    return full
