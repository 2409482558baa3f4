"""Profiles: every setting of the machine and the print, typed and validated.

A profile is a TOML file with the sections ``[print]``, ``[robot]``,
``[projector]``, ``[fleet]`` and ``[camera]``. Every key has a default (the reference
prototype's value), a unit, a range and a short description, all declared once
here; the loader, ``mslice profiles show`` and ``docs/profiles.md`` all read
these declarations. A profile may name another with ``inherits = "NAME"`` and
change only some keys. Values are in mm, s and rad unless the unit says
otherwise.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import tomllib
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .errors import MsliceError
from .geometry import signed_area

SEAM_MODES = ("aligned", "nearest", "rear", "random")
CORNER_MODES = ("compensate", "fixed-arm")
LENS_MODELS = ("pinhole", "radtan", "fisheye")


def _key(default, unit: str, doc: str, *, min=None, max=None, above=None, choices=None):
    """Declare one profile key: default, unit, inclusive ``min``/``max`` or exclusive ``above``."""
    return field(
        default=default,
        metadata={"unit": unit, "doc": doc, "min": min, "max": max, "above": above, "choices": choices},
    )


@dataclass(frozen=True)
class PrintSettings:
    """How the walls are laid down: beads, layers, speeds, temperatures."""

    nozzle_diameter: float = _key(0.8, "mm", "Nozzle bore.", above=0.0, max=10.0)
    bead_width: float = _key(1.0, "mm", "Width of one bead; walls are spaced by it.", above=0.0, max=20.0)
    layer_height: float = _key(0.4, "mm", "Height of every layer above the first.", above=0.0, max=10.0)
    first_layer_height: float = _key(0.4, "mm", "Height of the first layer.", above=0.0, max=10.0)
    walls: int = _key(2, "", "Wall loops per island; wall 0 is the outermost.", min=1, max=100)
    seam: str = _key("aligned", "", "Where each loop starts and ends.", choices=SEAM_MODES)
    seam_seed: int = _key(0, "", "Seed of the `random` seam mode.", min=0)
    seam_stagger: float = _key(3.0, "mm", "Distance along the loop between the seams of successive walls.", min=0.0)
    path_tolerance: float = _key(0.05, "mm", "How far the nozzle may be from the designed wall path while extruding.", above=0.0, max=5.0)
    z_hop: float = _key(1.0, "mm", "Nozzle lift above everything printed, for travel.", min=0.0, max=100.0)
    overprint_length: float = _key(0.0, "mm", "Wall retraced at each sharp corner with extra material; 0 for none.", min=0.0, max=1000.0)
    overprint_angle: float = _key(0.785398, "rad", "Corners turning more than this get an overprint pass.", min=0.0, max=3.15)
    overprint_flow: float = _key(0.5, "fraction", "Material of an overprint pass, as a share of a full bead.", above=0.0, max=2.0)
    overprint_passes: int = _key(1, "", "Back-and-forth overprint passes at each corner.", min=1, max=20)
    overprint_skip: tuple[tuple[float, float], ...] = _key(
        (), "mm", "Corners [x, y] on the floor that get no overprint (points such as a sword's tip), within 5 mm."
    )
    edge_passes: int = _key(
        1, "", "Layers each edge is printed on, back and forth, before the base turns to the next edge; odd, 1 for "
        "layer by layer (one robot only).", min=1, max=15
    )
    simplify_tolerance: float = _key(
        0.01, "mm", "Largest distance a simplified outline may move from the sliced one.", min=0.0, max=1.0
    )
    gap_closing: float = _key(
        0.5, "mm", "Largest gap in a layer's section that is closed by a straight piece of outline, for a mesh that is "
        "not a closed solid (a hole, a seam of triangles that do not meet).", min=0.0, max=10.0
    )
    print_speed: float = _key(20.0, "mm/s", "Nozzle speed along the walls.", above=0.0, max=1000.0)
    first_layer_speed: float = _key(10.0, "mm/s", "Nozzle speed along the walls of the first layer.", above=0.0, max=1000.0)
    travel_speed: float = _key(25.0, "mm/s", "Nozzle speed between walls, not extruding.", above=0.0, max=1000.0)
    filament_diameter: float = _key(1.75, "mm", "Diameter of the filament fed to the hotend.", above=0.0, max=10.0)
    filament_density: float = _key(1.24, "g/cm^3", "Density of the material, for the mass estimate.", above=0.0, max=25.0)
    pressure_advance: float = _key(0.0, "s", "Feed leads nozzle speed by this times its acceleration; 0 for none.", min=0.0, max=2.0)
    retract_length: float = _key(1.0, "mm", "Filament pulled back before a travel.", min=0.0, max=50.0)
    retract_speed: float = _key(30.0, "mm/s", "Filament speed while retracting and priming.", above=0.0, max=500.0)
    nozzle_temperature: float = _key(210.0, "degC", "Hotend temperature.", min=0.0, max=500.0)
    first_layer_nozzle_temperature: float = _key(215.0, "degC", "Hotend temperature for the first layer.", min=0.0, max=500.0)
    fan_speed: float = _key(1.0, "fraction", "Part cooling fan from the second layer on, 0 to 1.", min=0.0, max=1.0)


@dataclass(frozen=True)
class RobotSettings:
    """The printing robot: differential-drive base, revolute arm, lead-screw z axis."""

    kind: str = _key("diff-drive-arm", "", "Kinematics of the robot.", choices=("diff-drive-arm",))
    base_radius: float = _key(105.0, "mm", "Radius of the base's disc footprint.", above=0.0, max=5000.0)
    clearance: float = _key(15.0, "mm", "Gap the base keeps from printed material.", min=0.0, max=1000.0)
    wheel_separation: float = _key(160.0, "mm", "Distance between the two drive wheels.", above=0.0, max=5000.0)
    arm_pivot: tuple[float, float] = _key((0.0, 0.0), "mm", "Arm joint position [x, y] in the robot frame (x forward).")
    arm_reach: float = _key(200.0, "mm", "Horizontal distance from the arm joint to the nozzle.", above=0.0, max=10000.0)
    arm_width: float = _key(40.0, "mm", "Width of the arm from joint to nozzle, for checks between robots.", min=0.0, max=1000.0)
    phi_min: float = _key(-2 * math.pi, "rad", "Lowest arm joint angle, relative to the heading.", min=-20.0, max=20.0)
    phi_max: float = _key(2 * math.pi, "rad", "Highest arm joint angle, relative to the heading.", min=-20.0, max=20.0)
    max_arm_rate: float = _key(0.5, "rad/s", "Fastest arm joint rotation.", above=0.0, max=100.0)
    max_arm_accel: float = _key(1.0, "rad/s^2", "Largest arm joint acceleration.", above=0.0, max=1000.0)
    z_travel: float = _key(150.0, "mm", "Nozzle height range of the lead screw, from the floor up.", above=0.0, max=10000.0)
    max_z_speed: float = _key(5.0, "mm/s", "Fastest lead-screw motion.", above=0.0, max=1000.0)
    max_z_accel: float = _key(20.0, "mm/s^2", "Largest lead-screw acceleration.", above=0.0, max=10000.0)
    max_speed: float = _key(25.0, "mm/s", "Fastest linear speed of the base.", above=0.0, max=10000.0)
    max_angular_speed: float = _key(0.05, "rad/s", "Fastest turning rate of the base.", above=0.0, max=100.0)
    max_accel: float = _key(50.0, "mm/s^2", "Largest linear acceleration of the base.", above=0.0, max=100000.0)
    max_angular_accel: float = _key(0.1, "rad/s^2", "Largest angular acceleration of the base.", above=0.0, max=1000.0)
    max_jerk: float = _key(200.0, "mm/s^3", "Largest linear jerk of the base.", above=0.0, max=1e7)
    max_angular_jerk: float = _key(0.5, "rad/s^3", "Largest angular jerk of the base.", above=0.0, max=1e5)
    max_wheel_speed: float = _key(30.0, "mm/s", "Fastest speed of either wheel over the floor.", above=0.0, max=10000.0)
    body_height: float = _key(192.0, "mm", "Height of the base's body above the floor (a TurtleBot3 Burger's), for lines of "
                              "sight.", min=0.0, max=5000.0)
    arm_height: float = _key(60.0, "mm", "Height of the arm's top above the nozzle tip, for lines of sight.", min=0.0,
                             max=5000.0)
    sample_rate: float = _key(50.0, "Hz", "Rows per second of the schedule: the shared clock's tick.", above=0.0, max=1000.0)
    corner_mode: str = _key("compensate", "", (
        "How the base turns at a corner bulging away from it: compensate (the arm turns back, the nozzle stays on the "
        "vertex) or fixed-arm (the prototype's: the arm held, the nozzle sweeps the corner round)."
    ), choices=CORNER_MODES)


@dataclass(frozen=True)
class ProjectorSettings:
    """The ceiling projector whose image on the floor guides the robots."""

    resolution: tuple[int, int] = _key((800, 600), "px", "Image size [width, height].")
    frame_rate: float = _key(30.0, "Hz", "Frames per second the projector plays.", above=0.0, max=1000.0)
    homography: tuple[tuple[float, float, float], ...] = _key(
        (), "", "Floor (mm) to pixel matrix, 3 rows of 3; empty: fitted to floor_corners."
    )
    pattern_dots: int = _key(5, "", "Dots in each robot's servo pattern.", min=2, max=50)
    pattern_spacing: float = _key(40.0, "mm", "Distance between neighbouring dots of a servo pattern.", above=0.0, max=1000.0)
    pattern_dot_size: float = _key(12.0, "mm", "Diameter of one pattern dot on the floor.", above=0.0, max=200.0)
    pattern_offset: tuple[float, float] = _key(
        (0.0, -310.0), "mm", "Centre [x, y] of the servo pattern in the robot frame (x forward), in the camera's view, beyond the arm's reach: by default to the base's right, away from the wall its arm reaches to on its left."
    )
    floor_corners: tuple[tuple[float, float], ...] = _key(
        ((-1220.0, 910.0), (1220.0, 910.0), (1220.0, -910.0), (-1220.0, -910.0)),
        "mm",
        "Floor positions [x, y] of the image corners: top-left, top-right, bottom-right, bottom-left.",
    )


@dataclass(frozen=True)
class CameraSettings:
    """Each robot's camera, which watches the robot's own pattern on the floor (docs/camera.md gives the sources)."""

    model: str = _key("pinhole", "", "Lens model: pinhole, radtan (radial-tangential distortion) or fisheye "
                      "(equidistant).", choices=LENS_MODELS)
    resolution: tuple[int, int] = _key((640, 480), "px", "Image size [width, height].")
    fov: tuple[float, float] = _key((1.085595, 0.851721), "rad", "Field of view [horizontal, vertical] the intrinsics "
                                    "follow from where none are given (a Raspberry Pi Camera v2: 62.2 x 48.8 deg).")
    intrinsics: tuple[float, ...] = _key((), "px", "Focal lengths and principal point [fx, fy, cx, cy]; empty: from fov, "
                                         "centred.")
    distortion: tuple[float, ...] = _key((), "", "Lens distortion: [k1, k2, p1, p2] for radtan, [k1, k2, k3, k4] for "
                                         "fisheye; empty: none.")
    mount: tuple[float, float, float] = _key((0.0, -100.0, 205.0), "mm", "Camera position [x, y, height] in the robot "
                                             "frame (x forward), on the right of the body, above it.")
    mount_angles: tuple[float, float, float] = _key((-math.pi / 2, 0.82, 0.0), "rad", "Camera [yaw, pitch down, roll] in "
                                                    "the robot frame: by default facing right, 47 deg down, at the "
                                                    "pattern.")
    frame_rate: float = _key(30.0, "Hz", "Frames per second the camera delivers.", above=0.0, max=1000.0)
    latency: float = _key(0.1, "s", "Time from a frame's exposure to its use by the controller.", min=0.0, max=10.0)
    pixel_noise: float = _key(0.25, "px", "Standard deviation of a tracked dot's position in the image.", min=0.0,
                              max=100.0)
    dropout: float = _key(0.02, "fraction", "Share of the dots in view the tracker loses in any one frame.", min=0.0,
                          max=0.9)


@dataclass(frozen=True)
class FleetSettings:
    """Several robots on one floor."""

    safety_distance: float = _key(50.0, "mm", "Least gap between the shapes of any two robots.", min=0.0, max=10000.0)
    homes: tuple[tuple[float, float, float], ...] = _key(
        ((-700.0, -450.0, math.pi), (700.0, 450.0, 0.0), (700.0, -450.0, 0.0), (-700.0, 450.0, math.pi)),
        "mm, mm, rad",
        "Start and park poses [x, y, theta] of the robots, in order.",
    )
    junction_overlap: float = _key(2.0, "bead widths", "Wall printed by both robots at each junction between their arcs, so that the joint bonds.",
                                   min=0.0, max=20.0)
    junction_stagger: float = _key(10.0, "mm", "Distance along the wall that junctions move from one layer to the next, against a weak vertical seam.",
                                   min=0.0, max=1000.0)
    junction_corner_distance: float = _key(20.0, "mm", "Least distance along the wall from a junction to a corner: junctions sit on straight stretches.",
                                           min=0.0, max=1000.0)


@dataclass(frozen=True)
class Profile:
    """A resolved profile: every key has its value."""

    name: str
    description: str
    print: PrintSettings = field(default_factory=PrintSettings)
    robot: RobotSettings = field(default_factory=RobotSettings)
    projector: ProjectorSettings = field(default_factory=ProjectorSettings)
    fleet: FleetSettings = field(default_factory=FleetSettings)
    camera: CameraSettings = field(default_factory=CameraSettings)

    def as_dict(self) -> dict[str, dict[str, Any]]:
        """Sections and keys as plain JSON-ready values (tuples become lists)."""
        return {name: _plain(dataclasses.asdict(getattr(self, name))) for name in SECTIONS}


SECTIONS: dict[str, type] = {
    "print": PrintSettings,
    "robot": RobotSettings,
    "projector": ProjectorSettings,
    "fleet": FleetSettings,
    "camera": CameraSettings,
}


@dataclass(frozen=True)
class KeySpec:
    """One key as declared: for docs and listings."""

    section: str
    name: str
    type: Any
    default: Any
    unit: str
    doc: str
    min: float | None
    max: float | None
    above: float | None
    choices: tuple[str, ...] | None

    def range_text(self) -> str:
        if self.choices:
            return ", ".join(f"`{c}`" for c in self.choices)
        low = f"> {self.above:g}" if self.above is not None else (f">= {self.min:g}" if self.min is not None else "")
        high = f"<= {self.max:g}" if self.max is not None else ""
        return ", ".join(part for part in (low, high) if part) or "any"


def key_specs() -> list[KeySpec]:
    """Every key of every section, in declaration order."""
    specs = []
    for section, cls in SECTIONS.items():
        hints = _hints(section)
        for f in dataclasses.fields(cls):
            m = f.metadata
            specs.append(
                KeySpec(section, f.name, hints[f.name], f.default, m["unit"], m["doc"], m["min"], m["max"], m["above"], m["choices"])
            )
    return specs


def _plain(value):
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value


def bundled_profiles() -> dict[str, str]:
    """Names of the profiles shipped with mslice, mapped to their descriptions."""
    names = {}
    for entry in sorted(resources.files("mslice.profiles").iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".toml"):
            data = _parse_toml(entry.read_text(encoding="utf-8"), entry.name)
            names[entry.name[: -len(".toml")]] = str(data.get("description", ""))
    return names


def _parse_toml(text: str, origin: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise MsliceError(f"{origin}: not valid TOML: {exc}") from None


def _read_profile_source(name_or_path: str, folder: Path | None = None) -> tuple[str, str, dict, Path | None]:
    """Find a profile by path or bundled name; return (name, origin, parsed TOML, the file's folder or None for a
    bundled one). A relative path is taken from ``folder`` (the folder of the profile that names it) where one is
    given, else from the current directory."""
    path = Path(name_or_path)
    if folder is not None and not path.is_absolute():
        path = folder / path
    if path.suffix == ".toml" or path.is_file():
        if not path.is_file():
            raise MsliceError(f"{path}: no such profile file")
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise MsliceError(f"{path}: cannot read profile: {exc}") from None
        return path.stem, str(path), _parse_toml(text, str(path)), path.parent
    entry = resources.files("mslice.profiles").joinpath(f"{name_or_path}.toml")
    if not entry.is_file():
        known = ", ".join(bundled_profiles())
        raise MsliceError(f"{name_or_path}: no such profile (bundled: {known}; or give a path to a .toml file)")
    return (name_or_path, f"profiles/{name_or_path}.toml", _parse_toml(entry.read_text(encoding="utf-8"), name_or_path),
            None)


def profile_from_dict(data: Mapping[str, Any], origin: str, overrides: Mapping[str, Any] | None = None) -> Profile:
    """Rebuild a resolved profile from its ``as_dict`` form (as job.json keeps it), validating every key.

    A resolved profile holds every key of every section, and nothing else: a
    missing key is refused, not filled in with its default.
    """
    if not isinstance(data, Mapping):
        raise MsliceError(f"{origin}: the profile must be a table of sections, got {type(data).__name__}")
    unknown = sorted(set(data) - set(SECTIONS) - {"name", "description"})
    if unknown:
        raise MsliceError(f"{origin}: unknown profile section or key '{unknown[0]}' (sections: {', '.join(SECTIONS)})")
    for field_name in ("name", "description"):
        if not isinstance(data.get(field_name), str):
            raise MsliceError(f"{origin}: the profile's {field_name} must be a string, got {data.get(field_name)!r}")
    for section, cls in SECTIONS.items():
        table = data.get(section)
        if not isinstance(table, Mapping):
            raise MsliceError(f"{origin}: [{section}] is missing from the profile (a resolved profile has every section)")
        missing = [f.name for f in dataclasses.fields(cls) if f.name not in table]
        if missing:
            raise MsliceError(f"{origin}: [{section}] {missing[0]} is missing from the profile (a resolved profile "
                              "has every key)")
    return _resolve([(origin, data)], overrides, data["name"], data["description"], origin)


def _resolve(tables: Sequence[tuple[str, Mapping[str, Any]]], overrides: Mapping[str, Any] | None, name: str,
             description: str, origin: str) -> Profile:
    """Declared defaults, then each (origin, TOML data) in turn, then ``overrides``: validated and checked."""
    values: dict[str, dict[str, Any]] = {s: {} for s in SECTIONS}
    for where, data in tables:
        for section in SECTIONS:
            table = data.get(section, {})
            if not isinstance(table, dict):
                raise MsliceError(f"{where}: [{section}] must be a table of keys")
            for key, raw in table.items():
                values[section][key] = _validate(where, section, key, raw)
    for dotted, raw in (overrides or {}).items():
        section, _, key = dotted.partition(".")
        if section not in SECTIONS or not key:
            raise MsliceError(f"command line: '{dotted}' is not section.key (sections: {', '.join(SECTIONS)})")
        values[section][key] = _validate("command line", section, key, raw)
    profile = Profile(name=name, description=description, **{s: SECTIONS[s](**values[s]) for s in SECTIONS})
    check_consistent(profile, origin if not overrides else f"{origin} with command-line overrides")
    return profile


def load_profile(name_or_path: str = "prototype", overrides: Mapping[str, Any] | None = None) -> Profile:
    """Resolve a profile: declared defaults, then the inherited chain, the file, and ``overrides``.

    ``overrides`` maps ``"section.key"`` to a value, as the command line gives
    them. Every value is validated; an error names the file, section and key.
    """
    chain: list[tuple[str, dict]] = []
    seen: set[str] = set()
    name, origin, data, folder = _read_profile_source(name_or_path)
    top_name, description = name, ""
    while True:
        if origin in seen:
            raise MsliceError(f"{origin}: profiles inherit from each other in a circle")
        seen.add(origin)
        unknown = set(data) - set(SECTIONS) - {"inherits", "description"}
        if unknown:
            raise MsliceError(f"{origin}: unknown section or key '{sorted(unknown)[0]}' (sections: {', '.join(SECTIONS)})")
        if "description" in data and not isinstance(data["description"], str):
            raise MsliceError(f"{origin}: description must be a string, got {data['description']!r}")
        if not description and "description" in data:
            description = data["description"]
        chain.append((origin, data))
        parent = data.get("inherits")
        if parent is None:
            break
        if not isinstance(parent, str):
            raise MsliceError(f"{origin}: inherits must be a profile name or path, got {parent!r}")
        name, origin, data, folder = _read_profile_source(parent, folder)

    return _resolve(list(reversed(chain)), overrides, top_name, description, chain[0][0])


@functools.cache
def _hints(section: str) -> dict[str, Any]:
    """The declared type of every key of a section (resolving them is slow, and they never change)."""
    return typing.get_type_hints(SECTIONS[section])


def _validate(origin: str, section: str, key: str, raw: Any) -> Any:
    cls = SECTIONS[section]
    names = {f.name: f for f in dataclasses.fields(cls)}
    where = f"{origin}: [{section}] {key}"
    if key not in names:
        close = difflib.get_close_matches(key, names, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise MsliceError(f"{origin}: [{section}] unknown key '{key}'{hint}")
    f = names[key]
    m = f.metadata
    kind = _hints(section)[key]
    unit = f" {m['unit']}" if m["unit"] else ""
    value = _coerce(where, kind, raw, unit)
    if m["choices"] is not None and value not in m["choices"]:
        raise MsliceError(f"{where}: '{value}' is not one of {', '.join(m['choices'])}")
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if m["above"] is not None and not value > m["above"]:
            raise MsliceError(f"{where}: {value:g}{unit} must be more than {m['above']:g}{unit}")
        if m["min"] is not None and value < m["min"]:
            raise MsliceError(f"{where}: {value:g}{unit} is below the least allowed, {m['min']:g}{unit}")
        if m["max"] is not None and value > m["max"]:
            raise MsliceError(f"{where}: {value:g}{unit} is above the most allowed, {m['max']:g}{unit}")
    return value


def _coerce(where: str, kind: Any, raw: Any, unit: str) -> Any:
    if kind is float:
        if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
            raise MsliceError(f"{where}: expected a finite number in{unit or ' plain numbers'}, got {raw!r}")
        return float(raw)
    if kind is int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise MsliceError(f"{where}: expected a whole number, got {raw!r}")
        return raw
    if kind is str:
        if not isinstance(raw, str):
            raise MsliceError(f"{where}: expected a string, got {raw!r}")
        return raw
    origin = typing.get_origin(kind)
    args = typing.get_args(kind)
    if origin is tuple:
        if not isinstance(raw, (list, tuple)):
            raise MsliceError(f"{where}: expected a list, got {raw!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(f"{where}[{i}]", args[0], item, unit) for i, item in enumerate(raw))
        if len(raw) != len(args):
            raise MsliceError(f"{where}: expected {len(args)} values, got {len(raw)}")
        return tuple(_coerce(f"{where}[{i}]", a, item, unit) for i, (a, item) in enumerate(zip(args, raw)))
    raise TypeError(f"unsupported profile type {kind!r}")


def check_consistent(profile: Profile, origin: str) -> None:
    """Relations between keys that no single range can express; ``origin`` names where the profile came from."""
    p, r, pr = profile.print, profile.robot, profile.projector
    if p.layer_height > p.bead_width or p.first_layer_height > p.bead_width:
        raise MsliceError(f"{origin}: [print] layer heights must not exceed bead_width ({p.bead_width:g} mm)")
    if p.edge_passes > 1:
        if p.edge_passes % 2 == 0:
            raise MsliceError(f"{origin}: [print] edge_passes = {p.edge_passes}: must be odd, so that an edge's last pass "
                              "ends where the next edge starts")
        conflict = ("print.overprint_length = 0" if p.overprint_length > 0 else None) or (
            'robot.corner_mode = "compensate"' if r.corner_mode == "fixed-arm" else None)
        if conflict:
            raise MsliceError(f"{origin}: [print] edge_passes = {p.edge_passes}: {EDGE_PASSES_ALONE}; use {conflict}, "
                              "or edge_passes = 1")
    if r.phi_min >= r.phi_max:
        raise MsliceError(f"{origin}: [robot] phi_min ({r.phi_min:g} rad) must be below phi_max ({r.phi_max:g} rad)")
    pivot = math.hypot(*r.arm_pivot)
    if r.arm_reach <= r.base_radius + r.clearance - pivot:
        raise MsliceError(
            f"{origin}: [robot] arm_reach ({r.arm_reach:g} mm) must put the nozzle outside the base and its clearance "
            f"(more than {r.base_radius + r.clearance - pivot:g} mm)"
        )
    if not profile.fleet.homes:
        raise MsliceError(f"{origin}: [fleet] homes needs at least one pose")
    for k, (_, _, theta) in enumerate(profile.fleet.homes):
        if abs(theta) > 2 * math.pi:
            raise MsliceError(f"{origin}: [fleet] homes[{k}] heading {theta:g} rad: give one from -2 pi to 2 pi")
    if len(pr.floor_corners) != 4:
        raise MsliceError(f"{origin}: [projector] floor_corners needs 4 corners, got {len(pr.floor_corners)}")
    if any(v <= 0 for v in pr.resolution):
        raise MsliceError(f"{origin}: [projector] resolution must be positive, got {list(pr.resolution)}")
    if signed_area(np.asarray(pr.floor_corners, dtype=np.float64)) == 0.0:
        raise MsliceError(f"{origin}: [projector] floor_corners enclose no area")
    _check_camera(profile.camera, origin)


def _check_camera(c: CameraSettings, origin: str) -> None:
    if any(v <= 0 for v in c.resolution):
        raise MsliceError(f"{origin}: [camera] resolution must be positive, got {list(c.resolution)}")
    top = math.pi if c.model != "fisheye" else 2 * math.pi
    if not all(0 < a < top for a in c.fov):
        raise MsliceError(f"{origin}: [camera] fov must be between 0 and {'pi' if top == math.pi else '2 pi'} rad for a "
                          f"{c.model} lens, got {list(c.fov)}")
    if c.intrinsics and (len(c.intrinsics) != 4 or c.intrinsics[0] <= 0 or c.intrinsics[1] <= 0):
        raise MsliceError(f"{origin}: [camera] intrinsics must be [fx, fy, cx, cy] with positive focal lengths, got "
                          f"{list(c.intrinsics)}")
    if c.distortion and (c.model == "pinhole" or len(c.distortion) != 4):
        raise MsliceError(f"{origin}: [camera] distortion must be empty for a pinhole lens and 4 numbers for radtan or "
                          f"fisheye, got {list(c.distortion)}")


EDGE_PASSES_ALONE = "edge passes are planned for one robot, without overprint passes or fixed-arm sweeps"
"""What edge passes need of the rest of the plan, for refusals."""
