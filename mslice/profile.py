"""Profiles: every setting of the machine and the print, typed and validated.

A profile is a TOML file with the sections ``[print]``, ``[robot]``,
``[projector]``, ``[fleet]``, ``[camera]`` and ``[sim]``. Every key has a default (the reference
prototype's value), a unit, a range and a short description, all declared once
in :mod:`mslice.settings`; the loader here, ``mslice profiles show`` and
``docs/profiles.md`` all read these declarations. A profile may name another with ``inherits = "NAME"`` and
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
from .settings import CameraSettings, FleetSettings, PrintSettings, ProjectorSettings, RobotSettings, SimSettings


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
    sim: SimSettings = field(default_factory=SimSettings)

    def as_dict(self) -> dict[str, dict[str, Any]]:
        """Sections and keys as plain JSON-ready values (tuples become lists)."""
        return {name: _plain(dataclasses.asdict(getattr(self, name))) for name in SECTIONS}


SECTIONS: dict[str, type] = {
    "print": PrintSettings,
    "robot": RobotSettings,
    "projector": ProjectorSettings,
    "fleet": FleetSettings,
    "camera": CameraSettings,
    "sim": SimSettings,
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
    _check_tiles(pr, origin)
    if any(not 0 <= c <= 255 for colour in pr.pattern_colours for c in colour):
        raise MsliceError(f"{origin}: [projector] pattern_colours must be [r, g, b] values from 0 to 255, got "
                          f"{[list(c) for c in pr.pattern_colours]}")
    _check_camera(profile.camera, origin)


def _check_tiles(pr, origin: str) -> None:
    for k, corners in enumerate(pr.tiles):
        if len(corners) != 4:
            raise MsliceError(f"{origin}: [projector] tiles[{k}] needs 4 corners, got {len(corners)}")
        if signed_area(np.asarray(corners, dtype=np.float64)) == 0.0:
            raise MsliceError(f"{origin}: [projector] tiles[{k}] encloses no area")
    if pr.tile_homographies and len(pr.tile_homographies) != len(pr.tiles):
        raise MsliceError(f"{origin}: [projector] tile_homographies has {len(pr.tile_homographies)} matrices for "
                          f"{len(pr.tiles)} tiles: give one per tile, or none")
    for k, matrix in enumerate(pr.tile_homographies):
        if len(matrix) != 3 or any(len(row) != 3 for row in matrix):
            raise MsliceError(f"{origin}: [projector] tile_homographies[{k}] must be 3 rows of 3 numbers")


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
